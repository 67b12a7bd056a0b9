"""pr2_perception.perception.pipeline: the full pipeline on synthetic frames scored against ground truth, and bad input.

Frames (conftest.FRAME_SPECS): the default RoboND scene-2 layout with noise seeds 0, 1, 2, the same layout without
noise, and a second layout of 3 boxes + 2 cylinders (seed 7). Each (config, backend, frame) runs once per session.
"""
import dataclasses
import math

import numpy as np
import pytest

from pr2_perception.perception.cloud import unpack_rgb
from pr2_perception.perception.config import PipelineConfig, VoxelGridConfig
from pr2_perception.perception.pipeline import PerceptionPipeline, PipelineResult, _median_of_histogram
from pr2_perception.sim.synthetic import NOISE, TABLE_TOP_Z, object_surface_centroid


NOISY_FRAMES = ["default-s0", "default-s1", "default-s2", "boxcyl-s7"]
ALL_FRAMES = NOISY_FRAMES + ["clean"]
N_OBJECTS = 5  # both layouts have 5 objects, labelled 1..5

FILTER_STAGES = {"passthrough", "downsampled", "noise_filtered"}
STAGES = FILTER_STAGES | {"table", "objects", "cluster"}
# table/objects come out of the "plane" step and cluster out of "clustering": those are timed under the step's name
TIMINGS = FILTER_STAGES | {"plane", "clustering", "total"}


@pytest.fixture
def run_default(traced_run, default_config_path, backend):
    return lambda frame_name: traced_run(default_config_path, backend, frame_name)


def _by_label(scores):
    return {s.label: s for s in scores}


# --- the default config on good frames ---

@pytest.mark.parametrize("frame_name", ALL_FRAMES)
def test_each_object_is_exactly_one_pure_cluster(run_default, frame_by_name, scorer, frame_name):
    frame = frame_by_name(frame_name)
    result = run_default(frame_name).result
    assert result.reason is None
    scores = scorer(result, frame)
    labels = [s.label for s in scores]
    summary = [(s.label, s.size, round(s.purity, 3)) for s in scores]
    assert sorted(labels) == list(range(1, len(frame.objects) + 1)), f"cluster -> label not a bijection: {summary}"
    for s in scores:
        assert s.purity >= 0.98, f"{frame.objects[s.label - 1].name}: purity {s.purity:.3f} {s.label_counts}"
    # clusters are largest first and every cluster point traces back to an input point of the same voxel
    sizes = [len(c) for c in result.clusters]
    assert sizes == sorted(sizes, reverse=True)
    for pts, src in zip(result.clusters, result.cluster_sources):
        assert src.dtype == np.int64 and len(np.unique(src)) == len(src)
        gap = np.abs(pts[:, :3].astype(np.float64) - frame.points[src, :3]).max()
        assert gap <= 0.01 + 1e-6  # a voxel centroid and one of its members: within one leaf per axis
        np.testing.assert_array_equal(pts[:, 3].view(np.uint32), frame.points[src, 3].view(np.uint32))


@pytest.mark.parametrize("frame_name", ALL_FRAMES)
def test_table_plane(run_default, frame_name):
    result = run_default(frame_name).result
    plane = result.plane
    assert plane is not None
    normal = plane[:3]
    assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-9)
    angle = math.degrees(math.acos(min(1.0, normal[2])))  # against +z: a downward normal fails
    assert angle <= 1.0, f"table normal {normal} is {angle:.2f} deg from +z"
    height = -plane[3] / plane[2]
    assert abs(height - TABLE_TOP_Z) <= 0.003, height
    assert len(result.table) >= PipelineConfig().plane.min_inliers


@pytest.mark.parametrize("frame_name", NOISY_FRAMES)
def test_objects_stage_is_free_of_noise(run_default, frame_by_name, frame_name):
    """Measured on every noisy frame with both backends: 0 noise points among ~750-1350 objects-stage points
    (min_points_per_voxel=3 drops the lone noise points). The bound leaves a wide margin."""
    frame = frame_by_name(frame_name)
    run = run_default(frame_name)
    labels = frame.labels[run.objects_source]
    assert len(labels) > 500
    share = np.mean(labels == NOISE)
    assert share <= 0.005, f"{share:.2%} of the objects stage is noise"
    in_clusters = frame.labels[np.concatenate(run.result.cluster_sources)]
    assert np.mean(in_clusters == NOISE) <= 0.005


@pytest.mark.parametrize("frame_name", ALL_FRAMES)
def test_stages_and_timings(run_default, frame_name):
    result = run_default(frame_name).result
    assert set(result.stages) == STAGES
    assert set(result.timings) == TIMINGS
    assert all(t >= 0 for t in result.timings.values())
    assert result.timings["total"] >= sum(result.timings[k] for k in TIMINGS - {"total"}) * 0.99
    # each stage only ever removes points; table + objects is the filtered cloud
    n = {k: len(v) for k, v in result.stages.items()}
    assert n["passthrough"] >= n["downsampled"] >= n["noise_filtered"] == n["table"] + n["objects"]
    assert n["cluster"] == sum(len(c) for c in result.clusters) <= n["objects"]
    assert all(v.shape[1:] == (4,) and v.dtype == np.float32 for v in result.stages.values())
    np.testing.assert_array_equal(result.stages["table"], result.table)
    np.testing.assert_array_equal(result.stages["objects"], result.objects)


@pytest.mark.parametrize("label", range(1, N_OBJECTS + 1))
@pytest.mark.parametrize("frame_name", NOISY_FRAMES)
def test_cluster_centroid_within_1cm_of_surface_centroid(run_default, backend, frame_by_name, scorer, frame_name,
                                                         label):
    """The pick centroid (mean of the cluster's full-resolution points) against the mean of the object's clean
    points; worst measured here 8.4 mm (biscuits: its lowest centimetre goes to the table plane)."""
    frame = frame_by_name(frame_name)
    scores = _by_label(scorer(run_default(frame_name).result, frame))
    assert label in scores, f"no cluster for {frame.objects[label - 1].name}"
    offset = np.linalg.norm(scores[label].centroid - object_surface_centroid(frame, label))
    assert offset <= 0.01, f"{frame.objects[label - 1].name}: centroid {offset * 100:.2f} cm off"


def test_full_resolution_clusters_match_their_members(run_default, frame_by_name):
    frame = frame_by_name("default-s0")
    result = run_default("default-s0").result
    assert len(result.full_clusters) == len(result.cluster_members) == len(result.clusters)
    for full, members, voxels in zip(result.full_clusters, result.cluster_members, result.clusters):
        np.testing.assert_array_equal(full, frame.points[members])
        assert len(full) > 5 * len(voxels)  # ~10 sensor points per 1 cm voxel on these surfaces
        # share of noise points among them stays tiny (near-surface noise that shares a voxel with the object)
        assert (frame.labels[members] == NOISE).mean() < 0.01
    all_members = np.concatenate(result.cluster_members)
    assert len(np.unique(all_members)) == len(all_members)  # no input point in two clusters


# --- the seed write-up's config is worse ---

def test_seed_config_merges_objects(traced_run, seed_config_path, backend, frame_by_name, scorer):
    """Documents why the defaults differ: on the default frame the seed config (SOR first, 5 cm tolerance) puts soap
    and glue in one cluster (measured: 336 soap + 117 glue + 15 noise points with python-pcl; 352 + 122 + 11 with
    Open3D), so only 4 clusters come out for 5 objects."""
    frame = frame_by_name("default-s0")
    result = traced_run(seed_config_path, backend, "default-s0").result
    scores = scorer(result, frame)
    merged = []
    for s in scores:
        big = sorted(k for k, v in s.label_counts.items() if k >= 1 and v >= 0.10 * s.size)
        if len(big) >= 2:
            merged.append([frame.objects[k - 1].name for k in big])
    assert merged, f"no merged cluster: {[s.label_counts for s in scores]}"
    assert ["soap", "glue"] in merged
    assert len(result.clusters) < len(frame.objects)
    assert sorted(s.label for s in scores) != list(range(1, len(frame.objects) + 1))
    # ... and it lets noise into the clusters, which the defaults do not
    noise = sum(s.label_counts.get(NOISE, 0) for s in scores)
    assert noise >= 20


# --- bad input: never raises, says why ---

@pytest.fixture
def pipeline(default_config, backend):
    return PerceptionPipeline(default_config, backend=backend)


def _assert_refused(result, *words):
    assert isinstance(result, PipelineResult)
    assert result.reason, "reason not set"
    assert not result.ok
    for word in words:
        assert word in result.reason, result.reason
    assert result.clusters == [] and result.cluster_sources == []
    assert "total" in result.timings


BAD_INPUTS = {
    "empty": (lambda: np.zeros((0, 4), dtype=np.float32), "empty cloud"),
    "all-nan": (lambda: np.full((1000, 4), np.nan, dtype=np.float32), "no finite points"),
    "inf-xyz": (lambda: np.full((10, 3), np.inf, dtype=np.float32), "no finite points"),
    "single-point": (lambda: np.array([[0.6, 0.0, 0.7, 0.0]], dtype=np.float32), "no points left after"),
    "shape-N5": (lambda: np.zeros((100, 5), dtype=np.float32), "(100, 5)"),
    "one-dimensional": (lambda: np.zeros(4, dtype=np.float32), "shape"),
    "strings": (lambda: ["a", "b", "c"], "not a numeric array"),
    "ragged-list": (lambda: [[0.6, 0.0, 0.7], [0.6, 0.0]], "not a numeric array"),
    "none": (lambda: None, "shape"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS.values()), ids=list(BAD_INPUTS))
def test_bad_input_sets_reason(pipeline, case):
    make, words = case
    _assert_refused(pipeline.run(make()), words)


def test_xyz_only_cloud_works(pipeline, default_frame, scorer):
    result = pipeline.run(default_frame.points[:, :3].copy())
    assert result.reason is None
    scores = scorer(result, default_frame)
    assert sorted(s.label for s in scores) == list(range(1, len(default_frame.objects) + 1))
    assert all(s.purity >= 0.98 for s in scores)
    assert all(np.isnan(c[:, 3]).all() for c in result.clusters)
    np.testing.assert_array_equal(unpack_rgb(result.clusters[0][:, 3]), 0)  # unknown colour reads as black


def test_cloud_without_a_plane_is_clustered_whole(pipeline):
    """One ball and no table: RANSAC's best plane (a band across the ball, ~60 voxels) is under min_inliers, so
    the result says so and clusters every point: the ball comes back as one cluster."""
    rng = np.random.default_rng(10)
    directions = rng.normal(size=(20_000, 3))
    ball = np.array([0.6, 0.0, 0.8]) + 0.05 * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    result = pipeline.run(ball)
    assert result.reason.startswith("no table plane found"), result.reason
    assert result.plane is None and len(result.table) == 0
    assert len(result.clusters) == 1 and len(result.clusters[0]) == len(result.stages["downsampled"])


@pytest.fixture(scope="module")
def two_million_points(default_frame):
    rng = np.random.default_rng(11)
    reps = -(-2_000_000 // len(default_frame.points))
    big = np.tile(default_frame.points, (reps, 1))[:2_000_000].copy()
    big[:, :3] += rng.normal(0.0, 0.002, size=(len(big), 3)).astype(np.float32)
    return big


def test_two_million_points_complete(pipeline, two_million_points):
    result = pipeline.run(two_million_points)
    assert isinstance(result, PipelineResult)
    assert result.reason is None or "failed" not in result.reason, result.reason
    assert len(result.stages["passthrough"]) > 300_000
    assert result.timings["total"] < 20  # measured 0.2-0.8 s; only guards against a stall


def test_above_max_input_points(default_frame, backend):
    config = PipelineConfig.from_dict({"max_input_points": 1000})
    _assert_refused(PerceptionPipeline(config, backend=backend).run(default_frame.points), "max_input_points")
    # at the limit it runs
    ok = PerceptionPipeline(config, backend=backend).run(default_frame.points[:1000])
    assert "max_input_points" not in (ok.reason or "")


def test_passthrough_removes_everything(default_frame, backend):
    config = PipelineConfig.from_dict({"passthrough": [{"axis": "z", "min_m": 5.0, "max_m": 6.0}]})
    result = PerceptionPipeline(config, backend=backend).run(default_frame.points)
    _assert_refused(result)
    assert result.reason == "no points left after passthrough"
    assert len(result.stages["passthrough"]) == 0


def test_backend_failure_becomes_reason(default_frame, default_config, backend, monkeypatch):
    pipeline = PerceptionPipeline(default_config, backend=backend)

    def boom(*args, **kwargs):
        raise RuntimeError("simulated library crash")

    monkeypatch.setattr(pipeline.backend, "segment_plane", boom)
    result = pipeline.run(default_frame.points)
    assert result.reason == "plane failed: RuntimeError: simulated library crash"
    assert len(result.stages["downsampled"]) > 1000  # what succeeded before the failure is kept
    assert result.plane is None and result.clusters == []


def test_run_is_deterministic(default_frame, default_config, backend):
    a = PerceptionPipeline(default_config, backend=backend).run(default_frame.points)
    b = PerceptionPipeline(default_config, backend=backend).run(default_frame.points)
    assert len(a.clusters) == len(b.clusters)
    for x, y in zip(a.cluster_sources, b.cluster_sources):
        np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(a.plane, b.plane)


def test_ransac_on_a_sample_then_refitted_finds_the_full_clouds_plane(default_frame, default_config, backend):
    """plane.max_ransac_points: RANSAC on an even sample, the plane refitted to every point within the threshold
    (PCL's own last step): the plane and inliers of RANSAC on every point, to within the sensor noise."""
    full_config = dataclasses.replace(default_config, plane=dataclasses.replace(default_config.plane,
                                                                                max_ransac_points=0))
    sampled, full = (PerceptionPipeline(c, backend=backend).run(default_frame.points) for c in (default_config,
                                                                                               full_config))
    assert len(full.stages["downsampled"]) > 2 * default_config.plane.max_ransac_points   # really sampled
    assert abs(sampled.plane[:3] @ full.plane[:3]) > 1 - 1e-6 and abs(sampled.plane[3] - full.plane[3]) < 2e-4
    assert abs(len(sampled.table) - len(full.table)) <= 0.005 * len(full.table)
    assert [len(c) for c in sampled.clusters] == [len(c) for c in full.clusters]
    lone = PerceptionPipeline(full_config, backend=backend)._fit_plane(full.stages["downsampled"])
    direct = backend.segment_plane(full.stages["downsampled"], default_config.plane.distance_threshold_m,
                                   default_config.plane.max_iterations)
    np.testing.assert_array_equal(lone[1], direct[1])      # 0: the backend's RANSAC as it is


@pytest.mark.parametrize("radius", [0.03, 0.015])
def test_cluster_pairs_are_each_clusters_close_pairs(default_frame, default_config, backend, radius):
    """run(pairs_within_m=r) hands the features exactly the pairs a search of each cluster alone would find (above
    and below the clustering's tolerance), and the same clusters as a run without them."""
    pipeline = PerceptionPipeline(default_config, backend=backend)
    plain, result = pipeline.run(default_frame.points), pipeline.run(default_frame.points, pairs_within_m=radius)
    assert plain.cluster_pairs is None and len(result.clusters) == len(plain.clusters) >= 3
    for a, b in zip(result.cluster_sources, plain.cluster_sources):
        np.testing.assert_array_equal(a, b)
    stacked = np.concatenate(result.clusters)[:, :3].astype(np.float64)
    cluster = np.repeat(np.arange(len(result.clusters)), [len(c) for c in result.clusters])
    gaps = np.linalg.norm(stacked[:, None] - stacked[None], axis=2)
    close = (gaps <= radius) & (cluster[:, None] == cluster[None])
    expected = {(i, j) for i, j in zip(*np.nonzero(np.triu(close, 1)))}
    got = {tuple(pair) for pair in result.cluster_pairs.tolist()}
    assert got == expected and len(got) == len(result.cluster_pairs) and len(got) > 1000


@pytest.mark.parametrize("first", [True, False], ids=["crop-first", "crop-later"])
def test_passthrough_limits_are_inclusive_and_drop_nan(first):
    """The crop keeps min <= v <= max on each limit's axis (float32 edges exactly), drops non-finite points, and
    gives the same points whether it runs first on the columns or later on the cloud."""
    rng = np.random.default_rng(1)
    pts = rng.uniform([0.3, -0.6, 0.5], [0.9, 0.6, 1.2], size=(5000, 3)).astype(np.float32)
    edges = [np.nextafter(np.float32(0.6), np.float32(0)), np.float32(0.6), np.float32(1.1),
             np.nextafter(np.float32(1.1), np.float32(2))]
    pts[:4, 2] = edges
    pts[:4, 1] = 0.0
    pts[4] = [np.nan, 0.0, 0.8]
    pts[5] = [np.inf, 0.0, 0.8]     # x has no limit: still checked for finiteness
    pts[6] = [0.5, -np.inf, 0.8]
    order = ["passthrough", "voxel_grid"] if first else ["voxel_grid", "passthrough"]
    config = PipelineConfig(filter_order=order, voxel_grid=VoxelGridConfig(enabled=False))
    result = PerceptionPipeline(config, backend="auto").run(pts)
    kept = result.stage_sources["passthrough"]
    expected = np.flatnonzero(np.isfinite(pts).all(axis=1) & (pts[:, 2] >= np.float32(0.6))
                              & (pts[:, 2] <= np.float32(1.1)) & (pts[:, 1] >= -0.5) & (pts[:, 1] <= 0.5))
    np.testing.assert_array_equal(np.sort(kept), expected)
    assert {1, 2} <= set(kept.tolist()) and not {0, 3, 4, 5, 6} & set(kept.tolist())


def test_percentile_is_numpys():
    from pr2_perception.perception.pipeline import percentile
    rng = np.random.default_rng(2)
    for n in (1, 2, 3, 7, 50, 888):
        values = rng.normal(size=n)
        for q in (0, 2, 50, 98, 100):
            assert percentile(values, q) == pytest.approx(np.percentile(values, q), rel=0, abs=1e-12)
    with pytest.raises(ValueError):
        percentile(np.empty(0), 50)


def test_clusters_that_cannot_be_objects_are_dropped():
    """A strip below the table plane (its front edge) and a box cut by the crop's y limit are no objects; a box
    standing on the table is one."""
    rng = np.random.default_rng(4)

    def slab(x, y, z, n):
        return np.column_stack([rng.uniform(*x, n), rng.uniform(*y, n), rng.uniform(*z, n)])
    table = slab((0.35, 0.85), (-0.45, 0.45), (0.6095, 0.6105), 60_000)
    strip = slab((0.33, 0.34), (-0.45, 0.45), (0.601, 0.604), 3_000)       # the front edge, under the top
    box = slab((0.55, 0.62), (0.0, 0.07), (0.62, 0.70), 6_000)             # an object
    rim = slab((0.30, 0.60), (0.48, 0.52), (0.62, 0.80), 6_000)            # a dropbox wall through the crop side
    pts = np.vstack([table, strip, box, rim]).astype(np.float32)
    tight = {"plane": {"distance_threshold_m": 0.005}}   # so the strip, 6-9 mm under the top, is no table inlier
    result = PerceptionPipeline(PipelineConfig.from_dict(tight), backend="auto").run(pts)
    assert len(result.clusters) == 1
    assert 0.55 < result.centroids()[0][0] < 0.62 and 0.0 < result.centroids()[0][1] < 0.07
    reasons = sorted(why for why, _ in result.dropped)
    assert len(reasons) == 2 and "cut by the crop's y limits" in reasons and reasons[1].startswith("too flat")
    off = PipelineConfig.from_dict(dict(tight, object_filter={"enabled": False}))
    assert len(PerceptionPipeline(off, backend="auto").run(pts).clusters) == 3


def test_a_line_of_voxels_is_no_object():
    """A veil of mixed depth pixels along one camera ray behind a box edge (one voxel wide, measured in the
    challenge world) is dropped as a line; a thin but real object, a 2 cm wide stick, is kept."""
    rng = np.random.default_rng(6)
    table = np.column_stack([rng.uniform(0.35, 0.85, 60_000), rng.uniform(-0.45, 0.45, 60_000),
                             np.full(60_000, 0.61)])
    t = rng.uniform(0.0, 1.0, 2_000)
    veil = np.column_stack([0.60 + 0.12 * t, np.full(len(t), -0.2), 0.62 + 0.13 * t])   # a diagonal ray
    stick = np.column_stack([rng.uniform(0.50, 0.52, 4_000), rng.uniform(0.10, 0.25, 4_000),
                             rng.uniform(0.62, 0.66, 4_000)])
    pts = np.vstack([table, veil, stick]).astype(np.float32)
    result = PerceptionPipeline(PipelineConfig(), backend="auto").run(pts)
    assert len(result.clusters) == 1 and 0.10 < result.centroids()[0][1] < 0.25
    assert [why for why, _ in result.dropped if why.startswith("a line")]
    off = PipelineConfig.from_dict({"object_filter": {"min_thickness_m": 0.0}})
    assert len(PerceptionPipeline(off, backend="auto").run(pts).clusters) == 2


def test_a_two_tier_table_gives_the_objects_on_both_tiers():
    """Tiers at z 0.55 and 0.825 joined by a riser (the challenge world's table): with max_planes 3 the tiers and the
    riser are removed as planes, and each box stands on its own tier; with one plane the upper box comes out as part
    of one big cluster with the riser and the upper tier."""
    rng = np.random.default_rng(5)

    def slab(x, y, z, n):
        return np.column_stack([rng.uniform(*x, n), rng.uniform(*y, n), rng.uniform(*z, n)])
    lower = slab((0.30, 0.90), (-0.5, 0.5), (0.5495, 0.5505), 60_000)
    upper = slab((0.90, 1.30), (-0.5, 0.5), (0.8245, 0.8255), 40_000)
    riser = slab((0.8995, 0.9005), (-0.5, 0.5), (0.55, 0.825), 25_000)
    low_box = slab((0.55, 0.62), (0.0, 0.07), (0.56, 0.66), 6_000)
    high_box = slab((1.05, 1.12), (-0.2, -0.13), (0.835, 0.95), 6_000)
    pts = np.vstack([lower, upper, riser, low_box, high_box]).astype(np.float32)
    crop = {"passthrough": [{"axis": "z", "min_m": 0.5, "max_m": 1.2}]}
    tiers = PipelineConfig.from_dict(dict(crop, plane={"max_planes": 3}))
    result = PerceptionPipeline(tiers, backend="auto").run(pts)
    assert len(result.planes) == 3 and len(result.clusters) == 2
    centroids = sorted(result.centroids().tolist())
    assert 0.55 < centroids[0][0] < 0.62 and 1.05 < centroids[1][0] < 1.12
    for centroid, plane in zip(result.centroids(), result.cluster_planes):
        up = plane if plane[2] > 0 else -plane
        assert abs(up[2]) > 0.99                                               # each stands on a tier ...
        assert -up[3] == pytest.approx(0.55 if centroid[0] < 0.9 else 0.825, abs=0.01)   # ... its own
    one = PerceptionPipeline(PipelineConfig.from_dict(crop), backend="auto").run(pts)
    assert len(one.planes) == 1
    assert not any(1.05 < x < 1.12 and -0.2 < y < -0.13 for x, y, _ in one.centroids())   # the riser holds it
    assert max(len(c) for c in one.full_clusters) > 20_000


def test_median_of_a_histogram_is_numpys():
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 10, 11, 1000):
        values = rng.integers(0, 40, n)
        assert _median_of_histogram(np.bincount(values)) == np.median(values)


@pytest.mark.parametrize("points_per_voxel, expected", [(2, 2), (4, 2), (6, 3), (9, 3)])
def test_the_voxel_minimum_follows_the_density(points_per_voxel, expected):
    pipe = PerceptionPipeline(PipelineConfig(), backend="auto")
    counts = np.concatenate([np.full(900, points_per_voxel), np.ones(300, dtype=int)])   # surfaces + lone noise
    assert pipe.voxel_minimum(counts) == expected
    fixed = PerceptionPipeline(PipelineConfig.from_dict({"voxel_grid": {"density_adaptive": False}}))
    assert fixed.voxel_minimum(counts) == 3
