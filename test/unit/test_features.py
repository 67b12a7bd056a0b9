"""pr2_perception.perception.features: histograms against hand-computed bins, backend normals against geometry and
each other, order/rotation invariance, FeatureConfig round trips, and FeatureExtractor's scikit-learn contract.

Backend tests run once per backend (conftest's `backend` fixture) and skip python-pcl where it is missing.
"""
import json
import pickle

import numpy as np
import pytest
from scipy.spatial import cKDTree
from sklearn.base import clone
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC
from sklearn.utils import estimator_checks

from pr2_perception.perception.cloud import make_points
from pr2_perception.head_camera import HEAD_CAMERA_XYZ
from pr2_perception.perception.config import ConfigError
from pr2_perception.perception.features import (
    SHAPE_FEATURES, FeatureConfig, FeatureExtractor, compute_color_histograms,
    compute_normal_histograms, compute_shape_features, extract_features, extract_features_of_clusters,
    feature_names, get_normals,
)
from pr2_perception.perception.normals import estimate_normals
from pr2_perception.perception.pipeline import PerceptionPipeline
from pr2_perception.sim.synthetic import Box, render_tabletop

VIEWPOINT = np.array(HEAD_CAMERA_XYZ)


def _hist(n_bins, counts):
    """A histogram vector of n_bins with {bin: count}."""
    h = np.zeros(n_bins)
    for b, c in counts.items():
        h[b] = c
    return h


def _plane(n=900, z=0.61, seed=0):
    """Points of the plane z = const, x/y jittered off any grid (a grid would put neighbours exactly on the search
    radius, where the libraries' <= / < and float32 / float64 distances legitimately differ)."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([0.45, -0.15], [0.75, 0.15], size=(n, 2))
    return np.column_stack([xy, np.full(n, z)]).astype(np.float32)


def _sphere(n=2000, radius=0.1, centre=(0.6, 0.0, 0.8)):
    """Fibonacci-sphere points (about 8 mm apart) and their outward unit normals."""
    i = np.arange(n) + 0.5
    polar, azimuth = np.arccos(1 - 2 * i / n), np.pi * (1 + 5 ** 0.5) * i
    outward = np.column_stack([np.cos(azimuth) * np.sin(polar), np.sin(azimuth) * np.sin(polar), np.cos(polar)])
    return (np.asarray(centre) + radius * outward).astype(np.float32), outward


@pytest.fixture(scope="module")
def pipeline_clusters(traced_run, default_config_path, backend):
    """The downsampled clusters (what the features are meant for) of the default noisy frame, per backend."""
    return traced_run(default_config_path, backend, "default-s0").result.clusters


@pytest.fixture(scope="module")
def big_cluster(default_config):
    """A 2,000-point pipeline cluster (one large box seen by the head camera) for the timing and agreement tests."""
    frame = render_tabletop(objects=[Box("big", 0.6, 0.0, (0.25, 0.35, 0.3), 0.4)], seed=0)
    result = PerceptionPipeline(default_config).run(frame.points)
    assert result.ok and len(result.clusters[0]) >= 2000
    return result.clusters[0][:2000]


# --- colour histograms ---

PURE = {"red": (255, 0, 0), "green": (0, 255, 0), "blue": (0, 0, 255), "grey": (128, 128, 128)}


def test_hsv_histograms_of_pure_colours_by_hand():
    pts = make_points(np.zeros((4, 3)), np.array(list(PURE.values()), dtype=np.uint8))
    # HSV*255, 32 bins of width 8: red H 0 S 255 V 255; green H 85; blue H 170; grey H 0 S 0 V 128 (= 16 * 8)
    h = _hist(32, {0: 2, 85 // 8: 1, 170 // 8: 1})
    s = _hist(32, {31: 3, 0: 1})
    v = _hist(32, {31: 3, 16: 1})
    np.testing.assert_array_equal(compute_color_histograms(pts, using_hsv=True), np.concatenate([h, s, v]) / 12)


def test_rgb_histograms_by_hand():
    pts = make_points(np.zeros((4, 3)), np.array(list(PURE.values()), dtype=np.uint8))
    r = _hist(32, {31: 1, 0: 2, 16: 1})
    g = _hist(32, {31: 1, 0: 2, 16: 1})
    b = _hist(32, {31: 1, 0: 2, 16: 1})
    np.testing.assert_array_equal(compute_color_histograms(pts, using_hsv=False), np.concatenate([r, g, b]) / 12)
    # 4 bins of width 64: 128 is the left edge of bin 2, 255 in bin 3
    np.testing.assert_array_equal(compute_color_histograms(pts, using_hsv=False, bins=4),
                                  np.tile([2, 0, 1, 1], 3) / 12)


def test_values_on_a_bin_edge_land_in_the_upper_bin():
    # V*255 of grey 8k is 8k up to float rounding (k/255*255 can come out a hair below): always bin k
    levels = np.arange(32) * 8
    pts = make_points(np.zeros((32, 3)), np.repeat(levels[:, None], 3, axis=1).astype(np.uint8))
    v = compute_color_histograms(pts, using_hsv=True)[64:]
    np.testing.assert_array_equal(v, np.ones(32) / 96)


def test_colour_histograms_equal_np_histogram_on_random_colours():
    from pr2_perception.perception.cloud import rgb_to_hsv
    rng = np.random.default_rng(3)
    rgb = rng.integers(0, 256, size=(5000, 3), dtype=np.uint8)
    # rounded first: S*255 of (170, 90, 114) is exactly 120 = 15 * 8 but computes as 119.99999999999999, which raw
    # np.histogram puts in bin 14; the features put it in bin 15, where exact arithmetic does
    hsv = np.round(rgb_to_hsv(rgb) * 255, 9)
    expected = np.concatenate([np.histogram(hsv[:, c], bins=32, range=(0, 256))[0] for c in range(3)])
    np.testing.assert_allclose(compute_color_histograms(make_points(np.zeros((5000, 3)), rgb)),
                               expected / expected.sum(), rtol=0, atol=1e-15)


def test_unknown_colours_are_ignored_and_none_gives_zeros():
    pts = make_points(np.zeros((4, 3)), np.array(list(PURE.values()), dtype=np.uint8))
    with_nan = np.vstack([pts, make_points(np.zeros((3, 3)))])  # rgb NaN: colour unknown
    np.testing.assert_array_equal(compute_color_histograms(with_nan), compute_color_histograms(pts))
    for colourless in (make_points(np.zeros((5, 3))), np.zeros((5, 3), np.float32), np.empty((0, 4), np.float32)):
        hist = compute_color_histograms(colourless)
        assert hist.shape == (96,) and not hist.any() and np.isfinite(hist).all()


# --- normal histograms ---

def test_normal_histograms_by_hand():
    normals = np.array([[0, 0, 1], [1, 0, 0], [0, -1, 0], [0.6, 0.8, 0], [np.nan, np.nan, np.nan],
                        [-1e-9, 1e-9, -1e-9]])  # float noise around 0 counts as 0 (the edge of bin 2)
    # 4 bins over (-1, 1): edges -1, -0.5, 0, 0.5, 1; the right edge 1 belongs to the last bin
    x = _hist(4, {2: 3, 3: 2})
    y = _hist(4, {2: 3, 0: 1, 3: 1})
    z = _hist(4, {3: 1, 2: 4})
    np.testing.assert_allclose(compute_normal_histograms(normals, bins=4), np.concatenate([x, y, z]) / 15)
    assert compute_normal_histograms(normals, bins=32).shape == (96,)


def test_no_valid_normals_gives_zeros():
    for normals in (np.full((3, 3), np.nan), np.empty((0, 3))):
        hist = compute_normal_histograms(normals)
        assert hist.shape == (96,) and not hist.any()


# --- normals ---

def test_plane_normals_face_up_towards_the_camera():
    normals = estimate_normals(_plane(), 0.03, 0, HEAD_CAMERA_XYZ)
    assert normals.dtype == np.float32 and normals.shape == (900, 3)
    np.testing.assert_allclose(normals, np.tile([0, 0, 1], (900, 1)), atol=1e-5)
    below = estimate_normals(_plane(), 0.03, 0, (0.6, 0.0, 0.0))  # a viewpoint under the table
    np.testing.assert_allclose(below, np.tile([0, 0, -1], (900, 1)), atol=1e-5)


def test_sphere_normals_point_outwards_on_the_camera_side():
    pts, outward = _sphere()
    normals = estimate_normals(pts, 0.03, 0, HEAD_CAMERA_XYZ).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-5)
    to_camera = VIEWPOINT - pts
    assert (np.einsum("ij,ij->i", normals, to_camera) >= 0).all()
    facing = np.einsum("ij,ij->i", outward, to_camera / np.linalg.norm(to_camera, axis=1, keepdims=True)) > 0.2
    assert facing.sum() > 500
    cos = np.einsum("ij,ij->i", normals[facing], outward[facing])
    assert cos.min() > 0.995  # a 3 cm neighbourhood of a 10 cm sphere: within ~5 degrees of the true normal


def test_few_neighbours_give_nan_and_knn_mode():
    pts = np.vstack([_plane(), [[3, 3, 3], [3.001, 3, 3], [5, 5, 5]]]).astype(np.float32)
    normals = estimate_normals(pts, 0.03, 0, HEAD_CAMERA_XYZ)
    assert np.isnan(normals[-3:]).all() and np.isfinite(normals[:-3]).all()
    knn = estimate_normals(_plane(), 0, 20, HEAD_CAMERA_XYZ)
    np.testing.assert_allclose(knn, np.tile([0, 0, 1], (900, 1)), atol=1e-5)
    assert estimate_normals(np.empty((0, 4), np.float32), 0.03, 0, HEAD_CAMERA_XYZ).shape == (0, 3)
    for radius, k in ((0.03, 20), (0, 0), (None, None)):
        with pytest.raises(ValueError, match="exactly one"):
            estimate_normals(_plane(), radius, k, HEAD_CAMERA_XYZ)


def test_degenerate_neighbourhoods_still_give_unit_normals():
    """Collinear neighbours (the two smallest eigenvalues equal: the closed form has no direction to give) and
    exact grid points (integer moments) get a unit normal perpendicular to what the points span."""
    line = np.column_stack([0.6 + 0.005 * np.arange(10), np.zeros(10), np.full(10, 0.7)])
    normals = estimate_normals(line, 0.03, 0, HEAD_CAMERA_XYZ).astype(np.float64)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-6)
    np.testing.assert_allclose(normals[:, 0], 0, atol=1e-6)          # perpendicular to the line (x)
    grid = np.stack(np.meshgrid(np.arange(10) * 0.01, np.arange(10) * 0.01, [0.0], indexing="ij"), -1).reshape(-1, 3)
    np.testing.assert_allclose(estimate_normals(grid + [0.5, 0, 0.7], 0.025, 0, HEAD_CAMERA_XYZ),
                               np.tile([0, 0, 1], (100, 1)), atol=1e-6)


def test_groups_keep_neighbourhoods_apart_and_given_pairs_change_nothing():
    pts, _ = _sphere(800)
    plane = _plane(400)
    plane[:, 2] = pts[:, 2].min() - 0.01        # the plane touches the sphere's bottom: 1 cm, inside the radius
    both = np.vstack([pts, plane])
    groups = np.repeat([0, 1], [len(pts), len(plane)])
    apart = estimate_normals(both, 0.03, 0, HEAD_CAMERA_XYZ, groups)
    np.testing.assert_allclose(apart[:len(pts)], estimate_normals(pts, 0.03, 0, HEAD_CAMERA_XYZ), atol=1e-6)
    np.testing.assert_allclose(apart[len(pts):], estimate_normals(plane, 0.03, 0, HEAD_CAMERA_XYZ), atol=1e-6)
    mixed = estimate_normals(both, 0.03, 0, HEAD_CAMERA_XYZ)
    assert np.nanmax(np.abs(mixed - apart)) > 0.1   # without groups the sphere's bottom leans on the plane
    pairs = cKDTree(both.astype(np.float64)).query_pairs(0.03, output_type="ndarray")
    pairs = pairs[groups[pairs[:, 0]] == groups[pairs[:, 1]]]       # the caller's pairs: within a group
    np.testing.assert_allclose(estimate_normals(both, 0.03, 0, HEAD_CAMERA_XYZ, groups, pairs), apart, atol=1e-6)
    knn = estimate_normals(both, 0, 15, HEAD_CAMERA_XYZ, groups)
    np.testing.assert_allclose(knn[len(pts):], estimate_normals(plane, 0, 15, HEAD_CAMERA_XYZ), atol=1e-6)


def test_get_normals_is_estimate_normals():
    pts, _ = _sphere(500)
    np.testing.assert_array_equal(get_normals(pts, "open3d", 0.03), estimate_normals(pts, 0.03, 0, HEAD_CAMERA_XYZ))


def _pcl_normals(pcl, cloud, radius, k):
    estimation = pcl.PointCloud(np.ascontiguousarray(cloud[:, :3], dtype=np.float32)).make_NormalEstimation()
    estimation.set_RadiusSearch(radius) if radius else estimation.set_KSearch(k)
    return estimation.compute().to_array()[:, :3]


def _open3d_normals(o3d, cloud, radius, k):
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(cloud[:, :3], dtype=np.float64)))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamRadius(radius) if radius
                         else o3d.geometry.KDTreeSearchParamKNN(k))
    return np.asarray(pcd.normals)


@pytest.mark.parametrize("library", ["pcl", "open3d"])
def test_same_normals_as_the_libraries(library, big_cluster, pipeline_clusters):
    """PCL's NormalEstimation (and Open3D's estimate_normals) on the same clouds: the same normals up to sign, to
    float32 noise, and NaN exactly where PCL gives NaN (Open3D gives those points an arbitrary normal instead).
    The trained models' features were computed with python-pcl's normals: this is what keeps them valid."""
    lib = pytest.importorskip(library, reason=f"{library} is not installed here")
    clouds = {"sphere": _sphere()[0], "plane": _plane(), "box cluster": big_cluster}
    clouds.update({f"scene cluster {k}": c for k, c in enumerate(pipeline_clusters)})
    for name, cloud in clouds.items():
        for radius, k in ((0.03, 0), (0, 30)):
            ours = estimate_normals(cloud, radius, k, HEAD_CAMERA_XYZ).astype(np.float64)
            theirs = (_pcl_normals if library == "pcl" else _open3d_normals)(lib, cloud, radius, k)
            if library == "pcl":
                np.testing.assert_array_equal(np.isnan(ours), np.isnan(theirs), err_msg=name)
            valid = ~np.isnan(ours).any(axis=1)
            off = 1 - np.abs(np.einsum("ij,ij->i", ours[valid], theirs[valid]))
            if radius:
                assert off.max() < 1e-6, f"{name} radius {radius}: {off.max()}"
            else:   # a k-th and a (k+1)-th neighbour almost equally far swap places in float32 (PCL's distances)
                assert np.quantile(off, 0.99) < 1e-6 and off.max() < 1e-3, f"{name} k {k}: {off.max()}"


# --- shape ---

def _box_surface(size, step=0.01):
    """Points on all six faces of an axis-aligned box centred at the origin."""
    axes = [np.arange(-s / 2, s / 2 + 1e-9, step) for s in size]
    faces = []
    for k in range(3):
        i, j = [a for a in range(3) if a != k]
        u, v = np.meshgrid(axes[i], axes[j], indexing="ij")
        for side in (-size[k] / 2, size[k] / 2):
            face = np.empty((u.size, 3))
            face[:, i], face[:, j], face[:, k] = u.ravel(), v.ravel(), side
            faces.append(face)
    return np.vstack(faces)


def test_shape_features_of_a_rotated_box():
    box = _box_surface((0.3, 0.1, 0.2))
    rng = np.random.default_rng(4)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))  # a random rotation (or reflection: also irrelevant)
    moved = box @ q.T + [0.6, -0.1, 0.9]
    shape = compute_shape_features(moved)
    assert shape.shape == (len(SHAPE_FEATURES),)
    np.testing.assert_allclose(shape[:3], [0.3, 0.2, 0.1], atol=1e-9)
    np.testing.assert_allclose(shape[3:], np.sort(box.std(axis=0))[::-1], atol=1e-9)
    np.testing.assert_allclose(compute_shape_features(box), shape, atol=1e-9)


def test_shape_features_of_tiny_clouds_are_zero():
    assert not compute_shape_features(np.empty((0, 4))).any()
    assert not compute_shape_features(np.ones((1, 4))).any()


# --- one cluster's features ---

def test_extract_features_layout(backend, pipeline_clusters):
    cluster = pipeline_clusters[0]
    config = FeatureConfig(include_shape=True)
    features = extract_features(cluster, config, backend)
    assert features.dtype == np.float64 and features.shape == (config.n_features,) == (198,)
    np.testing.assert_array_equal(features[:96], compute_color_histograms(cluster))
    normals = estimate_normals(cluster, 0.03, 0, HEAD_CAMERA_XYZ)
    np.testing.assert_array_equal(features[96:192], compute_normal_histograms(normals))
    np.testing.assert_array_equal(features[192:], compute_shape_features(cluster))
    np.testing.assert_allclose([features[:96].sum(), features[96:192].sum()], [1, 1])
    assert extract_features(cluster, FeatureConfig(), backend).shape == (192,)
    names = feature_names(config)
    assert len(names) == 198 and names[0] == "h_00" and names[96] == "normal_x_00" and names[-1].startswith("shape_")


def test_extract_features_of_degenerate_clusters(backend):
    config = FeatureConfig(include_shape=True)
    for cluster in (np.empty((0, 4), np.float32), make_points([[0.6, 0, 0.8]], [[10, 20, 30]]),
                    np.full((3, 4), np.nan, np.float32)):
        features = extract_features(cluster, config, backend)
        assert features.shape == (198,) and np.isfinite(features).all()
    with_nan_row = np.vstack([_sphere(300)[0], [[np.nan, 0, 0]]])
    np.testing.assert_array_equal(extract_features(with_nan_row, config, backend),
                                  extract_features(with_nan_row[:-1], config, backend))
    with pytest.raises(ValueError, match="cluster"):
        extract_features(np.zeros((5, 7)), config, backend)


def test_features_of_many_clusters_are_each_ones_features(backend, pipeline_clusters):
    """One pass over a frame's clusters gives, row by row, what each cluster gives alone: no histogram bin or normal
    neighbourhood is shared between clusters, even two of them touching or a colourless one among them."""
    config = FeatureConfig(include_shape=True)
    clusters = list(pipeline_clusters) + [
        np.empty((0, 4), np.float32), pipeline_clusters[0][:, :3], make_points([[0.6, 0, 0.8]], [[10, 20, 30]]),
        pipeline_clusters[1] + np.array([0.01, 0, 0, 0], np.float32),    # overlapping cluster 1 in space
        np.vstack([pipeline_clusters[2], [[np.nan, 0, 0, 0]]]).astype(np.float32)]   # a row to drop
    many = extract_features_of_clusters(clusters, config, backend)
    assert many.shape == (len(clusters), 198)
    for row, cluster in zip(many, clusters):
        np.testing.assert_array_equal(row, extract_features(cluster, config, backend))
    assert not many[len(pipeline_clusters) + 1, :96].any()              # xyz only: no colour
    assert extract_features_of_clusters([], config, backend).shape == (0, 198)


def test_features_from_the_pipelines_pairs_are_those_of_its_own_search(default_frame, default_config, backend):
    config = FeatureConfig(include_shape=True)
    result = PerceptionPipeline(default_config, backend=backend).run(default_frame.points,
                                                                     pairs_within_m=config.normal_radius_m)
    given = extract_features_of_clusters(result.clusters, config, pairs=result.cluster_pairs)
    own = extract_features_of_clusters(result.clusters, config)
    np.testing.assert_allclose(given, own, rtol=0, atol=1e-12)


def test_features_do_not_depend_on_point_order(backend, pipeline_clusters):
    config = FeatureConfig(include_shape=True)
    rng = np.random.default_rng(5)
    for cluster in pipeline_clusters:
        shuffled = cluster[rng.permutation(len(cluster))]
        a, b = extract_features(cluster, config, backend), extract_features(shuffled, config, backend)
        np.testing.assert_allclose(b[:96], a[:96], rtol=0, atol=1e-12)      # colour: exact
        # normals: another KD-tree order changes them in the last float32 bits (below), which can move a component
        # sitting on a bin edge to the next bin: at most one point of a cluster per component, never more
        moved = np.abs(b[96:192] - a[96:192]).sum() * 3 * len(cluster) / 2   # points that changed bin
        assert moved <= 3 + 1e-9, moved
        np.testing.assert_allclose(b[192:], a[192:], rtol=0, atol=1e-9)      # shape
        na = estimate_normals(cluster, 0.03, 0, HEAD_CAMERA_XYZ)
        order = rng.permutation(len(cluster))
        nb = estimate_normals(cluster[order], 0.03, 0, HEAD_CAMERA_XYZ)
        np.testing.assert_allclose(nb, na[order], atol=1e-5)


# --- FeatureConfig ---

def test_feature_config_round_trip_and_errors():
    config = FeatureConfig(using_hsv=False, color_bins=16, normal_max_nn=25, normal_radius_m=0, include_shape=True,
                           viewpoint=[0, 0, 2])
    data = json.loads(json.dumps(config.to_dict()))
    assert FeatureConfig.from_dict(data) == config and FeatureConfig.from_dict(data, complete=True) == config
    assert config.viewpoint == (0.0, 0.0, 2.0) and config.n_features == 48 + 96 + 6
    assert FeatureConfig.from_dict({}) == FeatureConfig()
    with pytest.raises(ConfigError, match="normal_bins is required"):
        FeatureConfig.from_dict({k: v for k, v in data.items() if k != "normal_bins"}, complete=True)
    with pytest.raises(ConfigError, match="unknown key colour_bins"):
        FeatureConfig.from_dict(dict(data, colour_bins=8))
    bad = {"color_bins": 0, "normal_bins": 2.5, "using_hsv": "yes", "viewpoint": (1, 2), "normal_radius_m": -1,
           "normal_max_nn": True}
    for key, value in bad.items():
        with pytest.raises(ConfigError, match=key):
            FeatureConfig(**{key: value})
    with pytest.raises(ConfigError, match="exactly one"):
        FeatureConfig(normal_radius_m=0.03, normal_max_nn=30)
    with pytest.raises(ConfigError, match="exactly one"):
        FeatureConfig(normal_radius_m=0)
    with pytest.raises(AttributeError):
        config.color_bins = 8  # frozen: a model's config cannot drift after training


# --- FeatureExtractor (scikit-learn contract) ---

def test_extractor_params_clone_and_config():
    extractor = FeatureExtractor(color_bins=16, include_shape=True, backend="open3d")
    params = extractor.get_params()
    assert params["color_bins"] == 16 and params["backend"] == "open3d" and set(params) == {
        "using_hsv", "color_bins", "normal_bins", "normal_radius_m", "normal_max_nn", "viewpoint", "include_shape",
        "backend"}
    twin = clone(extractor)
    assert twin is not extractor and twin.get_params() == params
    assert twin.set_params(normal_bins=8) is twin and twin.config.normal_bins == 8 and extractor.normal_bins == 32
    assert FeatureExtractor.from_config(extractor.config, "open3d").get_params() == params
    with pytest.raises(ConfigError, match="color_bins"):
        FeatureExtractor(color_bins=0).fit([])
    # sklearn's individual checks that do not need a 2-D numeric X. The data-driven ones (check_estimator and the
    # check_transformer_* / check_fit2d_* family) feed 2-D float arrays, which are not a sequence of clouds here.
    name = type(extractor).__name__
    estimator_checks.check_parameters_default_constructible(name, extractor)  # takes an instance
    estimator_checks.check_no_attributes_set_in_init(name, extractor)
    estimator_checks.check_get_params_invariance(name, extractor)
    estimator_checks.check_set_params(name, extractor)


def test_extractor_transform(backend, pipeline_clusters):
    extractor = FeatureExtractor(include_shape=True, backend=backend.name)
    assert extractor.fit(pipeline_clusters) is extractor and extractor.n_features_out_ == 198
    X = extractor.transform(pipeline_clusters)
    assert X.dtype == np.float64 and X.shape == (len(pipeline_clusters), 198)
    np.testing.assert_array_equal(X[1], extract_features(pipeline_clusters[1], extractor.config, backend))
    np.testing.assert_array_equal(FeatureExtractor(include_shape=True, backend=backend.name)  # unfitted: stateless
                                  .transform(pipeline_clusters), X)
    np.testing.assert_array_equal(extractor.fit_transform(pipeline_clusters), X)
    assert extractor.transform([]).shape == (0, 198)
    names = extractor.get_feature_names_out()
    assert names.shape == (198,) and names[-1] == "shape_spread_minor_m"
    with pytest.raises(ValueError, match="sequence of clusters"):
        extractor.transform(pipeline_clusters[0])
    restored = pickle.loads(pickle.dumps(extractor))  # our own object, in-process: pickle is fine here
    np.testing.assert_array_equal(restored.transform(pipeline_clusters[:2]), X[:2])


def test_extractor_in_a_pipeline(backend, pipeline_clusters):
    labels = [f"object_{i}" for i in range(len(pipeline_clusters))]
    model = Pipeline([("features", FeatureExtractor(backend=backend.name)), ("scale", StandardScaler()),
                      ("svc", SVC(kernel="linear"))])
    assert list(model.fit(pipeline_clusters, labels).predict(pipeline_clusters)) == labels
