"""The backend interface: the library stages (outlier removal, RANSAC plane, normals) over
(N,3|4) float32 arrays, returning masks/indices.

Every stage reports which input points it kept (a mask or indices), never a new cloud, so the pipeline can carry
colour and ground truth along without pushing them through a library (python-pcl's XYZRGB path loses colour). The
crop, the voxel grid and Euclidean clustering are the same numpy/scipy code for every backend (pipeline.py,
voxels.py, clustering.py): measured faster than either library's
once the cloud is read as columns, and the same results whatever the library.
"""
from abc import ABC, abstractmethod
import numpy as np


class Backend(ABC):
    """One implementation of the geometric stages. Methods take (N,3) or (N,4) arrays; only x, y, z are read."""

    name = "abstract"

    @abstractmethod
    def statistical_outlier_mask(self, points, mean_k, std_dev_mul_thresh):
        """(N,) bool: True for points kept by statistical outlier removal."""

    @abstractmethod
    def segment_plane(self, points, distance_threshold_m, max_iterations):
        """RANSAC plane: ((a, b, c, d) float64 with unit normal, inlier indices int64)."""

    @abstractmethod
    def estimate_normals(self, points, radius_m, max_nn, viewpoint):
        """(N,3) float32 unit surface normals by PCA of each point's neighbourhood, flipped to face `viewpoint`.

        The neighbourhood is every point within radius_m (PCL's setRadiusSearch, the seed's 0.03 m) when radius_m > 0,
        else the max_nn nearest points (setKSearch): exactly one of the two must be set (the other None or 0), because
        python-pcl cannot combine them (with both set its compute() prints an error and returns an empty cloud).
        A point with fewer than 3 neighbours (itself included) gets a NaN normal, as PCL gives; every other normal n
        at p satisfies dot(n, viewpoint - p) >= 0, as after PCL's flipNormalTowardsViewpoint.
        """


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
