"""Backend selection: "pcl" (python-pcl), "open3d", or "auto" (python-pcl when importable, else Open3D)."""
import importlib

from .base import Backend

_MODULES = {"pcl": (f"{__name__}.pcl_backend", "PclBackend"),
            "open3d": (f"{__name__}.open3d_backend", "Open3dBackend")}


class BackendUnavailable(RuntimeError):
    """The requested backend's library cannot be imported here."""


def get_backend(name="auto"):
    if isinstance(name, Backend):
        return name
    if name == "auto":
        errors = []
        for candidate in ("pcl", "open3d"):
            try:
                return get_backend(candidate)
            except BackendUnavailable as exc:
                errors.append(str(exc))
        raise BackendUnavailable("no backend available: " + "; ".join(errors))
    if name not in _MODULES:
        raise ValueError(f"unknown backend {name!r}: choose auto, pcl or open3d")
    module_name, class_name = _MODULES[name]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise BackendUnavailable(f"backend {name!r} needs a library that is not installed ({exc})") from exc
    return getattr(module, class_name)()


def available_backends():
    names = []
    for name in _MODULES:
        try:
            get_backend(name)
            names.append(name)
        except BackendUnavailable:
            pass
    return names


__all__ = ["Backend", "BackendUnavailable", "get_backend", "available_backends"]
