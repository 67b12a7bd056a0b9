"""Euclidean clustering (PCL's EuclideanClusterExtraction): the connected components of the graph joining points
closer than the tolerance, kept when their size is within [min, max], largest first.

One implementation for every backend, scipy's KD-tree pairs and sparse connected components: the same clusters as
PCL's and Open3D's DBSCAN with min_points=1, and faster than either on a run-time cloud (measured:
bench/callback_bench.py; test_clustering checks it against python-pcl).
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def euclidean_clusters(points, cluster_tolerance_m, min_cluster_size, max_cluster_size):
    """List of int64 index arrays (sorted), one per cluster, sizes within [min, max], largest first."""
    xyz = np.asarray(points)[:, :3].astype(np.float64)
    n = len(xyz)
    if n == 0:
        return []
    pairs = cKDTree(xyz).query_pairs(float(cluster_tolerance_m), output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    sizes = np.bincount(label, minlength=count)
    order = np.argsort(label, kind="stable")               # the points of each component, in input order
    groups = np.split(order, np.cumsum(sizes)[:-1])
    kept = [g for g in groups if min_cluster_size <= len(g) <= max_cluster_size]
    kept.sort(key=len, reverse=True)                        # stable: equal sizes keep the first point's order
    return kept
