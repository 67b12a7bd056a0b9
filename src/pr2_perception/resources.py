"""Where the package's own files are (config/, launch/, the worlds), found the ROS way.

The package's share directory comes from rospkg (ROS_PACKAGE_PATH: a devel space, an install space from
``catkin_make install``, or a Debian-style install), then from catkin's install layout next to this module
(``<prefix>/lib/python3/dist-packages/pr2_perception`` -> ``<prefix>/share/pr2_perception``), then from the source
checkout this module sits in, so a plain ``import pr2_perception`` from a checkout works too.
"""
import functools
import os
from pathlib import Path

PACKAGE = "pr2_perception"
_HERE = Path(__file__).resolve().parent


class ResourceError(FileNotFoundError):
    """The package's share directory (config/, launch/) cannot be found."""


def _is_share_dir(path):
    return path is not None and (Path(path) / "package.xml").is_file() and (Path(path) / "config").is_dir()


def _from_rospkg():
    if not os.environ.get("ROS_PACKAGE_PATH"):
        return None
    try:
        import rospkg
        return Path(rospkg.RosPack().get_path(PACKAGE))
    except Exception:  # rospkg missing, or the package not on ROS_PACKAGE_PATH: try the next way
        return None


def _from_install_layout():
    # <prefix>/lib/python3/dist-packages/pr2_perception (catkin) or .../site-packages/pr2_perception
    return _HERE.parents[3] / "share" / PACKAGE if len(_HERE.parents) > 3 else None


def _from_checkout():
    return _HERE.parents[1]


@functools.lru_cache(maxsize=None)
def share_dir() -> Path:
    """The folder holding package.xml, config/ and launch/."""
    for find in (_from_rospkg, _from_install_layout, _from_checkout):
        path = find()
        if _is_share_dir(path):
            return Path(path)
    raise ResourceError(f"cannot find the {PACKAGE} share directory (config/): not on ROS_PACKAGE_PATH, not in "
                        f"{_from_install_layout()}, not a source checkout at {_from_checkout()}")


def config_path(*parts) -> Path:
    """A file or folder under config/, e.g. config_path("worlds", "test1.yaml")."""
    return share_dir().joinpath("config", *parts)


def worlds_dir() -> Path:
    return config_path("worlds")


def source_checkout() -> Path:
    """The source checkout this module is in, or None when it is installed."""
    root = _from_checkout()
    return root if (root / "package.xml").is_file() and (root / "src" / PACKAGE).is_dir() else None


def results_dir() -> Path:
    """Default output folder: <checkout>/results in a source checkout, else $ROS_HOME/pr2_perception
    (~/.ros/pr2_perception). Never the working directory (rosrun/roslaunch start nodes in varying folders)."""
    root = source_checkout()
    if root is not None:
        return root / "results"
    return Path(os.environ.get("ROS_HOME") or Path.home() / ".ros") / PACKAGE


__all__ = ["share_dir", "config_path", "worlds_dir", "results_dir", "source_checkout", "ResourceError", "PACKAGE"]
