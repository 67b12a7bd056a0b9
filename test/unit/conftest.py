"""Shared fixtures for the pr2_perception unit tests.

Expensive things (rendered frames, pipeline runs) are session-scoped and cached, so the whole suite renders each
frame once and runs each (config, backend, frame) combination once.
"""
import os

# Open3D/PCL parallel loops are only repeatable single-threaded; must be set before either library is imported.
os.environ.setdefault("OMP_NUM_THREADS", "1")

from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pr2_perception.evaluation.clusters import score_clusters  # noqa: E402
from pr2_perception.perception.backends import BackendUnavailable, get_backend  # noqa: E402
from pr2_perception.perception.classifier import ObjectClassifier  # noqa: E402
from pr2_perception.perception.features import FeatureConfig, FeatureExtractor  # noqa: E402
from pr2_perception.perception.config import PipelineConfig  # noqa: E402
from pr2_perception.perception.pipeline import PerceptionPipeline  # noqa: E402
from pr2_perception.sim.synthetic import Box, Cylinder, render_tabletop  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = REPO / "config" / "perception.yaml"
SEED_CONFIG = REPO / "config" / "perception_seed.yaml"

BACKEND_NAMES = ("pcl", "open3d")
DEFAULT_SEED = 0


def boxes_and_cylinders():
    """Second layout: 3 boxes + 2 cylinders, at least 10 cm apart, all inside the table top and passthrough."""
    return [
        Box("box_a", 0.45, -0.25, (0.08, 0.10, 0.12), 0.3, (200, 40, 40), (250, 250, 250)),
        Box("box_b", 0.72, -0.12, (0.12, 0.07, 0.06), -0.5, (40, 90, 200), (250, 250, 250)),
        Box("box_c", 0.47, 0.27, (0.06, 0.06, 0.18), 0.0, (30, 140, 60), (240, 210, 40)),
        Cylinder("cyl_d", 0.73, 0.25, 0.035, 0.10, (250, 130, 20), (245, 245, 245)),
        Cylinder("cyl_e", 0.52, 0.02, 0.03, 0.15, (120, 40, 150), (245, 245, 245)),
    ]


# name -> render_tabletop kwargs. "default-s<k>": the default (RoboND scene 2) layout with noise seed k.
FRAME_SPECS = {
    "default-s0": dict(seed=0),
    "default-s1": dict(seed=1),
    "default-s2": dict(seed=2),
    "clean": dict(noise=False),
    "boxcyl-s7": dict(objects=boxes_and_cylinders(), seed=7),
}
_FRAMES = {}


def get_frame(name):
    """Session-cached synthetic frame by FRAME_SPECS name."""
    if name not in _FRAMES:
        _FRAMES[name] = render_tabletop(**FRAME_SPECS[name])
    return _FRAMES[name]


@pytest.fixture(scope="session")
def default_frame():
    """The default noisy frame (RoboND scene-2 layout, original noise model, seed 0)."""
    return get_frame(f"default-s{DEFAULT_SEED}")


@pytest.fixture(scope="session")
def clean_frame():
    """The default layout without sensor noise."""
    return get_frame("clean")


@pytest.fixture(scope="session")
def frame_by_name():
    return get_frame


@pytest.fixture(scope="session")
def default_config_path():
    return DEFAULT_CONFIG


@pytest.fixture(scope="session")
def seed_config_path():
    return SEED_CONFIG


@pytest.fixture(scope="session")
def default_config():
    return PipelineConfig.from_yaml(DEFAULT_CONFIG)


@pytest.fixture(scope="session")
def seed_config():
    return PipelineConfig.from_yaml(SEED_CONFIG)


def _load_backend(name):
    try:
        return get_backend(name)
    except BackendUnavailable as exc:
        hint = " (Debian 13 ships no python3-pcl)" if name == "pcl" else ""
        pytest.skip(f"backend {name!r} not importable here{hint}: {exc}")


@pytest.fixture(scope="session", params=BACKEND_NAMES)
def backend(request):
    """A Backend instance, once per backend; skips (does not fail) when its library is missing."""
    return _load_backend(request.param)


@pytest.fixture(scope="session")
def load_backend():
    """load_backend(name) -> Backend, or skip with the reason."""
    return _load_backend


# --- running the pipeline with ground-truth tracing ---

@dataclass
class TracedRun:
    result: object               # PipelineResult
    objects_source: np.ndarray   # (len(result.objects),) index into the input of each objects-stage point (or None)


def run_traced(config, backend, points):
    """Run the pipeline; objects_source is the input index of every objects-stage point."""
    result = PerceptionPipeline(config, backend=backend).run(points)
    return TracedRun(result, result.stage_sources.get("objects"))


_RUNS = {}


@pytest.fixture(scope="session")
def traced_run():
    """traced_run(config_path, backend, frame_name) -> TracedRun, cached for the session."""

    def run(config_path, backend, frame_name):
        key = (str(config_path), backend.name, frame_name)
        if key not in _RUNS:
            _RUNS[key] = run_traced(PipelineConfig.from_yaml(config_path), backend, get_frame(frame_name).points)
        return _RUNS[key]

    return run


# --- scoring clusters against ground truth ---

@pytest.fixture(scope="session")
def scorer():
    """scorer(result, frame) -> the evaluation's ClusterScore of each cluster, against frame.labels."""
    return lambda result, frame: score_clusters(result, frame.labels, len(frame.objects)).clusters


# --- classifier data shared by test_classifier and test_model_file ---

FRAMES = ("default-s0", "default-s1", "default-s2")
SUBSETS_PER_CLUSTER = 4
SMALL_CONFIG = FeatureConfig(color_bins=2, normal_bins=2)  # 12 features


@pytest.fixture(scope="module")
def tabletop_set(traced_run, default_config_path, frame_by_name):
    """(features (n, 198), labels): every pipeline cluster of FRAMES, labelled by its majority ground-truth object."""
    backend = get_backend("auto")
    rng = np.random.default_rng(0)
    clusters, labels = [], []
    for name in FRAMES:
        frame = frame_by_name(name)
        result = traced_run(default_config_path, backend, name).result
        for cluster, source in zip(result.clusters, result.cluster_sources):
            truth = np.bincount(frame.labels[source].clip(0)).argmax()
            assert truth >= 1, "a cluster of table/noise points"
            subsets = [cluster] + [cluster[rng.random(len(cluster)) < 0.85] for _ in range(SUBSETS_PER_CLUSTER)]
            clusters += subsets
            labels += [frame.objects[truth - 1].name] * len(subsets)
    extractor = FeatureExtractor(include_shape=True, backend=backend)
    return extractor.fit_transform(clusters), np.array(labels), extractor.config


@pytest.fixture(scope="module")
def trained(tabletop_set):
    X, y, config = tabletop_set
    return ObjectClassifier(config).fit(X, y)


def blobs(seed=0, n=12):
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.normal(centre, 0.4, size=(n, SMALL_CONFIG.n_features)) for centre in (0.0, 1.0, 2.0)])
    return X, np.repeat(["soap", "glue", "book"], n)
