"""Triangle meshes for the pybullet model library: canonical OBJ/MTL writing, convex hulls, the on-disk cache.

Everything a model's visual or mesh collision uses is rewritten (by model_import) into "canonical" Wavefront files
in a cache folder named by a content hash. The pybullet facts this is built around (pybullet 3.2.7, DIRECT client,
TinyRenderer; test_sim_models checks each):

- ``createVisualShape(GEOM_MESH, fileName=x.obj)`` reads ``x.mtl``'s ``map_Kd`` and TinyRenderer textures the mesh
  with it, with OBJ's texture convention (v = 0 is the image's bottom row), but ONE texture is used for the whole
  file: an OBJ with two textured materials renders both with the first's or the last's (depending on its o/g
  grouping). So each material becomes its own OBJ ("part"), and a model's parts one ``createVisualShapeArray``.
- The MTL's ``Kd`` is ignored (an untextured mesh renders white), so a part without a texture carries its colour
  as ``rgba`` for ``rgbaColor`` (which multiplies the texture when both are given: textured parts get white).
- pybullet caches meshes and textures by absolute path for the life of a client: a file changed in place renders
  stale. Cache folders are therefore named by the hash of everything that went into them and never rewritten.
"""
import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..validation import InputError

CONVERTER_VERSION = 1          # bump when the canonical output changes: old cache folders are then ignored
DEFAULT_RGBA = (0.8, 0.8, 0.8, 1.0)

# up-axis of a source mesh -> rotation to Gazebo's Z-up, per the COLLADA spec's axis table
# (Y_UP: right +X, up +Y, in +Z; Z_UP: right +X, up +Z, in -Y; X_UP: right -Y, up +X, in +Z)
UP_AXIS_ROTATIONS = {
    "Z_UP": np.eye(3),
    "Y_UP": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),     # (x, y, z) -> (x, -z, y)
    "X_UP": np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]]),    # (x, y, z) -> (-y, -z, x)
}


class ModelError(InputError):
    """A model that cannot be loaded; the message names the file at fault."""


# ----------------------------------------------------------------------------------------------- meshes
@dataclass
class Mesh:
    """Indexed triangles; every vertex has a position, a normal and a texture coordinate."""
    positions: np.ndarray   # (N, 3) float
    normals: np.ndarray     # (N, 3) float
    uvs: np.ndarray         # (N, 2) float, OBJ convention (v = 0 at the image's bottom)
    triangles: np.ndarray   # (T, 3) int

    @staticmethod
    def concat(meshes: Sequence["Mesh"]) -> "Mesh":
        offsets = np.cumsum([0] + [len(m.positions) for m in meshes])
        return Mesh(np.concatenate([m.positions for m in meshes]), np.concatenate([m.normals for m in meshes]),
                    np.concatenate([m.uvs for m in meshes]),
                    np.concatenate([m.triangles + o for m, o in zip(meshes, offsets)]))


def vertex_normals(positions, triangles):
    """Area-weighted smooth normals per position (for sources without normals, e.g. scans)."""
    p = np.asarray(positions, float)
    face = np.cross(p[triangles[:, 1]] - p[triangles[:, 0]], p[triangles[:, 2]] - p[triangles[:, 0]])
    acc = np.zeros_like(p)
    for k in range(3):
        np.add.at(acc, triangles[:, k], face)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(length > 0, acc / np.maximum(length, 1e-30), [0.0, 0.0, 1.0])


def mesh_from_corners(positions, uvs, normals, corners):
    """Build a Mesh from per-corner index triples (position, uv, normal; -1 = absent), corners (T*3, 3).

    Corners that repeat the same triple share one output vertex (np.unique), so files stay compact.
    """
    corners = np.asarray(corners, dtype=np.int64).reshape(-1, 3)
    uniq, inverse = np.unique(corners, axis=0, return_inverse=True)
    pos = np.asarray(positions, float).reshape(-1, 3)[uniq[:, 0]]
    uv = np.zeros((len(uniq), 2))
    if uvs is not None and len(uvs):
        has = uniq[:, 1] >= 0
        uv[has] = np.asarray(uvs, float).reshape(-1, 2)[uniq[has, 1]]
    tris = inverse.reshape(-1, 3)
    nrm = np.zeros((len(uniq), 3))
    has_n = uniq[:, 2] >= 0 if normals is not None and len(normals) else np.zeros(len(uniq), bool)
    if has_n.any():
        nrm[has_n] = np.asarray(normals, float).reshape(-1, 3)[uniq[has_n, 2]]
    if not has_n.all():
        smooth = vertex_normals(np.asarray(positions, float).reshape(-1, 3), corners[:, 0].reshape(-1, 3))
        nrm[~has_n] = smooth[uniq[~has_n, 0]]
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    nrm = np.where(length > 1e-12, nrm / np.maximum(length, 1e-12), [0.0, 0.0, 1.0])
    return Mesh(pos, nrm, uv, tris)


@dataclass
class Part:
    """One material's triangles: what becomes one pybullet visual shape."""
    mesh: Mesh
    texture: Optional[str] = None      # source image path (None: untextured)
    rgba: Tuple[float, ...] = DEFAULT_RGBA


# ----------------------------------------------------------------------------------------------- writing
def write_obj(path, mesh: Mesh, mtl_name=None, with_normals=True):
    """Write one OBJ; `mtl_name` is the MTL file (same folder) holding a material named "material"."""
    lines = ["# written by pr2_perception.sim.model_mesh"]
    if mtl_name:
        lines.append(f"mtllib {mtl_name}")
    text = "\n".join(lines) + "\n"
    v = "\n".join(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.asarray(mesh.positions).tolist())
    t = np.asarray(mesh.triangles) + 1
    if with_normals:
        vt = "\n".join(f"vt {u:.6f} {w:.6f}" for u, w in np.asarray(mesh.uvs).tolist())
        vn = "\n".join(f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in np.asarray(mesh.normals).tolist())
        f = "\n".join(f"f {a}/{a}/{a} {b}/{b}/{b} {c}/{c}/{c}" for a, b, c in t.tolist())
        body = "\n".join([v, vt, vn, "o mesh", "usemtl material" if mtl_name else "", f])
    else:
        body = "\n".join([v, "o mesh", "\n".join(f"f {a} {b} {c}" for a, b, c in t.tolist())])
    _write_text(path, text + body + "\n")


def write_mtl(path, rgba, texture_name=None):
    lines = ["newmtl material", "Ka 1 1 1", "Kd %.4f %.4f %.4f" % tuple(rgba[:3]), "Ks 0 0 0", "d 1"]
    if texture_name:
        lines.append(f"map_Kd {texture_name}")
    _write_text(path, "\n".join(lines) + "\n")


def _write_text(path, text):
    with open(path, "w", encoding="ascii") as fh:
        fh.write(text)


# ----------------------------------------------------------------------------------------------- cache
def cache_root(cache_dir=None):
    """$PR2_PERCEPTION_CACHE, else ~/.cache/pr2_perception (created on demand)."""
    root = cache_dir or os.environ.get("PR2_PERCEPTION_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "pr2_perception")
    os.makedirs(root, exist_ok=True)
    return os.path.abspath(root)


def publish_dir(tmp, final):
    """Atomically move a finished temp folder into place; if another process won the race, keep theirs."""
    try:
        os.rename(tmp, final)
    except OSError:
        if not os.path.isdir(final):
            raise
        shutil.rmtree(tmp, ignore_errors=True)


def _hash_files(h, paths):
    for path in paths:
        h.update(os.fsencode(path or "-"))
        if path and os.path.isfile(path):
            with open(path, "rb") as fh:
                h.update(hashlib.sha256(fh.read()).digest())
        else:
            h.update(b"(missing)")


@dataclass(frozen=True)
class Converted:
    """A source mesh after conversion: the canonical files pybullet loads (absolute paths)."""
    parts: Tuple[Tuple[str, Optional[str], Tuple[float, ...]], ...]  # (obj, texture png or None, rgba) per part
    collision: str           # all triangles in one OBJ object: the exact (concave) mesh, for fixed bodies
    hull: str                # its convex hull, at most MAX_HULL_POINTS vertices, for dynamic bodies
    bounds: Tuple[Tuple[float, float, float], Tuple[float, float, float]]
    warnings: Tuple[str, ...]


def _convert_cached(kind, source, key_files, extra_key, cache_dir, build):
    """Return the Converted for `source`, building it with build() -> (parts, warnings) on a cache miss."""
    h = hashlib.sha256(f"{kind}:{CONVERTER_VERSION}:{extra_key}".encode())
    _hash_files(h, [source] + list(key_files))
    folder = os.path.join(cache_root(cache_dir), f"meshes-v{CONVERTER_VERSION}", h.hexdigest()[:24])
    manifest = os.path.join(folder, "manifest.json")
    if not os.path.isfile(manifest):
        parts, warnings = build()
        os.makedirs(os.path.dirname(folder), exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=".tmp-", dir=os.path.dirname(folder))
        try:
            _write_converted(tmp, source, parts, warnings)
            publish_dir(tmp, folder)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    with open(manifest, encoding="utf-8") as fh:
        m = json.load(fh)
    return Converted(
        parts=tuple((os.path.join(folder, q["obj"]), q["texture"] and os.path.join(folder, q["texture"]),
                     tuple(q["rgba"])) for q in m["parts"]),
        collision=os.path.join(folder, m["collision"]), hull=os.path.join(folder, m.get("hull", m["collision"])),
        bounds=(tuple(m["bounds"][0]), tuple(m["bounds"][1])), warnings=tuple(m["warnings"]))


def _write_converted(folder, source, parts: List[Part], warnings):
    from PIL import Image

    entries, meshes = [], []
    for i, part in enumerate(parts):
        tex_name = None
        if part.texture:
            tex_name = f"tex{i}.png"
            # an 8-bit RGB PNG is copied; anything else is re-encoded as one, which pybullet's stb_image reads
            # whatever the source format was (16-bit, palette, CMYK JPEG, TIFF...)
            with Image.open(part.texture) as im:
                if im.format == "PNG" and im.mode == "RGB":
                    shutil.copyfile(part.texture, os.path.join(folder, tex_name))
                else:
                    im.convert("RGB").save(os.path.join(folder, tex_name), compress_level=1)
        write_mtl(os.path.join(folder, f"part{i}.mtl"), part.rgba, tex_name)
        write_obj(os.path.join(folder, f"part{i}.obj"), part.mesh, f"part{i}.mtl")
        entries.append({"obj": f"part{i}.obj", "texture": tex_name,
                        "rgba": [1.0, 1.0, 1.0, 1.0] if tex_name else list(part.rgba)})
        meshes.append(part.mesh)
    merged = Mesh.concat(meshes)
    write_obj(os.path.join(folder, "collision.obj"), merged, with_normals=False)
    hull = convex_hull(merged.positions)
    if hull is not None:
        write_obj(os.path.join(folder, "hull.obj"), hull, with_normals=False)
    bounds = [merged.positions.min(axis=0).tolist(), merged.positions.max(axis=0).tolist()]
    manifest = {"source": source, "version": CONVERTER_VERSION, "parts": entries, "collision": "collision.obj",
                "hull": "hull.obj" if hull is not None else "collision.obj",
                "bounds": bounds, "warnings": list(warnings), "triangles": int(len(merged.triangles))}
    with open(os.path.join(folder, "manifest.json"), "w", encoding="utf-8") as fh:
        json.dump(manifest, fh, indent=1)


MAX_HULL_POINTS = 400


def convex_hull(points, max_points=MAX_HULL_POINTS):
    """Convex hull of points as a Mesh thinned to <= max_points vertices; None if flat/degenerate or no scipy.

    pybullet rebuilds a mesh's convex hull on every createCollisionShape (0.3 s for a 30k-vertex scan, each spawn):
    handing it a small hull makes a spawn cheap. Thinning keeps, per voxel of a growing grid, the hull vertex
    farthest from the centre, plus the extreme vertex along each axis, so the bounding box is exact and the surface
    moves inward by at most about a voxel.
    """
    try:
        from scipy.spatial import ConvexHull, QhullError
    except ImportError:
        return None
    try:
        hull = ConvexHull(np.unique(np.asarray(points, float).reshape(-1, 3), axis=0))
        verts, voxel = hull.points[hull.vertices], 0.002
        while len(verts) > max_points:
            keep = np.concatenate([np.argmin(verts, axis=0), np.argmax(verts, axis=0)])
            dist = np.linalg.norm(verts - verts.mean(axis=0), axis=1)
            cell = np.floor(verts / voxel).astype(np.int64)
            order = np.lexsort((-dist, cell[:, 2], cell[:, 1], cell[:, 0]))   # farthest first within a voxel
            first = np.ones(len(order), bool)
            first[1:] = np.any(np.diff(cell[order], axis=0) != 0, axis=1)
            chosen = np.unique(np.concatenate([order[first], keep]))
            if len(chosen) <= max_points:
                verts = verts[chosen]
                break
            voxel *= 1.5
        hull = ConvexHull(verts)
    except (QhullError, ValueError):   # flat or degenerate: the caller lets pybullet hull the raw mesh
        return None
    used = np.unique(hull.simplices)
    remap = np.full(len(hull.points), -1)
    remap[used] = np.arange(len(used))
    pts = hull.points[used]
    return Mesh(pts, np.zeros_like(pts), np.zeros((len(pts), 2)), remap[hull.simplices])


def _checked_texture(path, referrer, warnings, rgba):
    """The texture path if it exists and PIL can read it; else None and a warning (a missing texture is not fatal)."""
    from PIL import Image

    if path and os.path.isfile(path):
        try:
            with Image.open(path) as im:
                im.verify()
            return path
        except Exception as exc:  # noqa: BLE001 - any decoder error means "unusable texture"
            warnings.append(f"{referrer}: texture {path} is unreadable ({exc}); using the material colour "
                            f"{tuple(round(c, 3) for c in rgba[:3])}")
            return None
    warnings.append(f"{referrer}: texture {path} not found; using the material colour "
                    f"{tuple(round(c, 3) for c in rgba[:3])}")
    return None


def _finish(parts, rotation, scale, path):
    if not parts or not any(len(p.mesh.triangles) for p in parts):
        raise ModelError(f"{path}: mesh has no triangles")
    for part in parts:
        part.mesh.positions = part.mesh.positions @ rotation.T * scale
        part.mesh.normals = part.mesh.normals @ rotation.T
    return [p for p in parts if len(p.mesh.triangles)]
