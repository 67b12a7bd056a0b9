"""The simulated RGBD camera's settings (no pybullet: training settings and node configs hold one)."""
import math
from dataclasses import dataclass

from ..head_camera import HEAD_CAMERA_HFOV_RAD
from ..perception.config import ConfigError
from ..validation import Checked, require, spec


@dataclass(frozen=True)
class CameraConfig(Checked):
    error = ConfigError

    width: int = spec(640, ge=1)
    height: int = spec(480, ge=1)
    hfov_rad: float = spec(HEAD_CAMERA_HFOV_RAD, gt=0, lt=math.pi)
    min_depth_m: float = 0.5      # the original's depth clip
    max_depth_m: float = 4.5
    near_m: float = 0.1           # GL clip planes, just outside the depth clip
    far_m: float = 5.0
    noise: bool = True
    noise_leaf_m: float = spec(0.02, gt=0)
    noise_sigma_m: float = spec(0.025, ge=0)

    @property
    def vfov_rad(self):
        return 2.0 * math.atan(math.tan(self.hfov_rad / 2.0) * self.height / self.width)

    def check(self):
        require(0 < self.near_m < self.min_depth_m < self.max_depth_m < self.far_m, "near_m", self.near_m,
                "need 0 < near_m < min_depth_m < max_depth_m < far_m", self.error)
