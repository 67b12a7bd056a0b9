"""Typed pipeline configuration, loaded from YAML (config/perception.yaml), a rosparam dict or a dynamic_reconfigure
update (pr2_perception.validation: unknown keys and bad values raise ConfigError naming the key, e.g.
``voxel_grid.leaf_size_m = -0.01: must be > 0``), so a typo in a launch file fails at start-up instead of silently
using a default.
"""
import dataclasses
import re
from dataclasses import dataclass
from typing import Optional, Tuple

from ..validation import Checked, InputError, field_docs, require, spec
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
    # a sparser cloud (a lower camera resolution, a farther table) has fewer points per surface voxel, while the
    # noise stays one point per voxel: the minimum follows the cloud, min(min_points_per_voxel, max(2, the median
    # count of the voxels holding 2 or more points, halved)) (measured, scene 3: that median is 8 at 640x480,
    # 17 at 1024x576, 2 at 320x240, where a fixed minimum of 3 deletes most surfaces)
    density_adaptive: bool = spec(True, doc="lower the per-voxel minimum for sparse clouds (never below 2)")


@dataclass(frozen=True)
class PassthroughLimit(_Config):
    axis: str = spec(choices=("x", "y", "z"))
    min_m: float = spec()
    max_m: float = spec()

    def check(self):
        require(self.min_m < self.max_m, "min_m", self.min_m, f"must be < max_m ({self.max_m})", self.error)


@dataclass(frozen=True)
class PlaneConfig(_Config):
    """RANSAC plane fit separating the table (inliers) from the objects. With max_planes > 1 (a two-tier table, a
    shelf) the biggest plane is removed and the next one fitted on what is left, up to max_planes, while a plane
    keeps at least extra_min_inliers points: far more than any object's face (measured: the biggest face of the
    course's objects, snacks' front, is about 370 points at the 1 cm leaf), so only tiers and their risers go."""
    distance_threshold_m: float = spec(0.01, gt=0, doc="RANSAC inlier distance to the table plane (m)")
    max_iterations: int = spec(100, ge=1, doc="RANSAC iterations")
    max_ransac_points: int = spec(2000, ge=0, doc="RANSAC on at most this many points, evenly spaced, then the "
                                  "plane refitted to all (0: on all points)")
    min_inliers: int = spec(100, ge=3, doc="fewer inliers: no table plane")
    max_planes: int = spec(1, ge=1, doc="planes removed in turn, biggest first (more than 1: tiers, shelves)")
    extra_min_inliers: int = spec(800, ge=3, doc="a plane after the first needs this many inliers")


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
class ObjectFilterConfig(_Config):
    """Clusters that cannot be objects on the table: too flat (their top within min_height_m of the table plane,
    or below it: the table's front edge, a sheet of noise), a line (one voxel wide: mixed pixels along a camera ray)
    or cut by the crop box's sides (a side table, a dropbox rim, whatever the crop slices through): dropped."""
    enabled: bool = spec(True, doc="drop clusters that cannot be objects on the table")
    min_height_m: float = spec(0.015, ge=0, doc="a cluster's top must rise this far above the table plane (m)")
    clip_margin_m: float = spec(0.005, ge=0, doc="a cluster this close to an x or y crop limit is cut by it (m)")
    # measured in the challenge world: a box edge seen side-on leaves a veil of mixed depth pixels along the camera
    # rays behind it, one voxel wide (0.5 mm across it), 8-21 voxels long, labelled as the box at 0.56-0.75; the
    # thinnest cluster of 28 clutter layouts (pieces of half-hidden objects included) spreads 5.0 mm
    min_thickness_m: float = spec(0.002, ge=0, doc="a cluster whose points spread less than this across its long "
                                  "axis (std along the second principal axis) is a line, not an object (m)")


@dataclass(frozen=True)
class SplittingConfig(_Config):
    """Clusters that may hold several objects (unknown, or labelled below split_below_confidence) are split and each
    part labelled again; a split is kept only when the classifier confirms it (perception/splitting.py): re-clustered
    finer (gaps down to about the fine tolerances), then cut into convex patches (touching objects meet in a concave
    crease), then, for a cluster nothing could name, cut straight where the colours change. The other way round, an
    unknown piece of a labelled object joins it."""
    enabled: bool = spec(True, doc="split clusters that may hold several objects, keep splits the classifier confirms")
    split_below_confidence: float = spec(0.8, ge=0, le=1, doc="a labelled cluster below this confidence is tried too")
    # extents are measured on voxel centroids, and a class's largest is the largest of a few hundred sampled views:
    # one object seen from a view training never sampled comes out a few mm larger (the book lying flat in scene 3:
    # 2-3 mm), and each such try costs ~40 ms of splits that the classifier then rejects
    larger_margin_m: float = spec(0.005, ge=0, doc="a confidently labelled cluster is tried too when an extent exceeds "
                                  "the largest its label had in training by more than this (m)")
    fine_tolerance_m: float = spec(0.008, ge=0, doc="finer re-clustering tolerance, on voxels half as big (m; 0: off)")
    finer_tolerance_m: float = spec(0.0045, ge=0, doc="a second, finer re-clustering tolerance (m; 0: off)")
    table_skirt_m: float = spec(0.008, ge=0, doc="points this close above the table plane are left out (m)")
    convex_patches: bool = spec(True, doc="split at concave creases (touching objects)")
    crease_threshold: float = spec(0.03, gt=0, doc="convex patches: a voxel whose neighbours rise in front of its "
                                   "tangent plane by this x patch_radius_m on average is on a crease")
    patch_leaf_m: float = spec(0.004, gt=0, doc="convex patches: voxel edge (m)")
    patch_normal_radius_m: float = spec(0.015, gt=0, doc="convex patches: normal radius (m)")
    patch_radius_m: float = spec(0.015, gt=0, doc="convex patches: the neighbourhood a crease is measured over (m)")
    min_patch_voxels: int = spec(30, ge=1, doc="fine voxels a component or patch needs to be a part of its own")
    cut_directions: int = spec(4, ge=0, doc="an unknown cluster: straight cuts tried, one per direction, where "
                               "the colours differ most (0: none)")
    max_depth: int = spec(4, ge=1, doc="parts that may still hold several objects are split again, to this depth")
    # an object behind a narrower one comes out in two pieces as far apart as the one in front is wide (measured
    # in clutter: 2.2-5.8 cm); the classifier has the last word, so reaching further only costs a few more tries
    join_within_m: float = spec(0.08, ge=0, doc="an unknown cluster this close to a labelled one joins it if "
                                "together they keep its label: an object split in two by one in front (m; 0: off)")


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
    object_filter: ObjectFilterConfig = ObjectFilterConfig()
    splitting: SplittingConfig = SplittingConfig()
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




# --- a flat view of every parameter, for dynamic_reconfigure (whose names cannot nest) ---

PASSTHROUGH_AXES = ("z", "y", "x")     # the order enabled limits are applied in; z first: it drops the most
_NO_LIMIT_M = 10.0                      # the bounds shown for an axis without a limit


def _sections():
    return {"outlier_removal": OutlierRemovalConfig, "voxel_grid": VoxelGridConfig, "plane": PlaneConfig,
            "clustering": ClusteringConfig, "object_filter": ObjectFilterConfig, "splitting": SplittingConfig}


def flat_parameters():
    """[(name, type, default, doc)] of every pipeline parameter as one flat name (section_field), in a fixed
    order: what cfg/Perception.cfg declares and what to_flat/from_flat read and write."""
    defaults, out = PipelineConfig(), []
    docs = field_docs(PipelineConfig)
    out.append(("backend", str, defaults.backend, docs["backend"]))
    out.append(("filter_stages", str, ",".join(defaults.filter_order), "filter stages in order, comma-separated: "
                + ", ".join(FILTER_STAGES)))
    for section, cls in _sections().items():
        docs = field_docs(cls)
        for name, value in dataclasses.asdict(getattr(defaults, section)).items():
            out.append((f"{section}_{name}", type(value), value, docs[name] or name))
    limits = {limit.axis: limit for limit in defaults.passthrough}
    for axis in PASSTHROUGH_AXES:
        on = axis in limits
        out.append((f"passthrough_{axis}_enabled", bool, on, f"crop along {axis}"))
        out.append((f"passthrough_{axis}_min_m", float, limits[axis].min_m if on else -_NO_LIMIT_M,
                    f"keep {axis} >= this (m)"))
        out.append((f"passthrough_{axis}_max_m", float, limits[axis].max_m if on else _NO_LIMIT_M,
                    f"keep {axis} <= this (m)"))
    out.append(("max_input_points", int, defaults.max_input_points, "larger clouds are refused"))
    return out


def to_flat(config: PipelineConfig) -> dict:
    """name -> value of every flat parameter (see flat_parameters). Several limits on one axis become their
    intersection (the same crop)."""
    flat = {"backend": config.backend, "filter_stages": ",".join(config.filter_order),
            "max_input_points": config.max_input_points}
    for section in _sections():
        for name, value in dataclasses.asdict(getattr(config, section)).items():
            flat[f"{section}_{name}"] = value
    for axis in PASSTHROUGH_AXES:
        limits = [limit for limit in config.passthrough if limit.axis == axis]
        flat[f"passthrough_{axis}_enabled"] = bool(limits)
        flat[f"passthrough_{axis}_min_m"] = max((lim.min_m for lim in limits), default=-_NO_LIMIT_M)
        flat[f"passthrough_{axis}_max_m"] = min((lim.max_m for lim in limits), default=_NO_LIMIT_M)
    return flat


def from_flat(flat: dict) -> PipelineConfig:
    """The PipelineConfig of a complete set of flat values; ConfigError naming the flat parameter (and keeping
    nothing half-applied: the caller keeps its old config)."""
    missing = sorted({name for name, *_ in flat_parameters()} - set(flat))
    if missing:
        raise ConfigError(f"{missing[0]} is required")
    data = {"backend": flat["backend"], "max_input_points": flat["max_input_points"]}
    order = flat["filter_stages"]
    data["filter_order"] = [s.strip() for s in order.split(",") if s.strip()] if isinstance(order, str) else order
    for section, cls in _sections().items():
        data[section] = {f.name: flat[f"{section}_{f.name}"] for f in dataclasses.fields(cls)}
    data["passthrough"] = []
    for axis in PASSTHROUGH_AXES:
        enabled = flat[f"passthrough_{axis}_enabled"]
        if not isinstance(enabled, bool):
            raise ConfigError(f"passthrough_{axis}_enabled = {enabled!r}: expected true or false")
        if enabled:
            data["passthrough"].append({"axis": axis, "min_m": flat[f"passthrough_{axis}_min_m"],
                                        "max_m": flat[f"passthrough_{axis}_max_m"]})
    try:
        return PipelineConfig.from_dict(data)
    except ConfigError as exc:
        raise ConfigError(_flat_name(str(exc), [limit["axis"] for limit in data["passthrough"]])) from None


def _flat_name(message, axes):
    """A nested key in a message as its flat name: 'voxel_grid.leaf_size_m = ...' -> 'voxel_grid_leaf_size_m = ...',
    'passthrough[1].min_m' -> 'passthrough_<the second enabled axis>_min_m'."""
    message = re.sub(r"\b(outlier_removal|voxel_grid|plane|clustering|object_filter|splitting)\.", r"\1_", message)
    message = re.sub(r"^filter_order\b", "filter_stages", message)
    return re.sub(r"passthrough\[(\d+)\]\.", lambda m: f"passthrough_{axes[int(m.group(1))]}_", message)


__all__ = ["PipelineConfig", "OutlierRemovalConfig", "VoxelGridConfig", "PassthroughLimit", "PlaneConfig",
           "ClusteringConfig", "ObjectFilterConfig", "SplittingConfig", "ConfigError", "FILTER_STAGES", "BACKENDS",
           "flat_parameters", "to_flat", "from_flat"]
