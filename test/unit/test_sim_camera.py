"""RGBD camera: back-projection exactness (the sampling convention), depth clip, ground truth, noise model."""
import math

import numpy as np
import pytest

p = pytest.importorskip("pybullet")

from pr2_perception.perception.cloud import unpack_rgb  # noqa: E402
from pr2_perception.sim.camera import NOISE_BODY, CameraConfig, RgbdCamera  # noqa: E402

EYE = (0.015, 0.022, 1.38)
LOOK = p.getQuaternionFromEuler([0, 0.75, 0])  # +x forward, pitched down 0.75 rad


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def box(client, half, pos, rgba=(0.7, 0.6, 0.5, 1)):
    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client)
    return p.createMultiBody(0, col, vis, basePosition=pos, physicsClientId=client)


def test_flat_table_comes_out_flat(client):
    table = box(client, [0.27, 0.455, 0.305], [0.6, 0, 0.305])
    frame = RgbdCamera(CameraConfig(noise=False)).render(client, EYE, LOOK)
    top = frame.points[(frame.body == table) & (np.abs(frame.points[:, 0] - 0.6) < 0.25)
                       & (np.abs(frame.points[:, 1]) < 0.43) & (frame.points[:, 2] > 0.59)]
    assert len(top) > 20000
    assert np.abs(top[:, 2] - 0.61).max() < 1e-3
    # the table's extent is right too (intrinsics and extrinsics): edges within a pixel's footprint (~3 mm)
    on_top = frame.points[(frame.body == table) & (np.abs(frame.points[:, 2] - 0.61) < 1e-3)]
    assert on_top[:, 0].min() == pytest.approx(0.33, abs=4e-3)
    assert on_top[:, 1].min() == pytest.approx(-0.455, abs=4e-3)
    assert on_top[:, 1].max() == pytest.approx(0.455, abs=4e-3)


def test_oblique_wall_is_exact(client):
    # a wall y = 0.2 seen at an angle: depth varies along image columns, so a half-pixel error would show
    wall = box(client, [0.4, 0.2, 0.35], [0.8, 0.4, 0.65])
    frame = RgbdCamera(CameraConfig(noise=False)).render(client, EYE, LOOK)
    pts = frame.points[(frame.body == wall) & (frame.points[:, 1] < 0.21)
                       & (np.abs(frame.points[:, 0] - 0.8) < 0.35) & (np.abs(frame.points[:, 2] - 0.65) < 0.3)]
    assert len(pts) > 2000
    assert np.abs(pts[:, 1] - 0.2).max() < 1e-3


def test_depth_clip_ground_truth_and_colour(client):
    near = box(client, [0.05, 0.05, 0.05], [0.35, 0.25, 1.1], rgba=(1, 0, 0, 1))   # ~0.4 m away: clipped
    far = box(client, [0.1, 0.1, 0.1], [1.2, 0.0, 0.5], rgba=(0, 0, 1, 1))
    cam = RgbdCamera(CameraConfig(noise=False, width=160, height=120))
    frame = cam.render(client, EYE, LOOK)
    assert near in set(frame.segmentation.ravel().tolist())       # visible in the image...
    assert not (frame.body == near).any()                          # ...but nearer than 0.5 m: no points
    blue = frame.points[frame.body == far]
    assert len(blue) > 50
    rgb = unpack_rgb(blue[:, 3]).astype(int)
    assert (rgb[:, 2] > rgb[:, 0] + 40).mean() > 0.95                # shaded, but blue
    depth = np.nanmax(frame.depth_m)
    assert 0.5 <= np.nanmin(frame.depth_m) and depth <= 4.5


def test_noise_model_adds_one_point_per_occupied_voxel(client):
    box(client, [0.27, 0.455, 0.305], [0.6, 0, 0.305])
    clean = RgbdCamera(CameraConfig(noise=False)).render(client, EYE, LOOK)
    noisy = RgbdCamera(CameraConfig(noise=True)).render(client, EYE, LOOK, rng=np.random.default_rng(4))
    voxels = np.unique(np.floor(clean.points[:, :3].astype(np.float64) / 0.02).astype(np.int64), axis=0)
    n_noise = int((noisy.body == NOISE_BODY).sum())
    assert n_noise == len(voxels)
    assert len(noisy.points) == len(clean.points) + n_noise
    np.testing.assert_array_equal(noisy.points[n_noise:], clean.points)


def test_vertical_fov_follows_aspect():
    cfg = CameraConfig(width=640, height=480, hfov_rad=1.5)
    assert math.tan(cfg.vfov_rad / 2) == pytest.approx(math.tan(0.75) * 480 / 640)
    with pytest.raises(ValueError):
        CameraConfig(width=0).validate()
