"""pr2_perception.perception.backends: every backend against independent numpy computations on synthetic inputs.

The `backend` fixture (conftest) runs each test once per backend and skips a backend whose library is missing.
"""
import numpy as np
import pytest

from pr2_perception.perception.backends import Backend, BackendUnavailable, available_backends, get_backend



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
