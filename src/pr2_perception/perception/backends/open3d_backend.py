"""Open3D backend (Debian's python3-open3d: 0.16 on Debian 12, 0.19 on Debian 13).

Open3D's filters return indices natively (remove_statistical_outlier, segment_plane); Euclidean clustering is
DBSCAN with min_points=1, where every point is a core point and clusters are the connected components of the
tolerance graph, exactly PCL's EuclideanClusterExtraction.
"""
import numpy as np

from .base import (Backend, VoxelGridResult, normal_neighbourhood, numpy_passthrough_mask, numpy_voxel_grid,
                   order_clusters, trace_voxels, xyz_of)

import open3d as o3d  # noqa: E402

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)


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

    def voxel_grid(self, points, leaf_size_m):
        xyz = xyz_of(points).astype(np.float64)
        # Open3D's voxel of a point is floor((p - (min - leaf/2)) / leaf), so its grid moves with the cloud's minimum
        # (which the sensor noise changes every frame). One sentinel point half a leaf below the leaf-aligned
        # minimum pins the grid to multiples of the leaf, like PCL's, so both backends keep the same voxels; the
        # sentinel sits alone in its voxel and is dropped again below.
        sentinel = (np.floor(xyz.min(axis=0) / leaf_size_m) - 0.5) * leaf_size_m
        with_sentinel = np.vstack([xyz, sentinel[None]])
        centroids = np.asarray(_cloud(with_sentinel).voxel_down_sample(leaf_size_m).points)
        origin = sentinel - leaf_size_m * 0.5
        in_cells = np.floor((with_sentinel - origin) / leaf_size_m).astype(np.int64)
        out_cells = np.floor((centroids - origin) / leaf_size_m).astype(np.int64)
        point_voxel = trace_voxels(in_cells, out_cells)
        if point_voxel is None:
            return numpy_voxel_grid(xyz, in_cells[:-1])
        sentinel_voxel = point_voxel[-1]
        keep = np.arange(len(centroids)) != sentinel_voxel
        point_voxel = point_voxel[:-1]
        point_voxel -= point_voxel > sentinel_voxel  # close the gap the sentinel's voxel leaves
        return VoxelGridResult(centroids[keep].astype(np.float32), point_voxel)

    def passthrough_mask(self, points, axis, min_m, max_m):
        # Open3D has no single-axis passthrough (crop() needs a full box); a mask is the same operation
        return numpy_passthrough_mask(points, axis, min_m, max_m)

    def segment_plane(self, points, distance_threshold_m, max_iterations):
        xyz = xyz_of(points)
        if len(xyz) < 3:
            return None, np.empty(0, dtype=np.int64)
        if hasattr(o3d.utility, "random"):  # 0.16+: make RANSAC repeatable
            o3d.utility.random.seed(self.seed)
        plane, inliers = _cloud(xyz).segment_plane(
            distance_threshold=float(distance_threshold_m), ransac_n=3, num_iterations=int(max_iterations))
        plane = np.asarray(plane, dtype=np.float64)
        norm = np.linalg.norm(plane[:3])
        if not inliers or not np.isfinite(norm) or norm == 0:
            return None, np.empty(0, dtype=np.int64)
        plane = plane / norm
        # Open3D picks the inliers with its best RANSAC sample, then returns a plane refitted to them; re-select the
        # inliers with the returned plane so plane and inliers agree (PCL does the same with its refined model)
        distance = np.abs(xyz.astype(np.float64) @ plane[:3] + plane[3])
        return plane, np.flatnonzero(distance < distance_threshold_m).astype(np.int64)

    def euclidean_clusters(self, points, cluster_tolerance_m, min_cluster_size, max_cluster_size):
        xyz = xyz_of(points)
        if len(xyz) == 0:
            return []
        labels = np.asarray(_cloud(xyz).cluster_dbscan(eps=float(cluster_tolerance_m), min_points=1))
        order = np.argsort(labels, kind="stable")
        bounds = np.flatnonzero(np.diff(labels[order])) + 1
        groups = np.split(order, bounds)
        return order_clusters([g for g in groups if labels[g[0]] >= 0], min_cluster_size, max_cluster_size)

    def estimate_normals(self, points, radius_m, max_nn, viewpoint):
        xyz = xyz_of(points)
        radius_m, max_nn = normal_neighbourhood(radius_m, max_nn)
        if len(xyz) == 0:
            return np.empty((0, 3), dtype=np.float32)
        search = (o3d.geometry.KDTreeSearchParamRadius(radius_m) if radius_m > 0
                  else o3d.geometry.KDTreeSearchParamKNN(max_nn))
        pcd = _cloud(xyz)
        # Open3D gives a point with < 3 neighbours the identity covariance and then an arbitrary normal, where PCL
        # gives NaN; estimating the covariances first shows which points those are, and estimate_normals reuses
        # them (it skips its own search when the cloud has covariances), so this costs no second search
        pcd.estimate_covariances(search)
        covariances = np.asarray(pcd.covariances)
        pcd.estimate_normals(search)
        normals = np.asarray(pcd.normals, dtype=np.float64)
        normals[(covariances == np.eye(3)).all(axis=(1, 2))] = np.nan
        towards = np.asarray(viewpoint, dtype=np.float64)[None, :] - xyz
        normals[np.einsum("ij,ij->i", normals, towards) < 0] *= -1
        return normals.astype(np.float32)
