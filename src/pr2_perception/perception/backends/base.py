"""The backend interface: the library stages (outlier removal, RANSAC plane) over
(N,3|4) float32 arrays, returning masks/indices.

Every stage reports which input points it kept (a mask or indices), never a new cloud, so the pipeline can carry
colour and ground truth along without pushing them through a library (python-pcl's XYZRGB path loses colour). The
crop, the voxel grid and Euclidean clustering are the same numpy/scipy code for every backend (pipeline.py,
voxels.py, clustering.py, normals.py): measured faster than either library's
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


def xyz_of(points):
    """Contiguous (N,3) float32 view/copy of x, y, z."""
    points = np.asarray(points)
    return np.ascontiguousarray(points[:, :3], dtype=np.float32)
