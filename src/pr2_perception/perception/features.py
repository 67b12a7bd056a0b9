"""Object features for one cluster: colour histograms + surface-normal histograms (the seed's features.py) and an
optional cheap shape descriptor. ROS-free and vectorised.

Clusters are the pipeline's downsampled clusters (PipelineResult.clusters, 1 cm voxels): training must use the same
clouds, or the normal histograms (which depend on point density) stop matching at run time.

Histograms are the seed's (np.histogram with range (0, 256) for HSV*255 / RGB, (-1, 1) for normals, concatenated,
normalised to sum 1) with one deliberate difference: a value less than 1e-4 of a bin width below a bin edge counts
in the bin above it. Float rounding puts values that are exactly on an edge (V*255 of an 8-bit channel, a normal
component of 0 on an axis-aligned face) a hair below it, which would flip them between bins from one backend or one
point order to the next.
"""
import dataclasses
from dataclasses import dataclass
from typing import Tuple

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin

from ..head_camera import HEAD_CAMERA_XYZ
from ..validation import Checked, require, spec
from ..yaml_file import read_yaml
from .cloud import make_points, rgb_to_hsv, segment_covariances, unpack_rgb
from .config import ConfigError
from .normals import estimate_normals

COLOR_RANGE = (0.0, 256.0)
NORMAL_RANGE = (-1.0, 1.0)
EDGE_TOLERANCE_BINS = 1e-4
SHAPE_FEATURES = ("extent_major_m", "extent_middle_m", "extent_minor_m",
                  "spread_major_m", "spread_middle_m", "spread_minor_m")


@dataclass(frozen=True)
class FeatureConfig(Checked):
    """How features are computed. Saved with a trained model so run-time features always match training features.

    Normal neighbourhood: every point within normal_radius_m (the seed's PCL setRadiusSearch(0.03)), or, with
    normal_radius_m = 0, the normal_max_nn nearest points; exactly one of the two is set (python-pcl cannot combine
    them). include_shape appends SHAPE_FEATURES (see compute_shape_features).
    """
    error = ConfigError

    using_hsv: bool = True
    color_bins: int = spec(32, ge=1)
    normal_bins: int = spec(32, ge=1)
    normal_radius_m: float = spec(0.03, ge=0)
    normal_max_nn: int = spec(0, ge=0)
    viewpoint: Tuple[float, float, float] = HEAD_CAMERA_XYZ
    include_shape: bool = False

    def check(self):
        require((self.normal_radius_m > 0) != (self.normal_max_nn > 0), "normal_radius_m", self.normal_radius_m,
                f"set exactly one of normal_radius_m and normal_max_nn (now {self.normal_max_nn})", self.error)

    @property
    def n_features(self):
        return 3 * self.color_bins + 3 * self.normal_bins + (len(SHAPE_FEATURES) if self.include_shape else 0)

    @classmethod
    def from_yaml(cls, path, base=None):
        """From YAML: the fields at the top level or under a `features:` key; missing fields keep `base`'s values
        (default: the defaults). Errors name the file and the key."""
        data = read_yaml(path, ConfigError, "feature config")
        data = {} if data is None else data
        if isinstance(data, dict) and "features" in data:
            data = data["features"]
        if not isinstance(data, dict):
            raise ConfigError(f"feature config {path}: expected a mapping of FeatureConfig fields")
        try:
            return cls.from_dict(dict((base or cls()).to_dict(), **data))
        except ConfigError as exc:
            raise ConfigError(f"feature config {path}: {exc}") from None


def _normalised_histograms(values, bins, value_range, groups=None, n_groups=1):
    """(N,C) values -> (n_groups, C*bins) float64: per group (groups: (N,) int, None: all in group 0), one
    histogram per column, concatenated, divided by the group's total count.

    np.histogram per column apart from the edge tolerance (module docstring); out-of-range values (a float32 normal
    component of 1.0000001) are clipped into the end bins instead of dropped. A group without values: all zeros,
    never NaN. One bincount covers every group and column.
    """
    lo, hi = value_range
    channels = values.shape[1]
    idx = np.floor((values - lo) * (bins / (hi - lo)) + EDGE_TOLERANCE_BINS).astype(np.int64)
    np.clip(idx, 0, bins - 1, out=idx)
    idx += np.arange(channels, dtype=np.int64) * bins
    if groups is not None:
        idx += (np.asarray(groups, dtype=np.int64) * (channels * bins))[:, None]
    width = channels * bins
    counts = np.bincount(idx.ravel(), minlength=n_groups * width).astype(np.float64).reshape(n_groups, width)
    totals = counts.sum(axis=1, keepdims=True)
    return np.divide(counts, totals, out=counts, where=totals > 0)


def _colour_values(packed, using_hsv):
    """Packed float32 colours (NaN: unknown, dropped by the caller) -> (N,3) HSV*255 or RGB 0-255."""
    rgb = unpack_rgb(packed)
    return rgb_to_hsv(rgb) * 255.0 if using_hsv else rgb.astype(np.float64)


def compute_color_histograms(points, using_hsv=True, bins=32):
    """(N,4) [x, y, z, packed rgb] -> (3*bins,) float64: HSV*255 (or RGB 0-255) histograms over (0, 256).

    Points whose colour is unknown (NaN rgb, or an (N,3) cloud) are ignored; with none left the result is all zeros
    (no colour information: the classifier sees the same vector for every colourless cluster).
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] < 4:
        return np.zeros(3 * bins)
    packed = np.ascontiguousarray(points[:, 3], dtype=np.float32)
    return _normalised_histograms(_colour_values(packed[~np.isnan(packed)], using_hsv), bins, COLOR_RANGE)[0]


def compute_normal_histograms(normals, bins=32):
    """(N,3) unit normals -> (3*bins,) float64: x, y, z histograms over (-1, 1). NaN normals are ignored."""
    normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    return _normalised_histograms(normals[~np.isnan(normals).any(axis=1)], bins, NORMAL_RANGE)[0]


def get_normals(points, backend=None, radius_m=0.03, max_nn=0, viewpoint=HEAD_CAMERA_XYZ):
    """(N,3) float32 surface normals of (N,3|4) points, facing `viewpoint`; NaN for a point with fewer than 3
    neighbours (normals.estimate_normals: PCL's NormalEstimation in numpy). See FeatureConfig for radius_m /
    max_nn. `backend` is ignored: normals are the same numpy code for every backend (it stays so callers written
    for the backends' own normals keep working)."""
    return estimate_normals(points, radius_m, max_nn, viewpoint)


def compute_shape_features(points):
    """(6,) float64 size/shape descriptor in metres, invariant to rotation and point order.

    The cloud's principal axes (PCA of x, y, z): the extents (max - min) along them, largest first, then the standard
    deviations along them (the point spread), largest first. Colour and normal histograms cannot tell apart two
    objects of similar colour and shape but different size (the seed's "future work"); these can. Only the visible
    side is measured, so the values describe one view. Fewer than 2 points: zeros.
    """
    xyz = np.asarray(points)[:, :3]
    return _shape_features_of_clusters(xyz, [len(xyz)])[0]


def _shape_features_of_clusters(xyz, sizes):
    """(K,6) compute_shape_features of K clouds stacked in (M,3) xyz, sizes (K,) their lengths, all at once
    (cloud.segment_covariances)."""
    sizes = np.asarray(sizes, dtype=np.int64)
    out = np.zeros((len(sizes), len(SHAPE_FEATURES)))
    used = sizes >= 2
    if not used.any():
        return out
    xyz = np.asarray(xyz, dtype=np.float64)
    if not used.all():   # reduceat cannot sum an empty segment: such clouds are left out (zeros)
        xyz = xyz[np.repeat(used, sizes)]
    counts = sizes[used]
    centred, covariances, starts, group = segment_covariances(xyz, counts)
    eigenvalues, axes = np.linalg.eigh(covariances)                      # ascending
    projected = np.einsum("ni,nij->nj", centred, axes[group])
    extents = np.maximum.reduceat(projected, starts, axis=0) - np.minimum.reduceat(projected, starts, axis=0)
    out[used, :3] = -np.sort(-extents, axis=1)                            # largest first
    out[used, 3:] = np.sqrt(np.maximum(eigenvalues[:, ::-1], 0.0))
    return out


def extract_features(points, config=None, backend=None):
    """(F,) float64 features of ONE cluster, (M,4) [x, y, z, rgb]: colour histograms, normal histograms and, when
    config.include_shape, compute_shape_features. Rows with a non-finite x, y or z are dropped first. `backend`
    is ignored (see get_normals)."""
    return extract_features_of_clusters([points], config)[0]


def extract_features_of_clusters(clusters, config=None, backend=None, pairs=None):
    """(K,F) float64: extract_features of each of K clusters, everything in one pass over all of them (one
    neighbour search, one bincount per histogram kind; scene 3's eight clusters: measured with
    bench/callback_bench.py). No normal neighbourhood reaches into another cluster. pairs: the (P,2) index pairs,
    each once, of the points of one cluster at most config.normal_radius_m apart, indexing the clusters
    concatenated (a pipeline result's cluster_pairs), to skip the search; ignored when a cluster has non-finite
    rows to drop. `backend` is ignored (see get_normals)."""
    config = config or FeatureConfig()
    if not len(clusters):
        return np.empty((0, config.n_features))
    stacked, sizes, dropped = _stacked_clusters(clusters)
    if pairs is not None and (config.normal_radius_m <= 0 or dropped):
        pairs = None
    owner = np.repeat(np.arange(len(sizes)), sizes)
    packed = stacked[:, 3]
    coloured = ~np.isnan(packed)
    parts = [_normalised_histograms(_colour_values(packed[coloured], config.using_hsv), config.color_bins,
                                    COLOR_RANGE, owner[coloured], len(sizes))]
    normals = estimate_normals(stacked, config.normal_radius_m, config.normal_max_nn, config.viewpoint, owner,
                               pairs).astype(np.float64)
    valid = ~np.isnan(normals).any(axis=1)
    parts.append(_normalised_histograms(normals[valid], config.normal_bins, NORMAL_RANGE, owner[valid], len(sizes)))
    if config.include_shape:
        parts.append(_shape_features_of_clusters(stacked[:, :3], sizes))
    return np.hstack(parts)


def _stacked_clusters(clusters):
    """The clusters as one (M,4) float32 [x, y, z, rgb] cloud without rows whose x, y or z is not finite ((M,3):
    colour unknown), each cluster's row count, and whether any row was dropped. One check over the stack, not one
    per cluster."""
    clouds = [np.asarray(points, dtype=np.float32) for points in clusters]
    for points in clouds:
        if points.ndim != 2 or points.shape[1] not in (3, 4):
            raise ValueError(f"a cluster must be an (M,3) or (M,4) array [x, y, z, rgb], got shape {points.shape}")
    stacked = np.concatenate([c if c.shape[1] == 4 else make_points(c) for c in clouds])
    sizes = np.array([len(c) for c in clouds], dtype=np.int64)
    finite = np.isfinite(stacked[:, :3]).all(axis=1)
    if finite.all():
        return stacked, sizes, False
    sizes = np.bincount(np.repeat(np.arange(len(sizes)), sizes)[finite], minlength=len(sizes))
    return stacked[finite], sizes, True


def feature_names(config):
    """Names of the extract_features columns, e.g. 'h_00', 'normal_z_31', 'shape_extent_major_m'."""
    channels = "hsv" if config.using_hsv else "rgb"
    names = [f"{c}_{i:02d}" for c in channels for i in range(config.color_bins)]
    names += [f"normal_{c}_{i:02d}" for c in "xyz" for i in range(config.normal_bins)]
    if config.include_shape:
        names += [f"shape_{name}" for name in SHAPE_FEATURES]
    return names


class FeatureExtractor(TransformerMixin, BaseEstimator):
    """scikit-learn transformer: a sequence of clusters ((M_i,4) arrays) -> (n_samples, F) float64 features.

    Parameters are the FeatureConfig fields plus `backend`, ignored (see get_normals). It learns nothing, so
    fit() only validates the parameters; transform() works unfitted too (sklearn's "stateless" tag).
    X is a list of clouds, not a 2-D feature matrix, so there is no n_features_in_ and sklearn's generic
    check_estimator (which feeds 2-D numeric arrays) does not apply; the tests run the contract checks that do
    (clone, get_params/set_params, fit returns self, output shape and dtype).
    """

    def __init__(self, using_hsv=True, color_bins=32, normal_bins=32, normal_radius_m=0.03, normal_max_nn=0,
                 viewpoint=HEAD_CAMERA_XYZ, include_shape=False, backend="auto"):
        self.using_hsv = using_hsv
        self.color_bins = color_bins
        self.normal_bins = normal_bins
        self.normal_radius_m = normal_radius_m
        self.normal_max_nn = normal_max_nn
        self.viewpoint = viewpoint
        self.include_shape = include_shape
        self.backend = backend

    @classmethod
    def from_config(cls, config, backend="auto"):
        return cls(**dataclasses.asdict(config), backend=backend)

    @property
    def config(self):
        """The FeatureConfig of the current parameters (raises ConfigError if they are invalid)."""
        return FeatureConfig(**{f.name: getattr(self, f.name) for f in dataclasses.fields(FeatureConfig)})

    def fit(self, X, y=None):
        self.config_ = self.config
        self.n_features_out_ = self.config_.n_features
        return self

    def transform(self, X):
        if isinstance(X, np.ndarray) and X.ndim == 2:
            raise ValueError("X is a single 2-D array: pass a sequence of clusters, e.g. [cloud] for one cluster")
        return extract_features_of_clusters(list(X), self.config)  # self.config: transform() works unfitted

    def get_feature_names_out(self, input_features=None):
        return np.asarray(feature_names(self.config), dtype=object)

    def _more_tags(self):
        return {"stateless": True, "requires_fit": False}

    def __sklearn_is_fitted__(self):
        return True
