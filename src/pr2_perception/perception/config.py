"""Typed pipeline configuration, loaded from YAML (config/perception.yaml), a rosparam dict or a dynamic_reconfigure
update (pr2_perception.validation: unknown keys and bad values raise ConfigError naming the key, e.g.
``voxel_grid.leaf_size_m = -0.01: must be > 0``), so a typo in a launch file fails at start-up instead of silently
using a default.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

from ..validation import Checked, InputError, require, spec
from ..yaml_file import read_yaml

FILTER_STAGES = ("outlier_removal", "voxel_grid", "passthrough")
BACKENDS = ("auto", "pcl", "open3d")


class ConfigError(InputError):
    """A configuration value is unknown, of the wrong type or out of range; the message names the key."""


class _Config(Checked):
    error = ConfigError


@dataclass(frozen=True)
class OutlierRemovalConfig(_Config):
    """Statistical outlier removal: drop points whose mean distance to their mean_k neighbours is more than
    std_dev_mul_thresh standard deviations above the cloud's mean. Off by default: see config/perception.yaml."""
    enabled: bool = spec(False, doc="statistical outlier removal (off by default: the voxel minimum drops the noise)")
    mean_k: int = spec(20, ge=1, doc="neighbours per point")
    std_dev_mul_thresh: float = spec(2.0, ge=0, doc="standard deviations above the mean distance that are outliers")


@dataclass(frozen=True)
class VoxelGridConfig(_Config):
    """Voxel-grid downsampling. min_points_per_voxel > 1 also drops sparse voxels (PCL's
    setMinimumPointsNumberPerVoxel): isolated noise points fall alone in a voxel, surfaces fill theirs."""
    enabled: bool = spec(True, doc="voxel-grid downsampling on")
    leaf_size_m: float = spec(0.01, gt=0, doc="voxel edge (m)")
    min_points_per_voxel: int = spec(3, ge=1, doc="voxels with fewer points are dropped (sensor noise)")


@dataclass(frozen=True)
class PassthroughLimit(_Config):
    axis: str = spec(choices=("x", "y", "z"))
    min_m: float = spec()
    max_m: float = spec()

    def check(self):
        require(self.min_m < self.max_m, "min_m", self.min_m, f"must be < max_m ({self.max_m})", self.error)


@dataclass(frozen=True)
class PlaneConfig(_Config):
    """RANSAC plane fit separating the table (inliers) from the objects."""
    distance_threshold_m: float = spec(0.01, gt=0, doc="RANSAC inlier distance to the table plane (m)")
    max_iterations: int = spec(100, ge=1, doc="RANSAC iterations")
    min_inliers: int = spec(100, ge=3, doc="fewer inliers: no table plane")


@dataclass(frozen=True)
class ClusteringConfig(_Config):
    """Euclidean clustering; clusters outside [min_cluster_size, max_cluster_size] points are dropped, as PCL does."""
    cluster_tolerance_m: float = spec(0.02, gt=0, doc="Euclidean cluster tolerance (m)")
    min_cluster_size: int = spec(8, ge=1, doc="smallest cluster kept (points)")
    max_cluster_size: int = spec(25000, ge=1, doc="largest cluster kept (points)")

    def check(self):
        require(self.min_cluster_size <= self.max_cluster_size, "min_cluster_size", self.min_cluster_size,
                f"must be <= max_cluster_size ({self.max_cluster_size})", self.error)


@dataclass(frozen=True)
class PipelineConfig(_Config):
    backend: str = spec("auto", choices=BACKENDS, doc="auto (python-pcl when importable, else Open3D), pcl, open3d")
    # order of the filter stages; plane segmentation and clustering always follow
    filter_order: Tuple[str, ...] = ("passthrough", "voxel_grid", "outlier_removal")
    outlier_removal: OutlierRemovalConfig = OutlierRemovalConfig()
    voxel_grid: VoxelGridConfig = VoxelGridConfig()
    passthrough: Tuple[PassthroughLimit, ...] = (
        PassthroughLimit("z", 0.6, 1.1), PassthroughLimit("y", -0.5, 0.5))
    plane: PlaneConfig = PlaneConfig()
    clustering: ClusteringConfig = ClusteringConfig()
    # a larger cloud is refused with a reason instead of stalling the caller
    max_input_points: int = spec(5_000_000, ge=1, doc="larger clouds are refused")

    def check(self):
        for stage in self.filter_order:
            require(stage in FILTER_STAGES, "filter_order", stage, f"stages are {', '.join(FILTER_STAGES)}",
                    self.error)
        require(len(set(self.filter_order)) == len(self.filter_order), "filter_order", list(self.filter_order),
                "lists a stage twice", self.error)

    @classmethod
    def from_dict(cls, data: Optional[dict] = None, key="", complete=False):
        """From a plain dict (parsed YAML or rospy.get_param('~')); missing keys keep their defaults."""
        return super().from_dict({} if data is None else data, key, complete)

    @classmethod
    def from_yaml(cls, path):
        data = read_yaml(path, ConfigError, "pipeline config")
        if data is not None and not isinstance(data, dict):
            raise ConfigError(f"pipeline config {path}: expected a mapping at the top level")
        try:
            return cls.from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None


__all__ = ["PipelineConfig", "OutlierRemovalConfig", "VoxelGridConfig", "PassthroughLimit", "PlaneConfig",
           "ClusteringConfig", "ConfigError", "FILTER_STAGES", "BACKENDS"]
