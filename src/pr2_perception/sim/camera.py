"""RGBD camera for the pybullet world: render RGB + depth + segmentation with TinyRenderer and back-project to an
XYZRGB cloud in the world frame, with the original RoboND noise model on top.

Back-projection inverts pybullet's own projection and view matrices (rather than re-deriving intrinsics) at the
point where TinyRenderer actually samples each pixel. Measured here, that is NOT the pixel centre: TinyRenderer
rasterises bottom-up and samples pixel (u, v) at its lower-left corner, NDC (2u/W - 1, 2(H-1-v)/H - 1). With the
centre convention (u+0.5, v+0.5) a flat table at 1 m comes out tilted by ~1 mm, a wall seen at an angle shifted by
~2 mm; with the measured one both are exact to < 1 um (test_sim_camera checks this).
"""
import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import pybullet as p

from ..perception.cloud import pack_rgb
from .camera_config import CameraConfig
from .synthetic import add_sensor_noise

NOISE_BODY = -1        # ground-truth body of a noise point
# TinyRenderer's own light with z up (measured: passing it renders the very same image as passing none). It is
# fixed in the world, from -x, +y and above: a robot turned to +y sees the faces it leaves in the dark.
DEFAULT_LIGHT_DIRECTION = (-50.0, 30.0, 100.0)
_SEG_BODY_MASK = (1 << 24) - 1


@dataclass
class RgbdFrame:
    points: np.ndarray            # (N,4) float32 world-frame [x, y, z, rgb]
    body: np.ndarray              # (N,) int32 ground truth: pybullet body id per point, NOISE_BODY for noise
    link: np.ndarray              # (N,) int32 link index per point (-1: base link or noise)
    pixel: np.ndarray             # (N,) int64 flat pixel index (v * width + u) per point, -1 for noise
    rgb: np.ndarray               # (H,W,3) uint8 image
    depth_m: np.ndarray           # (H,W) float32 depth along the optical axis, NaN where nothing/clipped
    segmentation: np.ndarray      # (H,W) int32 body id per pixel, -1 for background
    camera_position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    camera_orientation: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))


class RgbdCamera:
    """Renders from a pose whose +x is the viewing direction and +z is up (ROS body convention)."""

    def __init__(self, config: Optional[CameraConfig] = None):
        self.config = config or CameraConfig()
        c = self.config
        self.projection = p.computeProjectionMatrixFOV(
            fov=math.degrees(c.vfov_rad), aspect=c.width / c.height, nearVal=c.near_m, farVal=c.far_m)
        # NDC of the points TinyRenderer samples (row-major, v down; see the module docstring)
        xs = np.arange(c.width) / c.width * 2.0 - 1.0
        ys = (c.height - 1 - np.arange(c.height)) / c.height * 2.0 - 1.0
        self._ndc_x, self._ndc_y = np.meshgrid(xs, ys)

    def view_matrix(self, position, orientation):
        rot = np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        forward, up = rot[:, 0], rot[:, 2]
        eye = np.asarray(position, dtype=np.float64)
        return p.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist())

    def render(self, client, position, orientation, rng=None, light_direction=None) -> RgbdFrame:
        """One frame from the given camera pose. rng (numpy Generator) draws the noise when config.noise is on;
        light_direction (x, y, z towards the light) replaces DEFAULT_LIGHT_DIRECTION."""
        c = self.config
        view = self.view_matrix(position, orientation)
        _, _, rgba, zbuf, seg = p.getCameraImage(
            c.width, c.height, viewMatrix=view, projectionMatrix=self.projection,
            lightDirection=list(light_direction or DEFAULT_LIGHT_DIRECTION),
            renderer=p.ER_TINY_RENDERER, flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            physicsClientId=client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(c.height, c.width, 4)[:, :, :3]
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(c.height, c.width)
        seg = np.asarray(seg, dtype=np.int64).reshape(c.height, c.width)

        # OpenGL depth buffer -> distance along the optical axis
        near, far = c.near_m, c.far_m
        depth = far * near / (far - (far - near) * zbuf)
        valid = (seg >= 0) & (depth >= c.min_depth_m) & (depth <= c.max_depth_m)

        # unproject the sampled points through inverse(projection @ view) (pybullet matrices are column-major)
        proj = np.asarray(self.projection).reshape(4, 4).T
        view_m = np.asarray(view).reshape(4, 4).T
        inv = np.linalg.inv(proj @ view_m)
        ndc = np.stack([self._ndc_x[valid], self._ndc_y[valid], 2.0 * zbuf[valid] - 1.0,
                        np.ones(int(valid.sum()))])
        world = inv @ ndc
        xyz = (world[:3] / world[3]).T

        body = np.where(seg >= 0, seg & _SEG_BODY_MASK, -1)
        link = np.where(seg >= 0, (seg >> 24) - 1, -1)
        points = np.empty((len(xyz), 4), dtype=np.float32)
        points[:, :3] = xyz
        points[:, 3] = pack_rgb(rgb[valid])
        frame = RgbdFrame(points=points, body=body[valid].astype(np.int32), link=link[valid].astype(np.int32),
                          pixel=np.flatnonzero(valid).astype(np.int64),
                          rgb=rgb.copy(), depth_m=np.where(valid, depth, np.nan).astype(np.float32),
                          segmentation=body.astype(np.int32),
                          camera_position=np.asarray(position, dtype=np.float64),
                          camera_orientation=np.asarray(orientation, dtype=np.float64))
        if c.noise:
            frame = add_noise(frame, c.noise_leaf_m, c.noise_sigma_m, rng or np.random.default_rng())
        return frame


def random_light_direction(rng, elevation_deg=(35.0, 75.0)):
    """A light from any side (azimuth uniform) at a random height: what a robot turned to any heading sees, for
    training views (the default light is about 60 degrees up)."""
    azimuth = rng.uniform(0.0, 2.0 * math.pi)
    elevation = math.radians(rng.uniform(*elevation_deg))
    return (math.cos(azimuth) * math.cos(elevation), math.sin(azimuth) * math.cos(elevation), math.sin(elevation))


def add_noise(frame: RgbdFrame, leaf_m, sigma_m, rng) -> RgbdFrame:
    """The original noise model on a clean frame: noisy voxel centroids concatenated with the clean cloud; the
    noise points' ground truth is NOISE_BODY."""
    noisy, is_noise = add_sensor_noise(frame.points, leaf_m, sigma_m, rng)
    n_noise = int(is_noise.sum())
    pad = np.full(n_noise, NOISE_BODY, dtype=np.int32)
    return RgbdFrame(points=noisy, body=np.concatenate([pad, frame.body]),
                     link=np.concatenate([np.full(n_noise, -1, dtype=np.int32), frame.link]),
                     pixel=np.concatenate([np.full(n_noise, -1, dtype=np.int64), frame.pixel]),
                     rgb=frame.rgb, depth_m=frame.depth_m, segmentation=frame.segmentation,
                     camera_position=frame.camera_position, camera_orientation=frame.camera_orientation)
