"""Tests for pr2_perception.sim.synthetic (ray-cast tabletop frames)."""
import time

import numpy as np
import pytest

from pr2_perception.sim import synthetic as syn
from pr2_perception.sim.synthetic import (
    BACKGROUND, NOISE, TABLE, TABLE_TOP_Z, Box, CameraModel, Cylinder,
    add_sensor_noise, default_objects, object_surface_centroid, pack_rgb,
    render_tabletop,
)


@pytest.fixture(scope="module")
def clean():
    return render_tabletop(noise=False)


@pytest.fixture(scope="module")
def noisy():
    return render_tabletop(noise=True, seed=0)


def _unpack(rgb_f32):
    b = np.asarray(rgb_f32, dtype=np.float32).view(np.uint32)
    return np.stack([(b >> 16) & 255, (b >> 8) & 255, b & 255], axis=1).astype(np.uint8)


def _camera_depth(points, cam):
    forward = cam.axes()[0]
    return (points[:, :3].astype(np.float64) - np.asarray(cam.position)) @ forward


def test_rays_shape_unit_and_optical_axis():
    cam = CameraModel()
    o, d = cam.rays()
    assert o.shape == (3,) and d.shape == (cam.width * cam.height, 3)
    assert d.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    img = d.reshape(cam.height, cam.width, 3)
    h, w = cam.height // 2, cam.width // 2
    mean = img[h - 1:h + 1, w - 1:w + 1].reshape(-1, 3).mean(axis=0)
    mean /= np.linalg.norm(mean)
    np.testing.assert_allclose(mean, [np.cos(0.75), 0.0, -np.sin(0.75)], atol=1e-12)


def test_ray_pixel_geometry():
    cam = CameraModel(width=64, height=48)
    _, d = cam.rays()
    img = d.reshape(48, 64, 3)
    fx = 32 / np.tan(0.75)
    # Pixel (u=0, v=0): left of the image is world +y, top is "up" in the image.
    fwd = np.array([np.cos(0.75), 0, -np.sin(0.75)])
    right = np.array([0, -1.0, 0])
    down = np.array([-np.sin(0.75), 0, -np.cos(0.75)])
    expect = fwd + (0.5 - 32) / fx * right + (0.5 - 24) / fx * down
    np.testing.assert_allclose(img[0, 0], expect / np.linalg.norm(expect), atol=1e-12)
    assert img[0, 0, 1] > 0 and img[0, -1, 1] < 0  # u grows towards world -y
    assert img[0, 0, 2] > img[-1, 0, 2]  # v grows downwards


def test_point_count_matches_valid_depth_pixels(clean):
    cam = CameraModel()
    n = len(clean.points)
    assert 250_000 <= n <= 310_000
    assert clean.points.shape == (n, 4) and clean.points.dtype == np.float32
    assert clean.labels.shape == (n,) and clean.labels.dtype == np.int32
    # Every ray points downwards, and anything above the floor is nearer than the
    # floor, so the valid pixels are exactly those whose floor hit is in range.
    o, d = cam.rays()
    assert (d[:, 2] < 0).all()
    floor_depth = (-o[2] / d[:, 2]) * (d @ cam.axes()[0])
    n_valid = int(((floor_depth >= cam.min_depth_m) & (floor_depth <= cam.max_depth_m)).sum())
    assert n == n_valid
    depth = _camera_depth(clean.points, cam)
    assert depth.min() >= cam.min_depth_m - 1e-5 and depth.max() <= cam.max_depth_m + 1e-5
    assert not (clean.labels == NOISE).any()


def test_table_top_points_are_on_the_plane(clean):
    top = clean.points[clean.labels == TABLE]
    assert len(top) > 10_000
    np.testing.assert_allclose(top[:, 2], TABLE_TOP_Z, atol=1e-5)
    assert (np.abs(top[:, 0] - 0.6) <= 0.27 + 1e-5).all()
    assert (np.abs(top[:, 1]) <= 0.455 + 1e-5).all()
    bg = clean.points[clean.labels == BACKGROUND]
    # Background = floor (z == 0) or table sides (below the top, within the footprint).
    on_floor = np.abs(bg[:, 2]) < 1e-5
    side = bg[~on_floor]
    assert on_floor.sum() > 100_000 and len(side) > 1000
    assert (side[:, 2] < TABLE_TOP_Z + 1e-5).all()
    assert (np.abs(side[:, 0] - 0.6) <= 0.27 + 1e-5).all()


def test_object_points_inside_their_primitive(clean):
    assert len(clean.objects) == 5
    for i, obj in enumerate(clean.objects):
        pts = clean.points[clean.labels == i + 1, :3].astype(np.float64)
        assert len(pts) > 200, obj.name
        rel = pts - [obj.x, obj.y, TABLE_TOP_Z]
        if isinstance(obj, Box):
            c, s = np.cos(obj.yaw), np.sin(obj.yaw)
            lx = c * rel[:, 0] + s * rel[:, 1]
            ly = -s * rel[:, 0] + c * rel[:, 1]
            sx, sy, sz = obj.size
            assert (np.abs(lx) <= sx / 2 + 1e-5).all(), obj.name
            assert (np.abs(ly) <= sy / 2 + 1e-5).all(), obj.name
            assert (rel[:, 2] >= -1e-5).all() and (rel[:, 2] <= sz + 1e-5).all()
            # Points lie on the surface: at least one coordinate is on a face.
            on_face = np.minimum.reduce([np.abs(np.abs(lx) - sx / 2),
                                         np.abs(np.abs(ly) - sy / 2),
                                         np.abs(rel[:, 2] - sz)])
            assert (on_face < 1e-5).all(), obj.name
        else:
            r = np.hypot(rel[:, 0], rel[:, 1])
            assert (r <= obj.radius + 1e-5).all()
            assert (rel[:, 2] >= -1e-5).all() and (rel[:, 2] <= obj.height + 1e-5).all()
            on_surf = (np.abs(r - obj.radius) < 1e-5) | (np.abs(rel[:, 2] - obj.height) < 1e-5)
            assert on_surf.all()
            assert (np.abs(rel[:, 2] - obj.height) < 1e-5).sum() > 20  # top cap seen


def test_object_colours_distinct_and_striped(clean):
    rgb = _unpack(clean.points[:, 3])
    dominant = []
    for i, obj in enumerate(clean.objects):
        cols = rgb[clean.labels == i + 1]
        uniq = {tuple(c) for c in np.unique(cols, axis=0)}
        assert uniq == {tuple(obj.color), tuple(obj.color2)}, obj.name
        dominant.append(tuple(obj.color))
    assert len(set(dominant)) == len(dominant)
    top_cols = np.unique(rgb[clean.labels == TABLE], axis=0)
    assert len(top_cols) == 1 and tuple(top_cols[0]) not in dominant


def test_noise_count_equals_occupied_voxels(clean, noisy):
    n_clean = len(clean.points)
    is_noise = noisy.labels == NOISE
    n_noise = int(is_noise.sum())
    keys = np.floor(clean.points[:, :3].astype(np.float64) / 0.02).astype(np.int64)
    n_vox = len(np.unique(keys, axis=0))
    assert n_noise == n_vox
    assert len(noisy.points) == n_clean + n_noise
    # Layout: noise points first, then the clean cloud unchanged.
    assert is_noise[:n_noise].all() and not is_noise[n_noise:].any()
    np.testing.assert_array_equal(noisy.points[n_noise:], clean.points)
    np.testing.assert_array_equal(noisy.labels[n_noise:], clean.labels)


def test_noise_free_voxels_are_centroids(clean):
    flat = render_tabletop(noise=True, noise_sigma_m=0.0)
    n_noise = int((flat.labels == NOISE).sum())
    cent = flat.points[:n_noise, :3].astype(np.float64)
    xyz = clean.points[:, :3].astype(np.float64)
    keys = np.floor(xyz / 0.02).astype(np.int64)
    uk, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.ravel()
    expect = np.stack([np.bincount(inv, weights=xyz[:, k]) for k in range(3)], 1)
    expect /= np.bincount(inv)[:, None]
    # Compare as sets via the voxel key of each centroid (a centroid stays in its voxel).
    ck = np.floor(cent / 0.02).astype(np.int64)
    order_got = np.lexsort(ck.T[::-1])
    np.testing.assert_array_equal(ck[order_got], uk)
    np.testing.assert_allclose(cent[order_got], expect, atol=1e-6)
    # Each noise point's colour is the colour of a clean point in its voxel.
    vox_cols = {(tuple(k), c) for k, c in zip(map(tuple, keys),
                                              clean.points[:, 3].view(np.uint32))}
    got = flat.points[:n_noise, 3].view(np.uint32)
    assert all((tuple(k), c) in vox_cols for k, c in zip(ck[:2000], got[:2000]))


def test_noise_offsets_std(noisy):
    flat = render_tabletop(noise=True, noise_sigma_m=0.0, seed=0)
    n_noise = int((noisy.labels == NOISE).sum())
    off = (noisy.points[:n_noise, :3].astype(np.float64)
           - flat.points[:n_noise, :3].astype(np.float64))
    std = off.std(axis=0)
    np.testing.assert_allclose(std, 0.025, rtol=0.10)
    np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=0.002)


def test_determinism(noisy):
    again = render_tabletop(noise=True, seed=0)
    np.testing.assert_array_equal(again.points.view(np.uint32), noisy.points.view(np.uint32))
    np.testing.assert_array_equal(again.labels, noisy.labels)
    other = render_tabletop(noise=True, seed=1)
    assert other.points.shape == noisy.points.shape
    assert not np.array_equal(other.points, noisy.points)
    n_noise = int((noisy.labels == NOISE).sum())
    np.testing.assert_array_equal(other.points[n_noise:], noisy.points[n_noise:])


def test_pack_rgb_round_trip():
    rng = np.random.default_rng(42)
    cols = rng.integers(0, 256, size=(10_000, 3), dtype=np.uint8)
    cols[0] = (255, 255, 255)
    cols[1] = (0, 0, 0)
    packed = pack_rgb(cols)
    assert packed.dtype == np.float32 and packed.shape == (10_000,)
    assert (packed.view(np.uint32) >> 24 == 0).all()
    np.testing.assert_array_equal(_unpack(packed), cols)
    assert packed[0].view(np.uint32) == 0x00FFFFFF
    # The packed floats survive storage in an (N, 4) float32 array.
    pts = np.zeros((len(cols), 4), np.float32)
    pts[:, 3] = packed
    np.testing.assert_array_equal(_unpack(pts[:, 3]), cols)


def test_add_sensor_noise_direct():
    rng = np.random.default_rng(3)
    xyz = rng.uniform(0, 0.1, size=(5000, 3))
    pts = np.zeros((5000, 4), np.float32)
    pts[:, :3] = xyz
    pts[:, 3] = pack_rgb(np.full((5000, 3), 7, np.uint8))
    out, is_noise = add_sensor_noise(pts, 0.02, 0.01, np.random.default_rng(0))
    assert out.dtype == np.float32 and is_noise.dtype == bool
    n_vox = len(np.unique(np.floor(pts[:, :3].astype(np.float64) / 0.02), axis=0))
    assert is_noise.sum() == n_vox == 125
    np.testing.assert_array_equal(out[~is_noise], pts)
    empty, flags = add_sensor_noise(np.zeros((0, 4), np.float32), 0.02, 0.01,
                                    np.random.default_rng(0))
    assert empty.shape == (0, 4) and flags.shape == (0,)


def test_surface_centroid(clean):
    for i, obj in enumerate(clean.objects):
        c = object_surface_centroid(clean, i + 1)
        assert c.shape == (3,)
        # The visible surface centroid is near the object's footprint centre and
        # above the table, biased towards the camera (smaller x) and up.
        assert np.hypot(c[0] - obj.x, c[1] - obj.y) < 0.1, obj.name
        assert TABLE_TOP_Z < c[2] < TABLE_TOP_Z + 0.21
    with pytest.raises(ValueError):
        object_surface_centroid(clean, 99)


def test_custom_scene_and_no_floor():
    objs = [Cylinder("can", 0.6, 0.0, 0.04, 0.12), Box("cube", 0.5, 0.2, (0.05, 0.05, 0.05), 0.3)]
    cam = CameraModel(width=160, height=120)
    f = render_tabletop(objects=objs, camera=cam, noise=False, include_floor=False)
    labs = set(np.unique(f.labels).tolist())
    assert labs == {BACKGROUND, TABLE, 1, 2}
    assert (f.points[:, 2] > 1e-3).all()  # no floor points
    assert len(f.points) < 160 * 120
    with pytest.raises(TypeError):
        render_tabletop(objects=["not a primitive"], camera=cam, noise=False)


def test_default_objects_layout():
    objs = default_objects()
    assert [o.name for o in objs] == ["biscuits", "soap", "book", "soap2", "glue"]
    book, soap2 = objs[2], objs[3]
    # The realistic hard case: soap2 sits just in front of the book (5.4 cm gap in
    # x, overlapping in y), so the two nearly touch in the image.
    gap_y = (book.y - book.size[1] / 2) - (soap2.y + soap2.size[1] / 2)
    gap_x = (book.x - book.size[0] / 2) - (soap2.x + soap2.size[0] / 2)
    assert gap_y < 0 and 0.05 < gap_x < 0.06
    assert isinstance(objs[4], Cylinder)


def test_render_speed():
    render_tabletop(noise=True)  # warm-up
    t0 = time.perf_counter()
    render_tabletop(noise=True)
    dt = time.perf_counter() - t0
    print(f"render 640x480 with noise: {dt:.3f} s")
    assert dt < 2.0  # generous: the target is < 0.5 s on a slow 2-core machine


def test_pixel_window_culling_matches_brute_force(monkeypatch):
    # Objects near/over the image border and rotated, to stress the window bound.
    objs = default_objects() + [
        Box("edge", 0.45, -0.44, (0.08, 0.06, 0.3), 0.5),
        Cylinder("far", 0.85, 0.4, 0.05, 0.25),
    ]
    cam = CameraModel(width=320, height=240)
    fast = render_tabletop(objects=objs, camera=cam, noise=False)
    monkeypatch.setattr(syn, "_pixel_window", lambda camera, corners: None)
    brute = render_tabletop(objects=objs, camera=cam, noise=False)
    np.testing.assert_array_equal(fast.labels, brute.labels)
    np.testing.assert_array_equal(fast.points.view(np.uint32), brute.points.view(np.uint32))
    assert (fast.labels == 6).sum() > 50 and (fast.labels == 7).sum() > 50
