"""Open3D backend (Debian's python3-open3d: 0.16 on Debian 12, 0.19 on Debian 13).

Open3D's filters return indices natively (remove_statistical_outlier, segment_plane); Euclidean clustering is
DBSCAN with min_points=1, where every point is a core point and clusters are the connected components of the
tolerance graph, exactly PCL's EuclideanClusterExtraction.
"""
import numpy as np

from .base import Backend, xyz_of

import open3d as o3d  # noqa: E402

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

# RANSAC stops once a better plane is this unlikely, PCL's SACSegmentation default (Open3D's, 1 - 1e-8, runs ~4x
# the iterations: scene 3's 1600-voxel sample, Open3D 0.19, 0.94 ms against 0.27, the same plane and inliers)
RANSAC_PROBABILITY = 0.99


def _cloud(xyz):
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(xyz.astype(np.float64))
    return pcd


class Open3dBackend(Backend):
    name = "open3d"

    def __init__(self, seed=0):
        self.seed = seed

    def statistical_outlier_mask(self, points, mean_k, std_dev_mul_thresh):
        xyz = xyz_of(points)
        mask = np.zeros(len(xyz), dtype=bool)
        if len(xyz) <= mean_k:
            mask[:] = True
            return mask
        _, kept = _cloud(xyz).remove_statistical_outlier(nb_neighbors=int(mean_k), std_ratio=float(std_dev_mul_thresh))
        mask[np.asarray(kept, dtype=np.int64)] = True
        return mask

    def segment_plane(self, points, distance_threshold_m, max_iterations):
        xyz = xyz_of(points)
        if len(xyz) < 3:
            return None, np.empty(0, dtype=np.int64)
        if hasattr(o3d.utility, "random"):  # 0.16+: make RANSAC repeatable
            o3d.utility.random.seed(self.seed)
        plane, inliers = _cloud(xyz).segment_plane(
            distance_threshold=float(distance_threshold_m), ransac_n=3, num_iterations=int(max_iterations),
            probability=RANSAC_PROBABILITY)
        plane = np.asarray(plane, dtype=np.float64)
        norm = np.linalg.norm(plane[:3])
        if not inliers or not np.isfinite(norm) or norm == 0:
            return None, np.empty(0, dtype=np.int64)
        plane = plane / norm
        # Open3D picks the inliers with its best RANSAC sample, then returns a plane refitted to them; re-select the
        # inliers with the returned plane so plane and inliers agree (PCL does the same with its refined model)
        distance = np.abs(xyz.astype(np.float64) @ plane[:3] + plane[3])
        return plane, np.flatnonzero(distance < distance_threshold_m).astype(np.int64)
