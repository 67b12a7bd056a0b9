"""The backend interface: filters and segmentation over (N,3|4) float32 arrays, returning masks/indices.

Every stage reports which input points it kept (a mask or indices), never a new cloud, so the pipeline can carry
colour and ground truth along without pushing them through a library (python-pcl's XYZRGB path loses colour).
"""
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass
class VoxelGridResult:
    centroids: np.ndarray      # (M,3) float32, one per occupied voxel
    point_voxel: np.ndarray    # (N,) int64: the output voxel each input point fell in


class Backend(ABC):
    """One implementation of the geometric stages. Methods take (N,3) or (N,4) arrays; only x, y, z are read."""

    name = "abstract"

    @abstractmethod
    def statistical_outlier_mask(self, points, mean_k, std_dev_mul_thresh):
        """(N,) bool: True for points kept by statistical outlier removal."""

    @abstractmethod
    def voxel_grid(self, points, leaf_size_m) -> VoxelGridResult:
        """Centroids of the occupied voxels and, per input point, its voxel."""

    @abstractmethod
    def passthrough_mask(self, points, axis, min_m, max_m):
        """(N,) bool: True where min_m <= points[axis] <= max_m."""

    @abstractmethod
    def segment_plane(self, points, distance_threshold_m, max_iterations):
        """RANSAC plane: ((a, b, c, d) float64 with unit normal, inlier indices int64)."""

    @abstractmethod
    def euclidean_clusters(self, points, cluster_tolerance_m, min_cluster_size, max_cluster_size):
        """List of int64 index arrays, one per cluster, sizes within [min, max], largest first."""

    @abstractmethod
    def estimate_normals(self, points, radius_m, max_nn, viewpoint):
        """(N,3) float32 unit surface normals by PCA of each point's neighbourhood, flipped to face `viewpoint`.

        The neighbourhood is every point within radius_m (PCL's setRadiusSearch, the seed's 0.03 m) when radius_m > 0,
        else the max_nn nearest points (setKSearch): exactly one of the two must be set (the other None or 0), because
        python-pcl cannot combine them (with both set its compute() prints an error and returns an empty cloud).
        A point with fewer than 3 neighbours (itself included) gets a NaN normal, as PCL gives; every other normal n
        at p satisfies dot(n, viewpoint - p) >= 0, as after PCL's flipNormalTowardsViewpoint.
        """


AXES = {"x": 0, "y": 1, "z": 2}


def xyz_of(points):
    """Contiguous (N,3) float32 view/copy of x, y, z."""
    points = np.asarray(points)
    return np.ascontiguousarray(points[:, :3], dtype=np.float32)


def normal_neighbourhood(radius_m, max_nn):
    """(radius_m, max_nn) for normal estimation: exactly one must be set (python-pcl returns an empty cloud when
    both are, so neither backend offers the combination)."""
    radius_m, max_nn = float(radius_m or 0), int(max_nn or 0)
    if (radius_m > 0) == (max_nn > 0):
        raise ValueError(f"estimate_normals: set exactly one of radius_m ({radius_m}) and max_nn ({max_nn})")
    return radius_m, max_nn


def numpy_passthrough_mask(points, axis, min_m, max_m):
    values = np.asarray(points)[:, AXES[axis]]
    return (values >= min_m) & (values <= max_m)


def voxel_keys(cells, base=None):
    """(N,3) integer voxel coordinates -> (N,) int64 keys, unique per voxel for clouds spanning < 2^21 voxels."""
    cells = cells - (cells.min(axis=0) if base is None else base)
    return (cells[:, 0] << 42) | (cells[:, 1] << 21) | cells[:, 2]


def trace_voxels(in_cells, out_cells):
    """Match a library's voxel centroids to the input points by voxel coordinates.

    in_cells (N,3) / out_cells (M,3) int64 are floor((p - origin) / leaf) for inputs and centroids; a centroid lies
    inside its voxel, so equal coordinates mean the same voxel. Returns (N,) output index per input point, or None
    when the library's rounding disagreed with ours for some voxel (the caller then falls back to its own centroids).
    """
    base = np.minimum(in_cells.min(axis=0), out_cells.min(axis=0)) if len(out_cells) else in_cells.min(axis=0)
    in_keys = voxel_keys(in_cells, base)
    out_keys = voxel_keys(out_cells, base)
    unique_keys, inverse = np.unique(in_keys, return_inverse=True)
    if len(unique_keys) != len(out_keys):
        return None
    slot = np.searchsorted(unique_keys, out_keys)
    slot = np.minimum(slot, len(unique_keys) - 1)
    if not np.array_equal(unique_keys[slot], out_keys) or len(np.unique(slot)) != len(slot):
        return None
    out_of_unique = np.empty(len(unique_keys), dtype=np.int64)
    out_of_unique[slot] = np.arange(len(out_keys))
    return out_of_unique[inverse]


def numpy_voxel_grid(xyz, cells):
    """Centroids from voxel coordinates alone (the fallback when a library's voxels cannot be traced)."""
    keys = voxel_keys(cells)
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    centroids = np.empty((len(counts), 3), dtype=np.float64)
    for i in range(3):
        centroids[:, i] = np.bincount(inverse, weights=xyz[:, i], minlength=len(counts)) / counts
    return VoxelGridResult(centroids.astype(np.float32), inverse.astype(np.int64))


def order_clusters(clusters, min_size, max_size):
    kept = [np.sort(np.asarray(c, dtype=np.int64)) for c in clusters if min_size <= len(c) <= max_size]
    kept.sort(key=len, reverse=True)
    return kept
