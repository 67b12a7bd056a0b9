"""Training data for the object classifier (the seed's feature_capture.py / train_svm.py, ROS-free): the training
set file, the model list, and how a captured training cloud becomes the cluster the classifier sees.

Capture lives in training_capture (scripts/feature_capture.py), fitting in training_fit (scripts/train_svm.py).

Training clouds go through the run-time pipeline's own stages (voxel grid with its per-voxel minimum, statistical
outlier removal, Euclidean clustering, same backend and parameters as config/perception.yaml), so a training sample
is exactly what the classifier sees at run time: a downsampled 1 cm cluster. Only the two stages that need a table
change: the passthrough becomes a box around the spot where the training model floats (it cuts away the robot's
base, which the head camera also sees), and no table plane is removed (there is none). The largest cluster is the
sample; the simulator's ground truth is never read.

The training set is an .npz readable with np.load(allow_pickle=False) (no pickle anywhere: a pickle runs code when
loaded), written atomically. Besides the features it keeps the raw clusters (all points concatenated + offsets), so
train_svm can recompute features with other options (bins, HSV/RGB, shape) without capturing again.
"""
import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Sequence

import numpy as np

from .atomic import atomic_write  # noqa: F401  (re-exported: training_fit and tests use it from here)
from .config import ConfigError, PassthroughLimit, PipelineConfig
from .features import FeatureConfig, extract_features
from .pipeline import PerceptionPipeline
from .yaml_file import read_yaml

FORMAT = "pr2_perception.training_set"
FORMAT_VERSION = 1
# half size of the box kept around TRAINING_POSITION: holds the largest object (snacks, 0.31 m diagonal) in any
# orientation, and leaves out the robot base (its top is at z 0.31, the box starts at 0.42)
TRAINING_REGION_HALF_M = 0.30
# arrays of a training-set file: name -> (dtype, ndim); "unicode" is any numpy str dtype
NPZ_ARRAYS = {
    "format": ("unicode", 0), "format_version": ("int64", 0),
    "features": ("float64", 2), "labels": ("unicode", 1), "feature_config_json": ("unicode", 0),
    "models": ("unicode", 1), "model_counts": ("int64", 1), "invalid_counts": ("int64", 1),
    "failed_captures": ("int64", 1), "seed": ("int64", 0), "settings_json": ("unicode", 0),
    "cluster_points": ("float32", 2), "cluster_offsets": ("int64", 1),
}


class TrainingSetError(ValueError):
    """A training-set file that cannot be read or is inconsistent; the message names the file and the problem."""


# --- where things are ---

def package_root() -> Optional[Path]:
    """The package source folder (holds package.xml) when running from a checkout, else None (installed)."""
    root = Path(__file__).resolve().parents[2]
    return root if (root / "package.xml").is_file() else None


def results_dir() -> Path:
    """Default output folder: <package>/results in a checkout, else $ROS_HOME/pr2_perception (~/.ros/...).
    Never the working directory (rosrun/roslaunch start nodes in varying folders)."""
    root = package_root()
    if root is not None:
        return root / "results"
    return Path(os.environ.get("ROS_HOME") or Path.home() / ".ros") / "pr2_perception"


def config_path(name) -> Optional[Path]:
    root = package_root()
    path = root / "config" / name if root is not None else None
    return path if path is not None and path.is_file() else None


DEFAULT_TRAINING_SET_NAME = "training_set.npz"
DEFAULT_MODEL_NAME = "model.npz"


# --- inputs ---

def read_model_names(specs: Sequence[str]) -> List[str]:
    """Model names from names and/or pick-list YAML files (object_list: [{name, group}, ...]), in order, without
    repeats. An argument is a file when it ends in .yaml/.yml or is an existing file."""
    names = []
    for spec in specs:
        spec = str(spec)
        if spec.endswith((".yaml", ".yml")) or os.path.isfile(spec):
            names.extend(_pick_list_names(spec))
        elif spec.strip():
            names.extend(n for n in spec.split(",") if n.strip())
    names = [n.strip() for n in names]
    if not names:
        raise ConfigError("no model names given")
    return list(dict.fromkeys(names))


def _pick_list_names(path):
    data = read_yaml(path, ConfigError, "pick list")
    items = data.get("object_list") if isinstance(data, dict) else None
    if not isinstance(items, list) or not items:
        raise ConfigError(f"pick list {path}: expected object_list: [{{name: ..., group: ...}}, ...]")
    names = []
    for i, item in enumerate(items):
        name = item.get("name") if isinstance(item, dict) else None
        if not isinstance(name, str) or not name:
            raise ConfigError(f"pick list {path}: object_list[{i}] has no name")
        names.append(name)
    return names


def read_feature_config(path, base: Optional[FeatureConfig] = None) -> FeatureConfig:
    """A FeatureConfig from YAML: its fields at the top level or under a `features:` key; missing fields keep
    `base`'s values."""
    data = read_yaml(path, ConfigError, "feature config") or {}
    if isinstance(data, dict) and "features" in data:
        data = data["features"]
    if not isinstance(data, dict):
        raise ConfigError(f"feature config {path}: expected a mapping of FeatureConfig fields")
    merged = dict((base or FeatureConfig()).to_dict(), **data)
    try:
        return FeatureConfig.from_dict(merged)
    except (ConfigError, TypeError) as exc:
        raise ConfigError(f"feature config {path}: {exc}") from None


def add_feature_options(parser, default_config_help):
    group = parser.add_argument_group("features (default: %s)" % default_config_help)
    group.add_argument("--feature-config", metavar="YAML",
                       help="FeatureConfig fields (top level or under features:), e.g. {color_bins: 64}")
    group.add_argument("--color-bins", type=int, help="colour histogram bins per channel")
    group.add_argument("--normal-bins", type=int, help="normal histogram bins per component")
    group.add_argument("--normal-radius", type=float, metavar="M", help="normal estimation radius (m)")
    group.add_argument("--rgb", dest="using_hsv", action="store_false", default=None,
                       help="RGB colour histograms instead of HSV")
    group.add_argument("--shape", dest="include_shape", action="store_true", default=None,
                       help="append the PCA shape descriptor")
    group.add_argument("--no-shape", dest="include_shape", action="store_false", help="leave it out")


def feature_config_from_args(args, base: FeatureConfig) -> FeatureConfig:
    config = read_feature_config(args.feature_config, base) if args.feature_config else base
    changes = {k: v for k, v in (("color_bins", args.color_bins), ("normal_bins", args.normal_bins),
                                 ("normal_radius_m", args.normal_radius), ("using_hsv", args.using_hsv),
                                 ("include_shape", args.include_shape)) if v is not None}
    return dataclasses.replace(config, **changes) if changes else config


# --- training cloud -> cluster -> features ---

def training_pipeline_config(base: PipelineConfig, centre=None,
                             half_size_m=TRAINING_REGION_HALF_M) -> PipelineConfig:
    """The run-time config for a training cloud: same backend, voxel grid, outlier removal, clustering and stage
    order; the passthrough keeps a box around the training model instead of the table top, and no plane is ever
    taken as a table (min_inliers above any cloud's size). centre: where the model floats (default: the
    simulator's TRAINING_POSITION)."""
    if centre is None:
        from .sim.world import TRAINING_POSITION  # pybullet is imported only when a cloud is processed
        centre = TRAINING_POSITION
    box = tuple(PassthroughLimit(axis, float(c - half_size_m), float(c + half_size_m))
                for axis, c in zip("xyz", centre))
    order = tuple(base.filter_order)
    if "passthrough" not in order:  # the box must go first: it is what removes the robot base
        order = ("passthrough",) + order
    # the pipeline always runs RANSAC; its plane is never accepted here, so one iteration is enough
    plane = dataclasses.replace(base.plane, min_inliers=base.max_input_points + 1, max_iterations=1)
    return dataclasses.replace(base, passthrough=box, filter_order=order, plane=plane).validate()


class SampleExtractor:
    """Training cloud -> largest cluster (what the classifier sees at run time) -> features."""

    def __init__(self, pipeline_config: PipelineConfig, feature_config: FeatureConfig, backend=None):
        self.pipeline_config = training_pipeline_config(pipeline_config)
        self.pipeline = PerceptionPipeline(self.pipeline_config, backend=backend)
        self.feature_config = feature_config

    @property
    def backend_name(self):
        return self.pipeline.backend.name

    def cluster(self, points):
        """(cluster (M,4) float32, None) or (None, why the cloud is no valid sample)."""
        points = np.asarray(points, dtype=np.float32)
        if points.size == 0:
            return None, "empty cloud"
        result = self.pipeline.run(points)
        if not result.clusters:
            return None, result.reason or "no cluster"
        return result.clusters[0], None

    def features(self, cluster):
        return extract_features(cluster, self.feature_config, self.pipeline.backend)


# --- the training-set file ---

@dataclass
class TrainingSet:
    features: np.ndarray                 # (n, F) float64
    labels: np.ndarray                   # (n,) str
    feature_config: FeatureConfig
    models: List[str]                    # every model asked for, in capture order
    model_counts: np.ndarray             # valid samples per model
    invalid_counts: np.ndarray           # invalid captures (empty / no cluster) per model, each one retried
    failed_captures: np.ndarray          # captures given up after max_tries invalid attempts, per model
    seed: int = 0
    settings: dict = field(default_factory=dict)     # capture settings (JSON values)
    clusters: Optional[List[np.ndarray]] = None      # the (M_i, 4) float32 cluster of each sample

    def __post_init__(self):
        self.features = np.asarray(self.features, dtype=np.float64).reshape(-1, self.feature_config.n_features)
        self.labels = np.asarray(self.labels, dtype=str).reshape(-1)
        for name in ("model_counts", "invalid_counts", "failed_captures"):
            setattr(self, name, np.asarray(getattr(self, name), dtype=np.int64).reshape(-1))
        self.models = [str(m) for m in self.models]
        self.settings = json.loads(json.dumps(self.settings, sort_keys=True))  # plain JSON values, as loaded

    def __len__(self):
        return len(self.labels)

    def summary_rows(self):
        """(model, samples, invalid, failed captures) per model."""
        return list(zip(self.models, self.model_counts.tolist(), self.invalid_counts.tolist(),
                        self.failed_captures.tolist()))

    def with_feature_config(self, config: FeatureConfig, backend="auto") -> "TrainingSet":
        """The same samples with features recomputed from the stored clusters."""
        if config == self.feature_config:
            return self
        if self.clusters is None:
            raise TrainingSetError("this training set stores no clusters: capture again to use other features")
        features = np.array([extract_features(c, config, backend) for c in self.clusters]).reshape(
            -1, config.n_features)
        return dataclasses.replace(self, features=features, feature_config=config)

    # save / load

    def arrays(self):
        clusters = self.clusters or []
        offsets = np.zeros(len(clusters) + 1, dtype=np.int64)
        if clusters:
            offsets[1:] = np.cumsum([len(c) for c in clusters])
        points = (np.vstack([np.asarray(c, dtype=np.float32).reshape(-1, 4) for c in clusters]) if clusters
                  else np.empty((0, 4), dtype=np.float32))
        return {
            "format": np.array(FORMAT), "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "features": self.features, "labels": self.labels.astype(str),
            "feature_config_json": np.array(json.dumps(self.feature_config.to_dict())),
            "models": np.array(self.models, dtype=str).reshape(-1), "model_counts": self.model_counts,
            "invalid_counts": self.invalid_counts, "failed_captures": self.failed_captures,
            "seed": np.array(self.seed, dtype=np.int64),
            "settings_json": np.array(json.dumps(self.settings, sort_keys=True)),
            "cluster_points": points, "cluster_offsets": offsets if clusters else np.zeros(0, dtype=np.int64),
        }

    def save(self, path):
        """Write atomically (temp file in the same folder, fsync, os.replace): readers see the old or the new file,
        never a partial one. Returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"training set path must end in .npz, got {path}")
        arrays = self.arrays()
        atomic_write(path, lambda f: np.savez_compressed(f, **arrays))
        return path

    @classmethod
    def load(cls, path) -> "TrainingSet":
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as npz:
                missing = sorted(set(NPZ_ARRAYS) - set(npz.files))
                if missing:
                    raise TrainingSetError(f"{path}: not a training set (no {', '.join(missing)})")
                arrays = {name: npz[name] for name in NPZ_ARRAYS}
        except TrainingSetError:
            raise
        except (OSError, ValueError, EOFError, KeyError) as exc:  # missing file, not a zip, object arrays
            raise TrainingSetError(f"cannot read training set {path}: {exc}") from None
        for name, (dtype, ndim) in NPZ_ARRAYS.items():
            a = arrays[name]
            ok = a.dtype.kind == "U" if dtype == "unicode" else a.dtype == np.dtype(dtype)
            if not ok or a.ndim != ndim:
                raise TrainingSetError(f"{path}: array {name!r} must be {ndim}-D {dtype}, got {a.dtype} {a.shape}")
        if str(arrays["format"]) != FORMAT or int(arrays["format_version"]) != FORMAT_VERSION:
            raise TrainingSetError(f"{path}: format {str(arrays['format'])!r} version "
                                   f"{int(arrays['format_version'])}, expected {FORMAT!r} {FORMAT_VERSION}")
        try:
            config = FeatureConfig.from_dict(json.loads(str(arrays["feature_config_json"])), complete=True)
            settings = json.loads(str(arrays["settings_json"]))
        except (ValueError, TypeError) as exc:
            raise TrainingSetError(f"{path}: bad feature config or settings: {exc}") from None
        X, y, models = arrays["features"], arrays["labels"], arrays["models"].tolist()
        counts = [arrays[n] for n in ("model_counts", "invalid_counts", "failed_captures")]
        if X.shape != (len(y), config.n_features):
            raise TrainingSetError(f"{path}: features {X.shape} do not fit {len(y)} labels and the feature "
                                   f"config's {config.n_features} features")
        if any(len(c) != len(models) for c in counts) or sorted(set(y.tolist()) - set(models)):
            raise TrainingSetError(f"{path}: per-model counts or labels do not match the model list")
        clusters = _split_clusters(path, arrays["cluster_points"], arrays["cluster_offsets"], len(y))
        return cls(X, y, config, models, *counts, seed=int(arrays["seed"]), settings=settings, clusters=clusters)


def _split_clusters(path, points, offsets, n):
    if len(offsets) == 0 and len(points) == 0:
        return None
    if (len(offsets) != n + 1 or offsets[0] != 0 or offsets[-1] != len(points) or (np.diff(offsets) < 0).any()
            or points.shape[1:] != (4,)):
        raise TrainingSetError(f"{path}: cluster_offsets do not split cluster_points into {n} clusters")
    return np.split(points, offsets[1:-1])


__all__ = ["TrainingSet", "TrainingSetError", "SampleExtractor", "training_pipeline_config", "read_model_names",
           "read_feature_config", "add_feature_options", "feature_config_from_args", "results_dir", "package_root",
           "config_path", "atomic_write", "TRAINING_REGION_HALF_M", "FORMAT", "FORMAT_VERSION"]
