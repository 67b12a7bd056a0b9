"""python-pcl backend (Debian 12's python3-pcl 0.3.0rc1, PCL 1.13).

Works around the library's XYZRGB bugs (from_array zeroes colours; make_statistical_outlier_filter() raises
TypeError): colour never goes through PCL. Filters run on PointXYZI clouds whose intensity carries each point's
index, so a filtered cloud tells exactly which input points survived; segmentation and clustering run on PointXYZ
and return indices natively.
"""
import numpy as np

from .base import Backend, xyz_of

import pcl  # noqa: E402  (ImportError here means "backend unavailable"; get_backend reports it)


def _indexed_cloud(xyz):
    # float32 holds integers exactly up to 2^24 (16.7 M points), far above any camera frame
    if len(xyz) >= 1 << 24:
        raise ValueError(f"python-pcl backend: {len(xyz)} points exceed the 2^24 that the index trick supports")
    data = np.empty((len(xyz), 4), dtype=np.float32)
    data[:, :3] = xyz
    data[:, 3] = np.arange(len(xyz), dtype=np.float32)
    cloud = pcl.PointCloud_PointXYZI()
    cloud.from_array(data)
    return cloud


def _kept_mask(n, filtered_cloud):
    mask = np.zeros(n, dtype=bool)
    kept = filtered_cloud.to_array()
    if len(kept):
        mask[kept[:, 3].astype(np.int64)] = True
    return mask


class PclBackend(Backend):
    name = "pcl"

    def statistical_outlier_mask(self, points, mean_k, std_dev_mul_thresh):
        xyz = xyz_of(points)
        if len(xyz) <= mean_k:  # PCL needs more points than neighbours; too few to judge: keep all
            return np.ones(len(xyz), dtype=bool)
        sor = pcl.StatisticalOutlierRemovalFilter_PointXYZI(_indexed_cloud(xyz))
        sor.set_mean_k(int(mean_k))
        sor.set_std_dev_mul_thresh(float(std_dev_mul_thresh))
        return _kept_mask(len(xyz), sor.filter())

    def segment_plane(self, points, distance_threshold_m, max_iterations):
        xyz = xyz_of(points)
        if len(xyz) < 3:
            return None, np.empty(0, dtype=np.int64)
        seg = pcl.PointCloud(xyz).make_segmenter()
        seg.set_model_type(pcl.SACMODEL_PLANE)
        seg.set_method_type(pcl.SAC_RANSAC)
        seg.set_distance_threshold(float(distance_threshold_m))
        seg.set_MaxIterations(int(max_iterations))
        inliers, coefficients = seg.segment()
        if len(coefficients) != 4 or not inliers:
            return None, np.empty(0, dtype=np.int64)
        plane = np.asarray(coefficients, dtype=np.float64)
        plane /= np.linalg.norm(plane[:3])
        return plane, np.asarray(inliers, dtype=np.int64)
