"""Import meshes (Wavefront OBJ + MTL, COLLADA .dae, STL) into the canonical cached parts of model_mesh.

Each importer validates its file (a bad one raises ModelError naming it), splits the triangles by material, finds
each material's texture (a missing or unreadable texture is a warning, the material colour is used instead), and
rotates/scales to Gazebo's frame: metres, Z up.
"""
import os
import re
import urllib.parse
import warnings as _warnings

import numpy as np

from .model_mesh import (DEFAULT_RGBA, UP_AXIS_ROTATIONS, Converted, Mesh, ModelError, Part, _checked_texture,
                         _convert_cached, _finish, mesh_from_corners)


# ----------------------------------------------------------------------------------------------- OBJ
def _split_mtl_value(line):
    # "map_Kd -s 1 1 1 tex name.png": options come first; the file name is the rest after them
    toks = line.split()[1:]
    while toks and toks[0].startswith("-") and len(toks) > 1:
        n = {"-s": 3, "-o": 3, "-t": 3, "-mm": 2, "-bm": 1, "-blendu": 1, "-blendv": 1, "-clamp": 1,
             "-texres": 1, "-imfchan": 1, "-boost": 1, "-cc": 1, "-type": 1}.get(toks[0], 1)
        toks = toks[1 + n:]
    return " ".join(toks)


def read_mtl(path):
    """{material name: {"rgba": (r, g, b, a), "map_Kd": absolute path or None}}"""
    mats, cur = {}, None
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for raw in fh:
                line = raw.strip()
                key = line.split(maxsplit=1)[0] if line else ""
                if key == "newmtl":
                    cur = mats.setdefault(line.split(maxsplit=1)[1].strip() if " " in line else "", {
                        "rgba": DEFAULT_RGBA, "map_Kd": None})
                elif cur is not None and key == "Kd":
                    r, g, b = (float(x) for x in line.split()[1:4])
                    cur["rgba"] = (r, g, b, cur["rgba"][3])
                elif cur is not None and key == "d":
                    cur["rgba"] = cur["rgba"][:3] + (float(line.split()[1]),)
                elif cur is not None and key == "map_Kd":
                    name = _split_mtl_value(line).replace("\\", "/")
                    cur["map_Kd"] = os.path.normpath(os.path.join(os.path.dirname(path), name))
    except (OSError, ValueError, IndexError) as exc:
        raise ModelError(f"{path}: cannot read MTL: {exc}") from exc
    return mats


def _obj_key_files(path):
    """The MTL and texture files an OBJ refers to (for the cache key), found without a full parse."""
    files = []
    with open(path, "rb") as fh:
        for m in re.finditer(rb"^[ \t]*mtllib[ \t]+(.+?)[ \t]*$", fh.read(), re.M):
            mtl = os.path.join(os.path.dirname(path), m.group(1).decode("utf-8", "replace").strip())
            files.append(mtl)
            if os.path.isfile(mtl):
                files.extend(sorted(filter(None, (v["map_Kd"] for v in read_mtl(mtl).values()))))
    return files


def convert_obj(path, up_axis="Z_UP", cache_dir=None) -> Converted:
    """A Wavefront OBJ (+ MTL + textures) -> canonical parts in the cache. Raises ModelError on a bad file."""
    if not os.path.isfile(path):
        raise ModelError(f"{path}: mesh file not found")
    axis = _axis_name(up_axis, path)
    return _convert_cached("obj", path, _obj_key_files(path), axis, cache_dir,
                           lambda: _build_obj(path, axis))


def _build_obj(path, axis):
    v, vt, vn = [], [], []
    groups = {}                       # material -> list of corner triples
    mats, cur = {}, ""
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            for lineno, raw in enumerate(fh, 1):
                if not raw or raw[0] == "#":
                    continue
                toks = raw.split()
                if not toks:
                    continue
                key = toks[0]
                if key == "v":
                    v.append(toks[1:4])
                elif key == "vt":
                    vt.append((toks[1:3] + ["0"])[:2])
                elif key == "vn":
                    vn.append(toks[1:4])
                elif key == "f":
                    if len(toks) < 4:
                        raise ValueError(f"line {lineno}: face with fewer than 3 vertices")
                    idx = []
                    for tok in toks[1:]:
                        fields = (tok.split("/") + ["", ""])[:3]
                        idx.append([_obj_index(fields[0], len(v)),
                                    _obj_index(fields[1], len(vt)) if fields[1] else -1,
                                    _obj_index(fields[2], len(vn)) if fields[2] else -1])
                    corners = groups.setdefault(cur, [])
                    for k in range(1, len(idx) - 1):         # fan-triangulate polygons
                        corners.extend((idx[0], idx[k], idx[k + 1]))
                elif key == "usemtl":
                    cur = " ".join(toks[1:])
                elif key == "mtllib":
                    mtl = os.path.join(os.path.dirname(path), " ".join(toks[1:]))
                    if os.path.isfile(mtl):
                        mats.update(read_mtl(mtl))
                    else:
                        mats.setdefault("__missing_mtl__", mtl)
        positions = np.array(v, dtype=float).reshape(-1, 3)
        uvs = np.array(vt, dtype=float).reshape(-1, 2)
        normals = np.array(vn, dtype=float).reshape(-1, 3)
    except (ValueError, IndexError) as exc:
        raise ModelError(f"{path}: not a readable OBJ file: {exc}") from exc
    if not groups:
        raise ModelError(f"{path}: not a readable OBJ file: no faces")
    warnings = []
    if "__missing_mtl__" in mats:
        warnings.append(f"{path}: material library {mats.pop('__missing_mtl__')} not found; using grey")
    parts = []
    for name, corners in groups.items():
        c = np.asarray(corners, dtype=np.int64)
        if (c[:, 0] < 0).any() or (c[:, 0] >= len(positions)).any() or (c[:, 1] >= len(uvs)).any() \
                or (c[:, 2] >= len(normals)).any():
            raise ModelError(f"{path}: not a readable OBJ file: face index out of range")
        mat = mats.get(name, {"rgba": DEFAULT_RGBA, "map_Kd": None})
        tex = mat["map_Kd"] and _checked_texture(mat["map_Kd"], path, warnings, mat["rgba"])
        parts.append(Part(mesh_from_corners(positions, uvs, normals, c), tex, mat["rgba"]))
    return _finish(parts, UP_AXIS_ROTATIONS[axis], 1.0, path), warnings


def _obj_index(tok, count):
    i = int(tok)
    if i < 0:
        return count + i
    if i == 0:
        raise ValueError("index 0")
    return i - 1


def _axis_name(up_axis, path):
    name = str(up_axis).upper()
    name = name if name.endswith("_UP") else name + "_UP"
    if name not in UP_AXIS_ROTATIONS:
        raise ModelError(f"{path}: unknown up axis {up_axis!r} (use X, Y or Z)")
    return name


# ----------------------------------------------------------------------------------------------- COLLADA
_INIT_FROM = re.compile(rb"<init_from>\s*([^<]+?)\s*</init_from>")


def _image_candidates(ref, dae_path, model_dir):
    """Where Gazebo would look for a COLLADA image: as written (relative to the .dae), then by file name next to
    the .dae, in ../materials/textures and in the model folder's materials/textures."""
    ref = urllib.parse.unquote(ref.strip())
    if ref.startswith("file://"):
        ref = ref[len("file://"):]
    ref = ref.replace("\\", "/")
    base = os.path.basename(ref)
    dae_dir = os.path.dirname(dae_path)
    cands = [ref if os.path.isabs(ref) else os.path.join(dae_dir, ref), os.path.join(dae_dir, base),
             os.path.join(dae_dir, "..", "materials", "textures", base)]
    if model_dir:
        cands.append(os.path.join(model_dir, "materials", "textures", base))
    return [os.path.normpath(c) for c in cands]


def _resolve_image(ref, dae_path, model_dir):
    cands = _image_candidates(ref, dae_path, model_dir)
    return next((c for c in cands if os.path.isfile(c)), cands[0])


def convert_collada(path, up_axis_mode="ignore", model_dir=None, cache_dir=None) -> Converted:
    """A COLLADA .dae -> canonical parts in the cache (metres; see `up_axis_mode`). Raises ModelError.

    up_axis_mode: "ignore" does what Gazebo classic does (its ColladaLoader reads <unit> but not <up_axis>,
    gazebo-classic issue #1305; RoboND's meshes are MeshLab exports tagged Y_UP whose data is Z-up), "respect"
    rotates Y_UP / X_UP data to Z-up as the COLLADA spec says.
    """
    if not os.path.isfile(path):
        raise ModelError(f"{path}: mesh file not found")
    if up_axis_mode not in ("ignore", "respect"):
        raise ValueError(f"up_axis_mode must be 'ignore' or 'respect', not {up_axis_mode!r}")
    with open(path, "rb") as fh:
        refs = [m.group(1).decode("utf-8", "replace") for m in _INIT_FROM.finditer(fh.read())]
    key_files = [_resolve_image(r, path, model_dir) for r in refs]
    return _convert_cached("dae", path, key_files, f"{up_axis_mode}:{model_dir}", cache_dir,
                           lambda: _build_collada(path, up_axis_mode, model_dir))


def _build_collada(path, up_axis_mode, model_dir):
    with _warnings.catch_warnings():  # pycollada 0.7 still builds numpy.matrix objects internally
        _warnings.simplefilter("ignore", PendingDeprecationWarning)
        return _collada_parts(path, up_axis_mode, model_dir)


def _collada_parts(path, up_axis_mode, model_dir):
    import collada

    try:
        dae = collada.Collada(path, ignore=[collada.common.DaeUnsupportedError, collada.common.DaeBrokenRefError])
    except Exception as exc:  # noqa: BLE001 - pycollada raises XML, DaeError and plain Python errors alike
        raise ModelError(f"{path}: not a readable COLLADA file: {exc}") from exc
    unit = float(dae.assetInfo.unitmeter or 1.0)
    axis = (dae.assetInfo.upaxis or "Y_UP") if up_axis_mode == "respect" else "Z_UP"
    warnings, groups = [], {}          # material id -> [Part-building data]
    try:
        if dae.scene is not None:
            bound = list(dae.scene.objects("geometry"))
            prims = [prim for g in bound for prim in g.primitives()]
        else:                           # no <scene>: take the geometry library untransformed
            prims = [prim.bind(np.eye(4), {}) for g in dae.geometries for prim in g.primitives]
        for prim in prims:
            if type(prim).__name__ in ("BoundPolylist", "BoundPolygons"):
                prim = prim.triangleset()
            if type(prim).__name__ != "BoundTriangleSet" or prim.vertex_index is None or not len(prim.vertex_index):
                continue                # lines and empty primitives carry no surface
            vi = np.asarray(prim.vertex_index).reshape(-1)
            ti = np.asarray(prim.texcoord_indexset[0]).reshape(-1) if len(prim.texcoordset) else -np.ones_like(vi)
            ni = np.asarray(prim.normal_index).reshape(-1) if prim.normal is not None and \
                prim.normal_index is not None else -np.ones_like(vi)
            uvs = prim.texcoordset[0] if len(prim.texcoordset) else None
            mesh = mesh_from_corners(prim.vertex, uvs, prim.normal, np.stack([vi, ti, ni], axis=1))
            mat = prim.material if not isinstance(prim.material, str) else None
            key = getattr(mat, "id", None)
            if key not in groups:
                groups[key] = (_collada_material(mat, path, model_dir, warnings), [])
            groups[key][1].append(mesh)
    except ModelError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise ModelError(f"{path}: not a readable COLLADA file: {exc}") from exc
    parts = [Part(Mesh.concat(ms), tex, rgba) for (tex, rgba), ms in groups.values()]
    return _finish(parts, UP_AXIS_ROTATIONS.get(axis, np.eye(3)), unit, path), warnings


def _collada_material(mat, path, model_dir, warnings):
    """(texture path or None, rgba) of a pycollada material."""
    import collada

    effect = getattr(mat, "effect", None)
    if effect is None:
        return None, DEFAULT_RGBA
    diffuse = effect.diffuse
    if isinstance(diffuse, collada.material.Map):
        # colour to fall back on when the image is missing: the ambient colour if it has one, else grey
        amb = effect.ambient if isinstance(effect.ambient, tuple) else DEFAULT_RGBA
        rgba = tuple(float(c) for c in (tuple(amb) + (1.0,))[:4])
        image = diffuse.sampler.surface.image
        tex = _resolve_image(image.path or "", path, model_dir)
        return _checked_texture(tex, path, warnings, rgba), rgba
    if isinstance(diffuse, tuple):
        return None, tuple(float(c) for c in (tuple(diffuse) + (1.0,))[:4])
    return None, DEFAULT_RGBA


# ----------------------------------------------------------------------------------------------- STL, dispatch
def _build_stl(path):
    """Binary or ASCII STL (Gazebo models often use it for collision) -> one untextured part."""
    with open(path, "rb") as fh:
        data = fh.read()
    try:
        n = int(np.frombuffer(data, "<u4", 1, 80)[0]) if len(data) >= 84 else -1
        if n >= 0 and len(data) == 84 + 50 * n:
            rec = np.frombuffer(data, np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), n, 84)
            tris = rec["v"].astype(float)
        else:
            nums = re.findall(rb"vertex\s+(\S+)\s+(\S+)\s+(\S+)", data)
            tris = np.array(nums, dtype=float).reshape(-1, 3, 3)
    except (ValueError, TypeError) as exc:
        raise ModelError(f"{path}: not a readable STL file: {exc}") from exc
    if not len(tris):
        raise ModelError(f"{path}: not a readable STL file: no triangles")
    corners = np.stack([np.arange(tris.size // 3), -np.ones(tris.size // 3, int), -np.ones(tris.size // 3, int)], 1)
    return _finish([Part(mesh_from_corners(tris.reshape(-1, 3), None, None, corners))], np.eye(3), 1.0, path), []


def convert_mesh(path, up_axis_mode="ignore", model_dir=None, cache_dir=None) -> Converted:
    """Any mesh Gazebo reads (.dae, .obj, .stl) -> Converted. Raises ModelError naming the file."""
    ext = os.path.splitext(path)[1].lower()
    if not os.path.isfile(path):
        raise ModelError(f"{path}: mesh file not found")
    if ext == ".dae":
        return convert_collada(path, up_axis_mode, model_dir, cache_dir)
    if ext == ".obj":
        return convert_obj(path, "Z_UP", cache_dir)
    if ext == ".stl":
        return _convert_cached("stl", path, [], "", cache_dir, lambda: _build_stl(path))
    raise ModelError(f"{path}: unsupported mesh format {ext!r} (use .dae, .obj or .stl)")
