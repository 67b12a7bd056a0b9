"""Euclidean clustering (PCL's EuclideanClusterExtraction): the connected components of the graph joining points
closer than the tolerance, kept when their size is within [min, max], largest first.

One implementation for every backend, scipy's KD-tree pairs and sparse connected components: the same clusters as
PCL's and Open3D's DBSCAN with min_points=1, and faster than either on a run-time cloud (measured:
bench/callback_bench.py; test_clustering checks it against python-pcl).
"""
import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree


def neighbour_pairs(xyz, radius_m):
    """(P,2) int64: every pair (i, j), i < j, of points of (N,3) float64 xyz at most radius_m apart."""
    if len(xyz) == 0:
        return np.empty((0, 2), dtype=np.int64)
    # an unbalanced tree builds in half the time and searches as fast on a frame's few thousand points (measured)
    tree = cKDTree(xyz, balanced_tree=False, compact_nodes=False)
    return tree.query_pairs(float(radius_m), output_type="ndarray").astype(np.int64, copy=False)


def pairs_within(xyz, pairs, radius_m):
    """The pairs, of neighbour_pairs at a larger radius, whose points are at most radius_m apart: one search serves
    both the clustering (2 cm) and the normals (3 cm)."""
    first, second = np.ascontiguousarray(pairs[:, 0]), np.ascontiguousarray(pairs[:, 1])
    squared = np.zeros(len(pairs))
    for k in range(3):   # contiguous columns: 3x faster than gathering rows of xyz (measured)
        column = np.ascontiguousarray(xyz[:, k])
        gap = column[first]  # 1-D gathers index, rows take(): numpy 2.2's 1-D take() is 3x slower (measured)
        gap -= column[second]
        gap *= gap
        squared += gap
    return pairs.take(np.flatnonzero(squared <= float(radius_m) ** 2), axis=0)


def _graph(pairs, n):
    """The pairs as a CSR adjacency matrix. Up to 65536 points the rows are put in order by a stable sort of
    uint16 row numbers, which numpy does by radix: 0.2 ms cheaper on a frame than COO's conversion (measured).
    The weights are float64, what connected_components works on: scipy 1.15 converts any other dtype first
    (0.2 ms a frame on Debian 13, measured)."""
    if n > 1 << 16:
        return coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    rows = pairs[:, 0]
    order = np.argsort(rows.astype(np.uint16), kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int32)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return csr_matrix((np.ones(len(rows)), pairs[order, 1].astype(np.int32), indptr), shape=(n, n))


def euclidean_clusters(points, cluster_tolerance_m, min_cluster_size, max_cluster_size, pairs=None):
    """List of int64 index arrays (sorted), one per cluster, sizes within [min, max], largest first. pairs: the
    neighbour_pairs of the points at the tolerance, when the caller has them."""
    xyz = np.asarray(points)[:, :3].astype(np.float64)
    n = len(xyz)
    if n == 0:
        return []
    if pairs is None:
        pairs = neighbour_pairs(xyz, cluster_tolerance_m)
    count, label = connected_components(_graph(pairs, n), directed=False)
    sizes = np.bincount(label, minlength=count)
    order = np.argsort(label, kind="stable")               # the points of each component, in input order
    groups = np.split(order, np.cumsum(sizes)[:-1])
    kept = [g for g in groups if min_cluster_size <= len(g) <= max_cluster_size]
    kept.sort(key=len, reverse=True)                        # stable: equal sizes keep the first point's order
    return kept
