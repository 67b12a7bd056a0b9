"""The voxel grid, in numpy: which voxel each point falls in, and each occupied voxel's centroid.

One implementation for every backend, because it is the cheapest stage to write well: a point's voxel is PCL's,
floor(p * (1/leaf)) in float32, and the voxels come out in PCL's order (by z, then y, then x cell), so results do
not depend on the library. With a dense key over the occupied box of cells, one scatter into a table of cells
replaces the sort a library's hash map or np.unique would need (measured: bench/callback_bench.py).
"""
from dataclasses import dataclass

import numpy as np

# a dense key table up to this many cells per point (memory and time stay linear in the points), else np.unique
DENSE_CELLS_PER_POINT = 64


@dataclass
class VoxelGridResult:
    centroids: np.ndarray      # (M,3) float32, one per occupied voxel, in PCL's order
    point_voxel: np.ndarray    # (N,) int64: the voxel each input point fell in
    counts: np.ndarray = None  # (M,) int64: points per voxel


def _cell_columns(xyz, leaf_size_m):
    """x, y, z voxel coordinates (int64 columns), exactly as PCL's VoxelGrid computes them: floor(p * (1/leaf))
    in float32."""
    xyz = np.asarray(xyz)
    inv = np.float32(1.0 / leaf_size_m)
    return [np.floor(np.asarray(xyz[:, k], dtype=np.float32) * inv).astype(np.int64) for k in range(3)]


def voxel_index(cell_columns):
    """(N,) int64 index of each point's voxel, voxels numbered in (z, y, x) order of their cells, and the count M.
    cell_columns: the x, y, z cell coordinates (three (N,) int64 arrays)."""
    cx, cy, cz = cell_columns
    n = len(cx)
    if not n:
        return np.empty(0, dtype=np.int64), 0
    lo = [int(c.min()) for c in cell_columns]
    span = [int(c.max()) - low + 1 for c, low in zip(cell_columns, lo)]
    key = ((cz - lo[2]) * span[1] + (cy - lo[1])) * span[0] + (cx - lo[0])
    n_cells = span[0] * span[1] * span[2]
    if n_cells <= DENSE_CELLS_PER_POINT * n:
        is_occupied = np.zeros(n_cells, dtype=bool)
        is_occupied[key] = True                      # a bool scatter: 8x cheaper to scan than a bincount's int64s
        occupied = np.flatnonzero(is_occupied)
        slot = np.empty(n_cells, dtype=np.int64)
        slot[occupied] = np.arange(len(occupied))   # occupied cell -> its voxel number, in key order
        return slot[key], len(occupied)
    uniques, inverse = np.unique(key, return_inverse=True)
    return inverse.reshape(-1), len(uniques)


def voxel_grid(xyz, leaf_size_m) -> VoxelGridResult:
    """Centroids of the occupied leaf_size_m voxels (float64 sums) and, per input point, its voxel."""
    xyz = np.asarray(xyz)
    point_voxel, m = voxel_index(_cell_columns(xyz, leaf_size_m))
    counts = np.bincount(point_voxel, minlength=m)
    centroids = np.empty((m, 3), dtype=np.float32)
    for k in range(3):
        centroids[:, k] = np.bincount(point_voxel, weights=xyz[:, k], minlength=m) / np.maximum(counts, 1)
    return VoxelGridResult(centroids, point_voxel, counts)


def downsample(points, leaf_size_m, minimum):
    """The pipeline's downsampled cloud of (N,4) points: the centroids of the voxels holding at least
    minimum(counts) points (counts: the points per occupied voxel), each with the colour of one of its points (the
    colour is never averaged: a mean of packed colours is no colour). Returns (cloud (K,4) float32, that point's
    index per kept voxel (K,), the kept voxel of each input point or -1 (N,))."""
    voxels = voxel_grid(points, leaf_size_m)
    member = np.empty(len(voxels.counts), dtype=np.int64)
    member[voxels.point_voxel] = np.arange(len(points))   # any one member (numpy keeps the last write)
    keep = voxels.counts >= minimum(voxels.counts)
    out = np.empty((int(keep.sum()), 4), dtype=np.float32)
    out[:, :3] = voxels.centroids[keep]
    out[:, 3] = np.asarray(points)[member[keep], 3]
    renumber = np.full(len(keep), -1, dtype=np.int64)
    renumber[keep] = np.arange(len(out))
    return out, member[keep], renumber[voxels.point_voxel]


def first_per_voxel(xyz, leaf_size_m):
    """Index of the first point of each occupied voxel, in input order (occupancy without density)."""
    point_voxel, m = voxel_index(_cell_columns(xyz, leaf_size_m))
    first = np.empty(m, dtype=np.int64)
    order = np.arange(len(point_voxel))[::-1]
    first[point_voxel[order]] = order          # numpy keeps the last write: written backwards, the first point
    return np.sort(first)
