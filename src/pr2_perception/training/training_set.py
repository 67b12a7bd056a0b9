"""The training-set file: features, labels and the clusters they came from, for the classifier.

An .npz readable with np.load(allow_pickle=False) (no pickle anywhere: a pickle runs code when loaded), written
atomically. Besides the features it keeps the raw clusters (all points concatenated + offsets), so train_svm can
recompute features with other options (bins, HSV/RGB, shape) without capturing again.
"""
import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional

import numpy as np

from ..atomic import atomic_write
from ..perception.features import FeatureConfig, extract_features
from ..validation import InputError, check_arrays

FORMAT = "pr2_perception.training_set"
FORMAT_VERSION = 2    # 2 added "partial"; a version-1 file is read as full views only
# arrays of a training-set file: name -> (dtype, ndim); "unicode" is any numpy str dtype
NPZ_ARRAYS = {
    "format": ("unicode", 0), "format_version": ("int64", 0),
    "features": ("float64", 2), "labels": ("unicode", 1), "feature_config_json": ("unicode", 0),
    "models": ("unicode", 1), "model_counts": ("int64", 1), "invalid_counts": ("int64", 1),
    "failed_captures": ("int64", 1), "seed": ("int64", 0), "settings_json": ("unicode", 0),
    "cluster_points": ("float32", 2), "cluster_offsets": ("int64", 1), "partial": ("bool", 1),
}
DEFAULT_TRAINING_SET_NAME = "training_set.npz"


class TrainingSetError(InputError):
    """A training-set file that cannot be read or is inconsistent; the message names the file and the problem."""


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
    partial: Optional[np.ndarray] = None             # (n,) bool: a partly hidden view (None: all full views)

    def __post_init__(self):
        self.features = np.asarray(self.features, dtype=np.float64).reshape(-1, self.feature_config.n_features)
        self.labels = np.asarray(self.labels, dtype=str).reshape(-1)
        for name in ("model_counts", "invalid_counts", "failed_captures"):
            setattr(self, name, np.asarray(getattr(self, name), dtype=np.int64).reshape(-1))
        self.models = [str(m) for m in self.models]
        self.partial = (np.zeros(len(self.labels), dtype=bool) if self.partial is None
                        else np.asarray(self.partial, dtype=bool).reshape(-1))
        if len(self.partial) != len(self.labels):
            raise TrainingSetError(f"{len(self.partial)} partial-view flags for {len(self.labels)} samples")
        self.settings = json.loads(json.dumps(self.settings, sort_keys=True))  # plain JSON values, as loaded

    def __len__(self):
        return len(self.labels)

    def summary_rows(self):
        """(model, samples, invalid, failed captures) per model."""
        return list(zip(self.models, self.model_counts.tolist(), self.invalid_counts.tolist(),
                        self.failed_captures.tolist()))

    def with_feature_config(self, config: FeatureConfig) -> "TrainingSet":
        """The same samples with features recomputed from the stored clusters."""
        if config == self.feature_config:
            return self
        if self.clusters is None:
            raise TrainingSetError("this training set stores no clusters: capture again to use other features")
        features = np.array([extract_features(c, config) for c in self.clusters]).reshape(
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
            "partial": self.partial,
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
                arrays = {name: npz[name] for name in npz.files}
        except (OSError, ValueError, EOFError, KeyError) as exc:  # missing file, not a zip, object arrays
            raise TrainingSetError(f"cannot read training set {path}: {exc}") from None
        version = int(arrays["format_version"]) if "format_version" in arrays and arrays["format_version"].ndim == 0 \
            else None
        if version == 1:  # before partial views: every sample a full view
            arrays.setdefault("partial", np.zeros(len(arrays.get("labels", ())), dtype=bool))
        check_arrays(arrays, NPZ_ARRAYS, path, TrainingSetError)
        if str(arrays["format"]) != FORMAT or version not in (1, FORMAT_VERSION):
            raise TrainingSetError(f"{path}: format {str(arrays['format'])!r} version {version}, expected "
                                   f"{FORMAT!r} 1 or {FORMAT_VERSION}")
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
        if len(arrays["partial"]) != len(y):
            raise TrainingSetError(f"{path}: {len(arrays['partial'])} partial-view flags for {len(y)} labels")
        clusters = _split_clusters(path, arrays["cluster_points"], arrays["cluster_offsets"], len(y))
        return cls(X, y, config, models, *counts, seed=int(arrays["seed"]), settings=settings, clusters=clusters,
                   partial=arrays["partial"])


def _split_clusters(path, points, offsets, n):
    if len(offsets) == 0 and len(points) == 0:
        return None
    if (len(offsets) != n + 1 or offsets[0] != 0 or offsets[-1] != len(points) or (np.diff(offsets) < 0).any()
            or points.shape[1:] != (4,)):
        raise TrainingSetError(f"{path}: cluster_offsets do not split cluster_points into {n} clusters")
    return np.split(points, offsets[1:-1])


__all__ = ["TrainingSet", "TrainingSetError", "FORMAT", "FORMAT_VERSION", "DEFAULT_TRAINING_SET_NAME"]
