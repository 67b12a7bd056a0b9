"""perception.voxels: the one voxel grid (PCL's cells and order, numpy), checked against per-voxel means computed
here, against python-pcl's VoxelGrid where it is installed, and its dense and sparse key paths against each other."""
import numpy as np
import pytest

from pr2_perception.perception import voxels
from pr2_perception.perception.voxels import first_per_voxel, voxel_grid


def pcl_cells(xyz, leaf):
    """PCL's voxel of a point: floor(p * (1/leaf)) in float32."""
    return np.floor(xyz.astype(np.float32) * np.float32(1.0 / leaf)).astype(np.int64)


@pytest.mark.parametrize("leaf", [0.05, 0.013])
def test_voxel_grid_centroids_and_membership(leaf):
    rng = np.random.default_rng(2)
    xyz = np.vstack([
        rng.uniform([0.3, -0.5, 0.6], [0.9, 0.5, 1.1], size=(15_000, 3)),   # sparse
        rng.normal([0.6, 0.0, 0.8], 0.02, size=(5_000, 3)),                  # dense blob: many points per voxel
    ]).astype(np.float32)
    rng.shuffle(xyz)
    n = len(xyz)
    res = voxel_grid(xyz, leaf)
    cent, pv = np.asarray(res.centroids), np.asarray(res.point_voxel)
    m = len(cent)
    assert cent.shape == (m, 3) and pv.shape == (n,) and pv.dtype == np.int64
    assert pv.min() >= 0 and pv.max() < m

    # counts add up, and every output voxel has at least one member
    counts = np.bincount(pv, minlength=m)
    assert counts.sum() == n and counts.min() >= 1
    assert counts.max() > 10  # the dense blob really tests averaging

    # centroids are the per-voxel means, computed here independently of the backend
    means = np.stack([np.bincount(pv, weights=xyz[:, k].astype(np.float64), minlength=m) for k in range(3)], 1)
    means /= counts[:, None]
    np.testing.assert_allclose(cent, means, rtol=0, atol=1e-6)

    # a voxel's members fit inside one leaf-sized cube (grid-independent)
    for k in range(3):
        lo = np.full(m, np.inf)
        hi = np.full(m, -np.inf)
        np.minimum.at(lo, pv, xyz[:, k])
        np.maximum.at(hi, pv, xyz[:, k])
        assert (hi - lo).max() < leaf + 1e-6

    # every input maps to the voxel containing it: the partition is exactly PCL's grid cells,
    # and each centroid lies in its members' cell
    cells = pcl_cells(xyz, leaf)
    _, cell_id = np.unique(cells, axis=0, return_inverse=True)
    cell_id = cell_id.ravel()
    assert len(np.unique(cell_id)) == m
    first_cell_of_voxel = np.full(m, -1)
    first_cell_of_voxel[pv] = cell_id
    np.testing.assert_array_equal(first_cell_of_voxel[pv], cell_id)  # one cell per voxel, one voxel per cell
    np.testing.assert_array_equal(pcl_cells(cent, leaf)[pv], cells)
    # voxels numbered in PCL's order: by z, then y, then x cell
    order = np.lexsort((pcl_cells(cent, leaf)[:, 0], pcl_cells(cent, leaf)[:, 1], pcl_cells(cent, leaf)[:, 2]))
    np.testing.assert_array_equal(order, np.arange(m))


def test_voxel_grid_single_voxel():
    xyz = np.array([[0.101, 0.202, 0.303], [0.102, 0.204, 0.306], [0.103, 0.206, 0.309]], dtype=np.float32)
    res = voxel_grid(xyz, 0.5)
    assert len(res.centroids) == 1
    np.testing.assert_array_equal(res.point_voxel, [0, 0, 0])
    np.testing.assert_allclose(res.centroids[0], xyz.astype(np.float64).mean(axis=0), atol=1e-6)


def _scene_like(seed=4, n=60_000):
    rng = np.random.default_rng(seed)
    table = np.column_stack([rng.uniform(0.33, 0.87, n), rng.uniform(-0.45, 0.45, n), rng.normal(0.61, 0.001, n)])
    boxes = rng.uniform([0.4, -0.3, 0.61], [0.7, 0.3, 0.8], size=(n // 3, 3))
    return np.vstack([table, boxes]).astype(np.float32)


def test_matches_pythons_pcl_voxel_grid():
    """Same voxels, same order, same centroids (to float32 rounding) as PCL's VoxelGrid: results do not change
    with the implementation."""
    pcl = pytest.importorskip("pcl", reason="python-pcl is not installed (Debian 13 has none)")
    xyz = _scene_like()
    cloud = pcl.PointCloud()
    cloud.from_array(xyz)
    grid = cloud.make_voxel_grid_filter()
    grid.set_leaf_size(0.01, 0.01, 0.01)
    theirs = grid.filter().to_array()
    ours = voxel_grid(xyz, 0.01).centroids
    assert ours.shape == theirs.shape
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=2e-6)


def test_dense_and_sparse_keys_agree(monkeypatch):
    xyz = _scene_like(seed=5, n=20_000)
    xyz[:10, 0] += 40.0                        # far points: the occupied box of cells becomes huge
    dense = voxel_grid(xyz[10:], 0.01)
    sparse_all = voxel_grid(xyz, 0.01)         # takes the np.unique path
    monkeypatch.setattr(voxels, "DENSE_CELLS_PER_POINT", 0)
    sparse = voxel_grid(xyz[10:], 0.01)
    np.testing.assert_array_equal(dense.point_voxel, sparse.point_voxel)
    np.testing.assert_array_equal(dense.centroids, sparse.centroids)
    assert len(sparse_all.centroids) == len(dense.centroids) + len(np.unique(pcl_cells(xyz[:10], 0.01), axis=0))


def test_first_per_voxel():
    xyz = np.array([[0.001, 0, 0], [0.5, 0, 0], [0.002, 0, 0], [0.501, 0, 0], [0.9, 0, 0]], dtype=np.float32)
    np.testing.assert_array_equal(first_per_voxel(xyz, 0.1), [0, 1, 4])
    assert len(first_per_voxel(np.empty((0, 3), np.float32), 0.1)) == 0
