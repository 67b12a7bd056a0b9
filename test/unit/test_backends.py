"""pr2_perception.perception.backends: every backend against independent numpy computations on synthetic inputs.

The `backend` fixture (conftest) runs each test once per backend and skips a backend whose library is missing.
"""
import numpy as np
import pytest

from pr2_perception.perception.backends import Backend, BackendUnavailable, available_backends, get_backend
from pr2_perception.perception.backends.base import numpy_passthrough_mask



# --- selection ---

def test_available_backends_and_auto():
    names = available_backends()
    assert set(names) <= {"pcl", "open3d"} and names, "no backend importable at all"
    auto = get_backend("auto")
    assert isinstance(auto, Backend) and auto.name == names[0]  # python-pcl preferred when importable
    assert get_backend(auto) is auto
    with pytest.raises(ValueError, match="unknown backend"):
        get_backend("cuda")


def test_unavailable_backend_raises_backend_unavailable(monkeypatch):
    import builtins
    real_import = builtins.__import__

    def no_pcl(name, *args, **kwargs):
        if name == "pcl":
            raise ImportError("No module named 'pcl'")
        return real_import(name, *args, **kwargs)

    import sys
    monkeypatch.delitem(sys.modules, "pr2_perception.perception.backends.pcl_backend", raising=False)
    monkeypatch.delitem(sys.modules, "pcl", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_pcl)
    with pytest.raises(BackendUnavailable, match="pcl"):
        get_backend("pcl")
    assert "pcl" not in available_backends()


# --- passthrough ---

@pytest.mark.parametrize("axis,lo,hi", [("z", 0.6, 1.1), ("y", -0.5, 0.5), ("x", 0.1, 0.3)])
def test_passthrough_equals_numpy(backend, axis, lo, hi):
    rng = np.random.default_rng(1)
    pts = rng.uniform(-1.5, 1.5, size=(20_000, 4)).astype(np.float32)
    col = "xyz".index(axis)
    # values exactly on, and one float32 step either side of, both limits
    edges = []
    for limit in (lo, hi):
        f = np.float32(limit)
        edges += [np.nextafter(f, np.float32(-9)), f, np.nextafter(f, np.float32(9))]
    pts[:len(edges), col] = edges
    pts[10, (col + 1) % 3] = np.nan  # NaN in another axis: irrelevant to this axis
    mask = backend.passthrough_mask(pts, axis, lo, hi)
    assert mask.dtype == bool and mask.shape == (len(pts),)
    expected = (pts[:, col] >= lo) & (pts[:, col] <= hi)
    np.testing.assert_array_equal(mask, expected)
    np.testing.assert_array_equal(mask[:6], [False, True, True, True, True, False])
    np.testing.assert_array_equal(mask, numpy_passthrough_mask(pts, axis, lo, hi))
    assert 0 < mask.sum() < len(pts)


def test_passthrough_accepts_xyz_only(backend):
    pts = np.array([[0, 0, 0.5], [0, 0, 0.7], [0, 0, 1.2]], dtype=np.float32)
    np.testing.assert_array_equal(backend.passthrough_mask(pts, "z", 0.6, 1.1), [False, True, False])


# --- voxel grid ---

def _grid_cells(backend_name, xyz, leaf):
    """Each backend's documented voxel of a point. Both grids have their faces at multiples of the leaf (PCL:
    floor(p * (1/leaf)) in float32; Open3D is pinned to the same grid by a sentinel point, computing in float64),
    so the two backends keep the same voxels."""
    if backend_name == "pcl":
        return np.floor(xyz.astype(np.float32) * np.float32(1.0 / leaf)).astype(np.int64)
    origin = (np.floor(xyz.astype(np.float64).min(axis=0) / leaf) - 1.0) * leaf
    return np.floor((xyz.astype(np.float64) - origin) / leaf).astype(np.int64)


@pytest.mark.parametrize("leaf", [0.05, 0.013])
def test_voxel_grid_centroids_and_membership(backend, leaf):
    rng = np.random.default_rng(2)
    xyz = np.vstack([
        rng.uniform([0.3, -0.5, 0.6], [0.9, 0.5, 1.1], size=(15_000, 3)),   # sparse
        rng.normal([0.6, 0.0, 0.8], 0.02, size=(5_000, 3)),                  # dense blob: many points per voxel
    ]).astype(np.float32)
    rng.shuffle(xyz)
    n = len(xyz)
    res = backend.voxel_grid(xyz, leaf)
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

    # every input maps to the voxel containing it: the partition is exactly the backend's grid cells,
    # and each centroid lies in its members' cell
    cells = _grid_cells(backend.name, xyz, leaf)
    _, cell_id = np.unique(cells, axis=0, return_inverse=True)
    cell_id = cell_id.ravel()
    assert len(np.unique(cell_id)) == m
    first_cell_of_voxel = np.full(m, -1)
    first_cell_of_voxel[pv] = cell_id
    np.testing.assert_array_equal(first_cell_of_voxel[pv], cell_id)  # one cell per voxel, one voxel per cell
    if backend.name == "pcl":
        cent_cells = _grid_cells("pcl", cent, leaf)
    else:
        origin = (np.floor(xyz.astype(np.float64).min(axis=0) / leaf) - 1.0) * leaf
        cent_cells = np.floor((cent.astype(np.float64) - origin) / leaf).astype(np.int64)
    np.testing.assert_array_equal(cent_cells[pv], cells)


def test_voxel_grid_single_voxel(backend):
    xyz = np.array([[0.101, 0.202, 0.303], [0.102, 0.204, 0.306], [0.103, 0.206, 0.309]], dtype=np.float32)
    res = backend.voxel_grid(xyz, 0.5)
    assert len(res.centroids) == 1
    np.testing.assert_array_equal(res.point_voxel, [0, 0, 0])
    np.testing.assert_allclose(res.centroids[0], xyz.astype(np.float64).mean(axis=0), atol=1e-6)


# --- statistical outlier removal ---

def test_sor_drops_isolated_points_keeps_plane(backend):
    rng = np.random.default_rng(3)
    g = np.arange(50) * 0.005
    gx, gy = np.meshgrid(g, g)
    plane = np.column_stack([gx.ravel() + 0.4, gy.ravel() - 0.1, np.full(gx.size, 0.7)])
    plane += rng.normal(0, 0.0005, plane.shape)
    far = rng.uniform([0.0, -1.0, 1.0], [1.5, 1.0, 1.6], size=(20, 3))  # isolated, >= 30 cm from the plane
    pts = np.vstack([plane, far]).astype(np.float32)
    perm = rng.permutation(len(pts))
    is_plane = perm < len(plane)
    mask = backend.statistical_outlier_mask(pts[perm], 10, 1.0)
    assert mask.dtype == bool and mask.shape == (len(pts),)
    assert mask[is_plane].all(), f"dropped {np.count_nonzero(~mask[is_plane])} plane points"
    assert not mask[~is_plane].any(), f"kept {np.count_nonzero(mask[~is_plane])} isolated points"


def test_sor_too_few_points_keeps_all(backend):
    pts = np.random.default_rng(4).uniform(0, 1, size=(5, 3)).astype(np.float32)
    assert backend.statistical_outlier_mask(pts, 10, 1.0).all()


# --- RANSAC plane ---

@pytest.fixture(scope="module")
def plane_scene():
    rng = np.random.default_rng(5)
    table = np.column_stack([rng.uniform(0.3, 0.9, 4000), rng.uniform(-0.45, 0.45, 4000),
                             0.61 + rng.normal(0, 0.002, 4000)])
    clutter = np.vstack([
        rng.uniform([0.3, -0.45, 0.65], [0.9, 0.45, 1.0], size=(1000, 3)),  # scattered above the table
        rng.normal([0.5, 0.1, 0.72], 0.02, size=(300, 3)),                  # an object-like blob
        np.column_stack([rng.uniform(0.4, 0.5, 200), np.full(200, -0.2), rng.uniform(0.65, 0.85, 200)]),  # wall
    ])
    pts = np.vstack([table, clutter]).astype(np.float32)
    perm = rng.permutation(len(pts))
    return pts[perm], np.flatnonzero(perm < len(table))


def test_segment_plane_finds_table(backend, plane_scene):
    pts, table_idx = plane_scene
    plane, inliers = backend.segment_plane(pts, 0.01, 100)
    plane = np.asarray(plane)
    assert plane.shape == (4,) and plane.dtype == np.float64
    assert np.linalg.norm(plane[:3]) == pytest.approx(1.0, abs=1e-9)
    assert abs(plane[2]) > 0.999
    height = -plane[3] / plane[2]
    assert abs(height - 0.61) < 0.002, height
    assert inliers.dtype == np.int64
    missing = np.setdiff1d(table_idx, inliers)
    extra = np.setdiff1d(inliers, table_idx)
    assert len(missing) == 0 and len(extra) == 0, f"{len(missing)} table points missing, {len(extra)} extra"
    # inliers are exactly the points within the threshold of the returned plane
    distance = np.abs(pts.astype(np.float64) @ plane[:3] + plane[3])
    np.testing.assert_array_equal(np.sort(inliers), np.flatnonzero(distance < 0.01))


def test_segment_plane_too_few_points(backend):
    plane, inliers = backend.segment_plane(np.zeros((2, 3), dtype=np.float32), 0.01, 100)
    assert plane is None and len(inliers) == 0


# --- Euclidean clustering ---

def _lattice_blob(center, shape, spacing, rng):
    axes = [np.arange(k) * spacing for k in shape]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid + np.asarray(center) + rng.uniform(-0.001, 0.001, grid.shape)


def test_euclidean_clusters_exact_sets(backend):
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

    clusters = backend.euclidean_clusters(pts, 0.02, 30, 300)
    # 18 is below the minimum and 512 above the maximum; 30 and 300 sit exactly on the limits (kept)
    expected_sizes = [300, 216, 125, 48, 30]
    assert [len(c) for c in clusters] == expected_sizes  # largest first
    for c, size in zip(clusters, expected_sizes):
        assert c.dtype == np.int64
        blob = sizes.index(size)
        np.testing.assert_array_equal(np.sort(c), np.flatnonzero(blob_of == blob))

    everything = backend.euclidean_clusters(pts, 0.02, 1, 10_000)
    assert sorted(len(c) for c in everything) == sorted(sizes)
    merged = backend.euclidean_clusters(pts, 0.5, 1, 10_000)  # tolerance above the gaps: one cluster
    assert len(merged) == 1 and len(merged[0]) == len(pts)


def test_euclidean_clusters_empty(backend):
    assert backend.euclidean_clusters(np.zeros((0, 3), dtype=np.float32), 0.02, 1, 100) == []


# --- python-pcl vs Open3D on the full pipeline ---

@pytest.fixture(scope="module")
def both_backends_default_frame(load_backend, traced_run, frame_by_name, default_config_path, scorer):
    pcl_backend = load_backend("pcl")
    o3d_backend = load_backend("open3d")
    name = "default-s0"  # the default noisy frame
    frame = frame_by_name(name)
    runs = {b.name: traced_run(default_config_path, b, name).result for b in (pcl_backend, o3d_backend)}
    return frame, {k: {s.label: s for s in scorer(r, frame)} for k, r in runs.items()}, runs


def test_backends_agree_on_objects(both_backends_default_frame):
    frame, scores, runs = both_backends_default_frame
    assert len(runs["pcl"].clusters) == len(runs["open3d"].clusters) == len(frame.objects)
    assert set(scores["pcl"]) == set(scores["open3d"]) == set(range(1, len(frame.objects) + 1))


def test_backends_agree_on_cluster_geometry(both_backends_default_frame):
    frame, scores, _ = both_backends_default_frame
    problems = []
    for label, a in scores["pcl"].items():
        b = scores["open3d"][label]
        name = frame.objects[label - 1].name
        if abs(a.size - b.size) > 0.10 * max(a.size, b.size):
            problems.append(f"{name}: sizes {a.size} vs {b.size}")
        gap = np.linalg.norm(a.centroid - b.centroid)
        if gap > 0.005:
            problems.append(f"{name}: centroids {gap * 1000:.1f} mm apart")
    assert not problems, "; ".join(problems)
