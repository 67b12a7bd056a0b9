"""Synthetic RGBD tabletop frames with per-point ground truth.

Frames are produced by vectorised ray casting (one ray per pixel, numpy only)
against a floor plane, a solid table box and the objects resting on it, then
optionally corrupted with the RoboND-style sensor noise (noisy voxel centroids
concatenated with the clean cloud).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..head_camera import HEAD_CAMERA_HFOV_RAD, HEAD_CAMERA_PITCH_RAD, HEAD_CAMERA_XYZ
from ..perception.cloud import pack_rgb

NOISE = -1  # label of a noise point
BACKGROUND = -2  # floor and table sides: anything not the table top or an object
TABLE = 0  # the table's top surface; objects are labelled 1..K in order

TABLE_TOP_Z = 0.61
TABLE_CENTER_XY = (0.6, 0.0)
TABLE_SIZE_XY = (0.54, 0.91)

TABLE_TOP_RGB = (176, 160, 134)
TABLE_SIDE_RGB = (112, 98, 82)
FLOOR_RGB = (128, 128, 128)

_EPS = 1e-9  # minimum ray parameter: ignore hits at/behind the camera
_STRIPE_PERIOD_M = 0.04  # packaging stripes: period and width along (x+y+z)
_STRIPE_WIDTH_M = 0.014


@dataclass(frozen=True)
class Box:
    """Oriented box resting on the table top (bottom at TABLE_TOP_Z)."""

    name: str
    x: float
    y: float
    size: tuple  # (sx, sy, sz) in metres, in the box's own (yawed) frame
    yaw: float = 0.0
    color: tuple = (200, 40, 40)
    color2: tuple = (240, 230, 210)


@dataclass(frozen=True)
class Cylinder:
    """Upright cylinder resting on the table top (bottom at TABLE_TOP_Z)."""

    name: str
    x: float
    y: float
    radius: float
    height: float
    color: tuple = (250, 130, 20)
    color2: tuple = (245, 245, 245)


@dataclass
class CameraModel:
    """Pinhole camera at `position`, looking along +x, pitched down by `pitch_rad`."""

    width: int = 640
    height: int = 480
    hfov_rad: float = HEAD_CAMERA_HFOV_RAD
    position: tuple = HEAD_CAMERA_XYZ
    pitch_rad: float = HEAD_CAMERA_PITCH_RAD
    min_depth_m: float = 0.5
    max_depth_m: float = 4.5

    @property
    def fx(self) -> float:
        """Focal length in pixels (square pixels, so fy == fx)."""
        return (self.width / 2.0) / np.tan(self.hfov_rad / 2.0)

    def axes(self) -> tuple:
        """World-frame unit vectors (forward, right, down) of the optical frame."""
        c, s = np.cos(self.pitch_rad), np.sin(self.pitch_rad)
        forward = np.array([c, 0.0, -s])
        right = np.array([0.0, -1.0, 0.0])  # image u grows towards world -y
        down = np.cross(forward, right)  # = (-s, 0, -c): image v grows downwards
        return forward, right, down

    def rays(self) -> tuple:
        """(origin (3,), unit directions (H*W, 3) float64, row-major pixel order)."""
        forward, right, down = self.axes()
        f = self.fx
        xn = (np.arange(self.width) + 0.5 - self.width / 2.0) / f
        yn = (np.arange(self.height) + 0.5 - self.height / 2.0) / f
        d = (forward[None, None, :] + xn[None, :, None] * right[None, None, :]
             + yn[:, None, None] * down[None, None, :]).reshape(-1, 3)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return np.asarray(self.position, dtype=np.float64), d


@dataclass
class SyntheticFrame:
    """A rendered frame: PCL-style XYZRGB points plus ground-truth labels."""

    points: np.ndarray  # (N, 4) float32 [x, y, z, rgb], rgb bits = 0x00RRGGBB
    labels: np.ndarray  # (N,) int32: NOISE, BACKGROUND, TABLE or 1..K
    objects: list = field(default_factory=list)  # objects[i] has label i + 1


def default_objects() -> list:
    """Five objects laid out like the real RoboND test scene 2."""
    return [
        Box("biscuits", 0.57, -0.246, (0.147, 0.164, 0.157), -0.82,
            (200, 40, 40), (240, 220, 170)),
        Box("soap", 0.56, 0.0, (0.119, 0.148, 0.105), 0.0,
            (40, 90, 200), (250, 250, 250)),
        Box("book", 0.59, 0.28, (0.093, 0.098, 0.204), 0.0,
            (30, 140, 60), (240, 210, 40)),
        # Only ~3 cm from the book on purpose: a realistic hard segmentation case.
        Box("soap2", 0.46, 0.225, (0.059, 0.065, 0.102), 0.0,
            (230, 200, 40), (120, 40, 150)),
        Cylinder("glue", 0.634, 0.132, 0.024, 0.129,
                 (250, 130, 20), (245, 245, 245)),
    ]


def _ray_plane_z(o, d, z):
    """Ray parameter of the hit with the plane z = const (inf if none)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (z - o[2]) / d[2]
    return np.where(np.isfinite(t) & (t > _EPS), t, np.inf)


def _ray_box(o, d, center, half, yaw):
    """Slab test against a z-yawed box; returns (t, entered through a z face)."""
    c, s = np.cos(yaw), np.sin(yaw)
    rel = o - center
    # Rotate rays into the box frame (rotation by -yaw about z).
    ol = (c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2])
    dl = (c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2])
    tmins, tmaxs = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        for k in range(3):
            inv = 1.0 / dl[k]  # +-inf for axis-parallel rays is what slabs need
            t1 = (-half[k] - ol[k]) * inv
            t2 = (half[k] - ol[k]) * inv
            tmins.append(np.fmin(t1, t2))
            tmaxs.append(np.fmax(t1, t2))
    tnear_xy = np.maximum(tmins[0], tmins[1])
    tnear = np.maximum(tnear_xy, tmins[2])
    tfar = np.minimum(np.minimum(tmaxs[0], tmaxs[1]), tmaxs[2])
    hit = (tnear <= tfar) & (tnear > _EPS)  # camera is outside every box
    return np.where(hit, tnear, np.inf), tmins[2] >= tnear_xy


def _ray_cylinder(o, d, cx, cy, z0, z1, r):
    """Nearest hit with an upright finite cylinder (side + top cap)."""
    ox, oy = o[0] - cx, o[1] - cy
    a = d[0] * d[0] + d[1] * d[1]
    b = 2.0 * (ox * d[0] + oy * d[1])
    cc = ox * ox + oy * oy - r * r
    disc = b * b - 4.0 * a * cc
    with np.errstate(divide="ignore", invalid="ignore"):
        t_side = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * a)
    z = o[2] + t_side * d[2]
    side_ok = (disc >= 0) & (a > 0) & (t_side > _EPS) & (z >= z0) & (z <= z1)
    t_side = np.where(side_ok, t_side, np.inf)
    t_cap = _ray_plane_z(o, d, z1)  # camera is above: the bottom cap is never seen
    px, py = ox + t_cap * d[0], oy + t_cap * d[1]
    with np.errstate(invalid="ignore"):
        cap_ok = px * px + py * py <= r * r
    t_cap = np.where(cap_ok, t_cap, np.inf)
    return np.minimum(t_side, t_cap)


def _pixel_window(camera, corners):
    """Flat pixel indices whose rays can hit the hull of `corners` (None: all)."""
    forward, right, down = camera.axes()
    rel = corners - np.asarray(camera.position, dtype=np.float64)
    z = rel @ forward
    if (z <= _EPS).any():  # partly behind the camera: no cheap bound, cast all
        return None
    # A pixel-centre ray hitting the object projects inside the corners' hull.
    u = rel @ right / z * camera.fx + camera.width / 2.0 - 0.5
    v = rel @ down / z * camera.fx + camera.height / 2.0 - 0.5
    u0, u1 = max(int(np.floor(u.min())) - 1, 0), min(int(np.ceil(u.max())) + 2, camera.width)
    v0, v1 = max(int(np.floor(v.min())) - 1, 0), min(int(np.ceil(v.max())) + 2, camera.height)
    if u0 >= u1 or v0 >= v1:
        return np.zeros(0, dtype=np.int64)
    return (np.arange(v0, v1)[:, None] * camera.width + np.arange(u0, u1)[None, :]).ravel()


def _bounding_corners(obj):
    """The 8 world-frame corners of a box enclosing the object."""
    if isinstance(obj, Box):
        hx, hy, hz = np.asarray(obj.size, dtype=np.float64) / 2.0
        yaw = obj.yaw
    else:
        hx = hy = float(obj.radius)
        hz, yaw = obj.height / 2.0, 0.0
    sx, sy, sz = np.meshgrid([-hx, hx], [-hy, hy], [-hz, hz], indexing="ij")
    c, s = np.cos(yaw), np.sin(yaw)
    lx, ly = sx.ravel(), sy.ravel()
    return np.stack([obj.x + c * lx - s * ly, obj.y + s * lx + c * ly,
                     TABLE_TOP_Z + hz + sz.ravel()], axis=1)


def _object_local(obj, xyz):
    """Hit points in the object's frame (origin at its bottom centre)."""
    rel = xyz - np.array([obj.x, obj.y, TABLE_TOP_Z])
    if isinstance(obj, Box):
        c, s = np.cos(obj.yaw), np.sin(obj.yaw)
        return np.stack([c * rel[:, 0] + s * rel[:, 1],
                         -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], axis=1)
    return rel


def add_sensor_noise(points: np.ndarray, leaf_m: float, sigma_m: float,
                     rng: np.random.Generator) -> tuple:
    """RoboND noise: Gaussian-jittered voxel centroids, then the clean points.

    Returns (noisy (M, 4) float32 = [noise points; points], is_noise (M,) bool).
    """
    points = np.asarray(points, dtype=np.float32)
    if len(points) == 0:
        return points.copy(), np.zeros(0, dtype=bool)
    xyz = points[:, :3].astype(np.float64)
    keys = np.floor(xyz / leaf_m).astype(np.int64)
    keys -= keys.min(axis=0)
    ext = keys.max(axis=0) + 1
    # A single int64 key per voxel: 1-D unique is much faster than unique(axis=0).
    lin = (keys[:, 0] * ext[1] + keys[:, 1]) * ext[2] + keys[:, 2]
    _, first, inv = np.unique(lin, return_index=True, return_inverse=True)
    inv = inv.ravel()
    counts = np.bincount(inv).astype(np.float64)
    cent = np.stack([np.bincount(inv, weights=xyz[:, k]) for k in range(3)], axis=1)
    cent /= counts[:, None]
    noise = np.empty((len(cent), 4), dtype=np.float32)
    noise[:, :3] = cent + rng.normal(0.0, sigma_m, size=cent.shape)
    noise[:, 3] = points[first, 3]  # colour of one point of the voxel (bits kept)
    is_noise = np.zeros(len(noise) + len(points), dtype=bool)
    is_noise[:len(noise)] = True
    return np.concatenate([noise, points]), is_noise


def render_tabletop(objects=None, camera=None, noise=True, noise_leaf_m=0.02,
                    noise_sigma_m=0.025, seed=0, include_floor=True) -> SyntheticFrame:
    """Ray-cast one RGBD frame of the tabletop scene with ground-truth labels."""
    objects = default_objects() if objects is None else list(objects)
    camera = CameraModel() if camera is None else camera
    o, dirs = camera.rays()
    d = np.ascontiguousarray(dirs.T)  # (3, N): contiguous per-axis rows are faster
    n = d.shape[1]
    best_t = np.full(n, np.inf)
    best_id = np.full(n, -1, dtype=np.int16)  # -1 floor, -2 table, i object i

    def take(t, ident, pix=None):
        if pix is None:
            closer = t < best_t
            best_t[closer] = t[closer]
            best_id[closer] = ident
        else:
            closer = t < best_t[pix]
            best_t[pix[closer]] = t[closer]
            best_id[pix[closer]] = ident

    if include_floor:
        take(_ray_plane_z(o, d, 0.0), -1)
    half_h = TABLE_TOP_Z / 2.0
    t_tab, face = _ray_box(o, d, np.array([*TABLE_CENTER_XY, half_h]),
                           np.array([TABLE_SIZE_XY[0] / 2, TABLE_SIZE_XY[1] / 2, half_h]), 0.0)
    take(t_tab, -2)
    for i, obj in enumerate(objects):
        if not isinstance(obj, (Box, Cylinder)):
            raise TypeError(f"unsupported object type: {type(obj).__name__}")
        # Objects cover few pixels: only cast the rays of their image-space bbox.
        pix = _pixel_window(camera, _bounding_corners(obj))
        dd = d if pix is None else d[:, pix]
        if isinstance(obj, Box):
            h = np.asarray(obj.size, dtype=np.float64) / 2.0
            t, _ = _ray_box(o, dd, np.array([obj.x, obj.y, TABLE_TOP_Z + h[2]]), h, obj.yaw)
        else:
            t = _ray_cylinder(o, dd, obj.x, obj.y, TABLE_TOP_Z,
                              TABLE_TOP_Z + obj.height, obj.radius)
        take(t, i, pix)

    forward = camera.axes()[0]
    with np.errstate(invalid="ignore"):
        depth = best_t * (forward @ d)
    valid = np.isfinite(best_t) & (depth >= camera.min_depth_m) & (depth <= camera.max_depth_m)
    idx = np.nonzero(valid)[0]
    ids = best_id[idx]
    xyz = o[None, :] + best_t[idx, None] * dirs[idx]

    labels = np.where(ids >= 0, ids.astype(np.int32) + 1, BACKGROUND).astype(np.int32)
    # Only the table's entering face along z from above is its top surface.
    top = (ids == -2) & face[idx] & (d[2, idx] < 0)
    labels[top] = TABLE
    rgb = np.empty((len(idx), 3), dtype=np.uint8)
    rgb[:] = FLOOR_RGB
    rgb[ids == -2] = TABLE_SIDE_RGB
    rgb[top] = TABLE_TOP_RGB
    for i, obj in enumerate(objects):
        m = ids == i
        if not m.any():
            continue
        loc = _object_local(obj, xyz[m])
        # Diagonal stripes from local coordinates: cheap and visible on every face.
        stripe = np.mod(loc.sum(axis=1), _STRIPE_PERIOD_M) < _STRIPE_WIDTH_M
        rgb[m] = np.where(stripe[:, None], np.asarray(obj.color2, np.uint8),
                          np.asarray(obj.color, np.uint8))

    pts = np.empty((len(idx), 4), dtype=np.float32)
    pts[:, :3] = xyz
    pts[:, 3] = pack_rgb(rgb)
    if noise:
        rng = np.random.default_rng(seed)
        pts, is_noise = add_sensor_noise(pts, noise_leaf_m, noise_sigma_m, rng)
        labels = np.concatenate([np.full(int(is_noise.sum()), NOISE, np.int32), labels])
    return SyntheticFrame(points=pts, labels=labels, objects=objects)


def object_surface_centroid(frame: SyntheticFrame, label: int) -> np.ndarray:
    """Mean xyz (float64) of the clean points with `label` (visible surface centroid)."""
    m = frame.labels == label
    if label == NOISE or not m.any():
        raise ValueError(f"no clean points with label {label}")
    return frame.points[m, :3].astype(np.float64).mean(axis=0)
