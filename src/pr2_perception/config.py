"""Typed pipeline configuration, loaded from YAML (config/perception.yaml) or a rosparam dict.

Unknown keys and out-of-range values raise ConfigError naming the key (e.g. ``voxel_grid.leaf_size_m``), so a typo
in a launch file fails at start-up instead of silently using a default.
"""
import dataclasses
import math
from dataclasses import dataclass
from typing import Optional, Tuple

from .yaml_file import read_yaml

FILTER_STAGES = ("outlier_removal", "voxel_grid", "passthrough")
BACKENDS = ("auto", "pcl", "open3d")


class ConfigError(ValueError):
    """A configuration value is unknown, of the wrong type or out of range; the message names the key."""


@dataclass(frozen=True)
class OutlierRemovalConfig:
    """Statistical outlier removal: drop points whose mean distance to their mean_k neighbours is more than
    std_dev_mul_thresh standard deviations above the cloud's mean. Off by default: see config/perception.yaml."""
    enabled: bool = False
    mean_k: int = 20
    std_dev_mul_thresh: float = 2.0

    def validate(self, key):
        _check(self.mean_k >= 1, f"{key}.mean_k", self.mean_k, "must be >= 1")
        _check(self.std_dev_mul_thresh >= 0, f"{key}.std_dev_mul_thresh", self.std_dev_mul_thresh, "must be >= 0")


@dataclass(frozen=True)
class VoxelGridConfig:
    """Voxel-grid downsampling. min_points_per_voxel > 1 also drops sparse voxels (PCL's
    setMinimumPointsNumberPerVoxel): isolated noise points fall alone in a voxel, surfaces fill theirs."""
    enabled: bool = True
    leaf_size_m: float = 0.01
    min_points_per_voxel: int = 3

    def validate(self, key):
        _check(self.leaf_size_m > 0, f"{key}.leaf_size_m", self.leaf_size_m, "must be > 0")
        _check(self.min_points_per_voxel >= 1, f"{key}.min_points_per_voxel", self.min_points_per_voxel,
               "must be >= 1")


@dataclass(frozen=True)
class PassthroughLimit:
    axis: str
    min_m: float
    max_m: float

    def validate(self, key):
        _check(self.axis in ("x", "y", "z"), f"{key}.axis", self.axis, "must be x, y or z")
        _check(self.min_m < self.max_m, f"{key}.min_m", self.min_m, f"must be < max_m ({self.max_m})")


@dataclass(frozen=True)
class PlaneConfig:
    """RANSAC plane fit separating the table (inliers) from the objects."""
    distance_threshold_m: float = 0.01
    max_iterations: int = 100
    min_inliers: int = 100

    def validate(self, key):
        _check(self.distance_threshold_m > 0, f"{key}.distance_threshold_m", self.distance_threshold_m, "must be > 0")
        _check(self.max_iterations >= 1, f"{key}.max_iterations", self.max_iterations, "must be >= 1")
        _check(self.min_inliers >= 3, f"{key}.min_inliers", self.min_inliers, "must be >= 3")


@dataclass(frozen=True)
class ClusteringConfig:
    """Euclidean clustering; clusters outside [min_cluster_size, max_cluster_size] points are dropped, as PCL does."""
    cluster_tolerance_m: float = 0.02
    min_cluster_size: int = 8
    max_cluster_size: int = 25000

    def validate(self, key):
        _check(self.cluster_tolerance_m > 0, f"{key}.cluster_tolerance_m", self.cluster_tolerance_m, "must be > 0")
        _check(self.min_cluster_size >= 1, f"{key}.min_cluster_size", self.min_cluster_size, "must be >= 1")
        _check(self.min_cluster_size <= self.max_cluster_size, f"{key}.min_cluster_size", self.min_cluster_size,
               f"must be <= max_cluster_size ({self.max_cluster_size})")


@dataclass(frozen=True)
class PipelineConfig:
    backend: str = "auto"
    # order of the filter stages; plane segmentation and clustering always follow
    filter_order: Tuple[str, ...] = ("passthrough", "voxel_grid", "outlier_removal")
    outlier_removal: OutlierRemovalConfig = OutlierRemovalConfig()
    voxel_grid: VoxelGridConfig = VoxelGridConfig()
    passthrough: Tuple[PassthroughLimit, ...] = (
        PassthroughLimit("z", 0.6, 1.1), PassthroughLimit("y", -0.5, 0.5))
    plane: PlaneConfig = PlaneConfig()
    clustering: ClusteringConfig = ClusteringConfig()
    # a larger cloud is refused with a reason instead of stalling the caller
    max_input_points: int = 5_000_000

    def validate(self):
        _check(self.backend in BACKENDS, "backend", self.backend, f"must be one of {', '.join(BACKENDS)}")
        for stage in self.filter_order:
            _check(stage in FILTER_STAGES, "filter_order", stage, f"stages are {', '.join(FILTER_STAGES)}")
        _check(len(set(self.filter_order)) == len(self.filter_order), "filter_order", list(self.filter_order),
               "lists a stage twice")
        self.outlier_removal.validate("outlier_removal")
        self.voxel_grid.validate("voxel_grid")
        for i, limit in enumerate(self.passthrough):
            limit.validate(f"passthrough[{i}]")
        self.plane.validate("plane")
        self.clustering.validate("clustering")
        _check(self.max_input_points >= 1, "max_input_points", self.max_input_points, "must be >= 1")
        return self

    @classmethod
    def from_dict(cls, data: Optional[dict]):
        """Build from a plain dict (parsed YAML or rospy.get_param('~')); missing keys keep their defaults."""
        data = {} if data is None else data
        _reject_unknown(data, cls, "")  # also refuses a non-mapping, which dict() would mangle or raise on
        data = dict(data)
        kwargs = {}
        for name, sub in (("outlier_removal", OutlierRemovalConfig), ("voxel_grid", VoxelGridConfig),
                          ("plane", PlaneConfig), ("clustering", ClusteringConfig)):
            if name in data:
                kwargs[name] = _section(sub, data[name], name)
        if "passthrough" in data:
            limits = data["passthrough"] or []
            if not isinstance(limits, list):
                raise ConfigError(f"passthrough: expected a list of {{axis, min_m, max_m}}, got {limits!r}")
            kwargs["passthrough"] = tuple(_section(PassthroughLimit, item, f"passthrough[{i}]", required=True)
                                          for i, item in enumerate(limits))
        if "filter_order" in data:
            order = data["filter_order"]
            if not isinstance(order, list):
                raise ConfigError(f"filter_order: expected a list of stage names, got {order!r}")
            kwargs["filter_order"] = tuple(order)
        for name in ("backend", "max_input_points"):
            if name in data:
                kwargs[name] = _typed(cls, name, data[name], name)
        return cls(**kwargs).validate()

    @classmethod
    def from_yaml(cls, path):
        data = read_yaml(path, ConfigError, "pipeline config")
        if data is not None and not isinstance(data, dict):
            raise ConfigError(f"pipeline config {path}: expected a mapping at the top level")
        try:
            return cls.from_dict(data)
        except ConfigError as exc:
            raise ConfigError(f"{path}: {exc}") from None

    def to_dict(self):
        return dataclasses.asdict(self)


def _check(ok, key, value, why):
    if not ok:
        raise ConfigError(f"{key} = {value!r}: {why}")


def _reject_unknown(data, cls, prefix):
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {data!r}")
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ConfigError(f"unknown key {prefix}{unknown[0]} (known: {', '.join(sorted(known))})")


def _typed(cls, name, value, key):
    """Coerce a scalar to the dataclass field's type (ints stay ints: 10.5 is not a valid mean_k)."""
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    kind = f.type if isinstance(f.type, type) else type(f.default)
    if kind is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {value!r}: expected true or false")
        return value
    if kind is int:
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or (isinstance(value, float) and not math.isfinite(value))  # int() of inf/nan would raise
                or int(value) != value):
            raise ConfigError(f"{key} = {value!r}: expected a whole number")
        return int(value)
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{key} = {value!r}: expected a finite number")
        return float(value)
    if kind is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {value!r}: expected a string")
        return value
    return value


def _section(cls, data, key, required=False):
    _reject_unknown(data, cls, f"{key}.")
    kwargs = {name: _typed(cls, name, value, f"{key}.{name}") for name, value in data.items()}
    if required:
        needed = [f.name for f in dataclasses.fields(cls) if f.default is dataclasses.MISSING]
        absent = [n for n in needed if n not in kwargs]
        if absent:
            raise ConfigError(f"{key}.{absent[0]} is required")
    return cls(**kwargs)


__all__ = ["PipelineConfig", "OutlierRemovalConfig", "VoxelGridConfig", "PassthroughLimit", "PlaneConfig",
           "ClusteringConfig", "ConfigError", "FILTER_STAGES", "BACKENDS"]
