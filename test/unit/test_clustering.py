"""perception.clustering: Euclidean clusters as exact point sets, size limits, order, and the same clusters as
python-pcl's EuclideanClusterExtraction where it is installed."""
import numpy as np
import pytest

from pr2_perception.perception.clustering import euclidean_clusters, neighbour_pairs, pairs_within


def _lattice_blob(center, shape, spacing, rng):
    axes = [np.arange(k) * spacing for k in shape]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid + np.asarray(center) + rng.uniform(-0.001, 0.001, grid.shape)


def test_euclidean_clusters_exact_sets():
    rng = np.random.default_rng(6)
    # lattice blobs (1 cm spacing: connected at 2 cm tolerance), >= 30 cm apart
    shapes = {"48": (4, 4, 3), "125": (5, 5, 5), "216": (6, 6, 6), "18": (3, 3, 2), "512": (8, 8, 8),
              "30": (5, 3, 2), "300": (10, 10, 3)}
    blobs = [_lattice_blob((0.4 * i, 0.3 * (i % 2), 0.7), s, 0.01, rng) for i, s in enumerate(shapes.values())]
    sizes = [len(b) for b in blobs]
    assert sizes == [48, 125, 216, 18, 512, 30, 300]
    pts = np.vstack(blobs).astype(np.float32)
    blob_of = np.repeat(np.arange(len(blobs)), sizes)
    perm = rng.permutation(len(pts))
    pts, blob_of = pts[perm], blob_of[perm]

    clusters = euclidean_clusters(pts, 0.02, 30, 300)
    # 18 is below the minimum and 512 above the maximum; 30 and 300 sit exactly on the limits (kept)
    expected_sizes = [300, 216, 125, 48, 30]
    assert [len(c) for c in clusters] == expected_sizes  # largest first
    for c, size in zip(clusters, expected_sizes):
        assert c.dtype == np.int64
        blob = sizes.index(size)
        np.testing.assert_array_equal(np.sort(c), np.flatnonzero(blob_of == blob))

    everything = euclidean_clusters(pts, 0.02, 1, 10_000)
    assert sorted(len(c) for c in everything) == sorted(sizes)
    merged = euclidean_clusters(pts, 0.5, 1, 10_000)  # tolerance above the gaps: one cluster
    assert len(merged) == 1 and len(merged[0]) == len(pts)


def test_euclidean_clusters_empty():
    assert euclidean_clusters(np.zeros((0, 3), dtype=np.float32), 0.02, 1, 100) == []


def test_same_clusters_as_pcl(frame_by_name, traced_run, default_config_path, load_backend):
    """On a real objects cloud: the same point sets, in the same order, as PCL's EuclideanClusterExtraction."""
    pcl = pytest.importorskip("pcl", reason="python-pcl is not installed (Debian 13 has none)")
    objects = traced_run(default_config_path, load_backend("open3d"), "default-s0").result.objects
    cloud = pcl.PointCloud(np.ascontiguousarray(objects[:, :3], dtype=np.float32))
    ec = cloud.make_EuclideanClusterExtraction()
    ec.set_ClusterTolerance(0.02)
    ec.set_MinClusterSize(8)
    ec.set_MaxClusterSize(25000)
    ec.set_SearchMethod(cloud.make_kdtree())
    theirs = sorted((np.sort(np.asarray(c)) for c in ec.Extract()), key=len, reverse=True)
    ours = euclidean_clusters(objects, 0.02, 8, 25000)
    assert [len(c) for c in ours] == [len(c) for c in theirs] and len(ours) >= 5
    for a, b in zip(ours, theirs):
        np.testing.assert_array_equal(a, b)


def test_neighbour_pairs_and_pairs_within_a_smaller_radius():
    rng = np.random.default_rng(3)
    xyz = rng.uniform(0, 0.2, size=(600, 3))
    gaps = np.linalg.norm(xyz[:, None] - xyz[None], axis=2)
    for radius in (0.03, 0.02):
        expected = {(i, j) for i, j in zip(*np.nonzero(np.triu(gaps <= radius, 1)))}
        assert {tuple(p) for p in neighbour_pairs(xyz, radius).tolist()} == expected
        within = pairs_within(xyz, neighbour_pairs(xyz, 0.04), radius)
        assert {tuple(p) for p in within.tolist()} == expected and len(within) == len(expected)
    assert neighbour_pairs(np.empty((0, 3)), 0.02).shape == (0, 2)
    pairs = neighbour_pairs(xyz, 0.02)
    np.testing.assert_array_equal(np.sort(np.concatenate(euclidean_clusters(xyz, 0.02, 1, 600, pairs))),
                                  np.arange(600))
    assert [len(c) for c in euclidean_clusters(xyz, 0.02, 1, 600, pairs)] == \
        [len(c) for c in euclidean_clusters(xyz, 0.02, 1, 600)]
