"""Training data: feature_capture in-process (tiny captures), the training-set file, train_svm round trip."""
import dataclasses
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from pr2_perception.perception.model_file import ModelFileError, load_model
from pr2_perception.perception.config import ConfigError, PipelineConfig
from pr2_perception.perception.features import FeatureConfig, extract_features
from pr2_perception.head_camera import TRAINING_POSITION
from pr2_perception.sim.training_source import InProcessSource
from pr2_perception.sim.world import Simulator
from pr2_perception.cli import feature_capture, train_svm
from pr2_perception.manipulation.pick_list import PickListError
from pr2_perception.perception.classifier import DEFAULT_KERNEL
from pr2_perception.sim.models import ModelError
from pr2_perception.training.capture import (CaptureSettings, attempt_seed, capture_training_set, partial_view,
                                             read_model_names)
from pr2_perception.training.samples import SampleExtractor, training_pipeline_config
from pr2_perception.training.training_set import TrainingSet, TrainingSetError

REPO = Path(__file__).resolve().parents[2]
PIPELINE = PipelineConfig.from_yaml(REPO / "config" / "perception.yaml")
MODELS = ("soap", "glue")
SETTINGS = CaptureSettings(models=MODELS, captures=3, seed=5, pipeline_config=PIPELINE)


@pytest.fixture(scope="module")
def tiny_set():
    """2 objects x 3 captures, in this process."""
    return capture_training_set(SETTINGS, jobs=1, progress=False)


# --- capture ---

def test_tiny_capture(tiny_set):
    assert len(tiny_set) == 6
    assert tiny_set.labels.tolist() == ["soap"] * 3 + ["glue"] * 3
    assert tiny_set.features.shape == (6, SETTINGS.feature_config.n_features)
    assert np.isfinite(tiny_set.features).all()
    assert tiny_set.model_counts.tolist() == [3, 3] and tiny_set.failed_captures.tolist() == [0, 0]
    assert tiny_set.settings["source"] == "in-process" and tiny_set.settings["captures_per_object"] == 3
    assert tiny_set.settings["camera"]["width"] == 640 and tiny_set.settings["camera"]["noise"] is True
    # the stored clusters are exactly what the features were computed from
    backend = tiny_set.settings["backend"]
    for cluster, row in zip(tiny_set.clusters, tiny_set.features):
        assert cluster.dtype == np.float32 and cluster.shape[1] == 4 and len(cluster) >= 30
        np.testing.assert_array_equal(extract_features(cluster, tiny_set.feature_config, backend), row)


def test_same_seed_same_set_and_jobs_do_not_matter(tiny_set):
    again = capture_training_set(SETTINGS, jobs=1, progress=False)
    np.testing.assert_array_equal(again.features, tiny_set.features)
    parallel = capture_training_set(SETTINGS, jobs=2, progress=False)
    np.testing.assert_array_equal(parallel.features, tiny_set.features)
    np.testing.assert_array_equal(parallel.labels, tiny_set.labels)
    assert all(np.array_equal(a, b) for a, b in zip(parallel.clusters, tiny_set.clusters))
    other = capture_training_set(dataclasses.replace(SETTINGS, seed=6), jobs=1, progress=False)
    assert not np.array_equal(other.features, tiny_set.features)


def test_partial_views_hide_the_bottom_or_one_side():
    """A partial view keeps the points on one side of a cut: the top (an object in front hides the bottom) or one
    side, keeping 40-85% of the points; None when fewer than min_points would be left."""
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(10), np.arange(10), np.arange(10), indexing="ij"), -1).reshape(-1, 3)
    cluster = np.hstack([grid * 0.01, np.zeros((1000, 1))]).astype(np.float32)
    kinds = set()
    for _ in range(40):
        view = partial_view(cluster, rng)
        assert 0.3 * len(cluster) <= len(view) <= 0.9 * len(cluster)
        rows = {tuple(r) for r in view.tolist()}
        assert rows <= {tuple(r) for r in cluster.tolist()}          # points kept as they were, none added
        hidden = cluster[[tuple(r) not in rows for r in cluster.tolist()]]
        if view[:, 2].min() > hidden[:, 2].max():
            kinds.add("bottom hidden")
        else:
            kinds.add("side hidden")
    assert kinds == {"bottom hidden", "side hidden"}
    assert partial_view(cluster[:10], rng, min_points=10) is None


def test_partial_views_are_flagged_and_a_share_of_the_captures():
    settings = dataclasses.replace(SETTINGS, captures=10, partial_fraction=0.5, models=("soap",))
    captured = capture_training_set(settings, jobs=1, progress=False)
    assert 2 <= captured.partial.sum() <= 8                     # 50%, of 10 draws
    full = capture_training_set(dataclasses.replace(settings, partial_fraction=0.0), jobs=1, progress=False)
    assert not full.partial.any()
    # a partly hidden view has fewer points than the full view of the same capture would
    sizes = np.array([len(c) for c in captured.clusters])
    assert np.median(sizes[captured.partial]) < np.median(sizes[~captured.partial])


def test_attempt_seeds_depend_on_model_capture_and_attempt_only():
    draw = lambda *key: np.random.default_rng(attempt_seed(*key)).uniform(size=3).tolist()  # noqa: E731
    assert draw(0, "soap", 1, 0) == draw(0, "soap", 1, 0)
    assert len({tuple(draw(*k)) for k in [(0, "soap", 1, 0), (1, "soap", 1, 0), (0, "glue", 1, 0),
                                          (0, "soap", 2, 0), (0, "soap", 1, 1)]}) == 5


def test_training_cluster_is_the_object_never_the_robot():
    """The training filters keep the floating model and cut the robot base the camera also sees (ground truth is
    read here, in the test, only)."""
    extractor = SampleExtractor(PIPELINE, FeatureConfig())
    with Simulator(floor=False, seed=1) as sim:
        for model in ("glue", "snacks"):
            body = sim.spawn_model(model)
            frame = sim.capture_sample()
            assert (frame.body == sim.robot.body).sum() > 1000  # the robot base is in view
            result = extractor.pipeline.run(frame.points)
            assert result.plane is None and result.clusters  # nothing is taken for a table
            truth = frame.body[result.cluster_sources[0]]
            assert (truth == body).mean() > 0.95
            cluster, why = extractor.cluster(frame.points)
            assert why is None and np.array_equal(cluster, result.clusters[0])


def test_training_pipeline_config_keeps_the_run_time_stages():
    config = training_pipeline_config(PIPELINE)
    for section in ("voxel_grid", "outlier_removal", "clustering", "backend", "filter_order"):
        assert getattr(config, section) == getattr(PIPELINE, section)
    assert config.plane.min_inliers > config.max_input_points
    z = next(limit for limit in config.passthrough if limit.axis == "z")
    assert 0.31 < z.min_m < TRAINING_POSITION[2] - 0.16 and z.max_m > TRAINING_POSITION[2] + 0.16
    no_passthrough = dataclasses.replace(PIPELINE, filter_order=("voxel_grid",))
    assert training_pipeline_config(no_passthrough).filter_order == ("passthrough", "voxel_grid")


class FlakySource:
    """In-process source whose attempts of each capture are: an empty cloud, then `invalid - 1` clouds moved
    out of the training region (a model out of view), then real clouds; with always_empty, only empty clouds."""

    name = "flaky"

    def __init__(self, invalid=2, always_empty=False):
        self.inner = InProcessSource()
        self.invalid, self.always_empty, self.calls = invalid, always_empty, 0

    def check_models(self, models):
        self.inner.check_models(models)

    def capture(self, model, rng):
        self.calls += 1
        attempt = (self.calls - 1) % (self.invalid + 1)
        if self.always_empty or attempt == 0:
            return np.empty((0, 4), dtype=np.float32)
        points = self.inner.capture(model, rng)
        if attempt < self.invalid:
            points[:, 0] += 5.0
        return points

    def end_model(self):
        self.inner.end_model()

    def close(self):
        self.inner.close()


def test_invalid_samples_are_retried_and_counted():
    settings = dataclasses.replace(SETTINGS, captures=2, max_tries=5)
    source = FlakySource(invalid=2)
    try:
        result = capture_training_set(settings, source=source, progress=False)
    finally:
        source.close()
    assert result.model_counts.tolist() == [2, 2]
    assert result.invalid_counts.tolist() == [4, 4]  # 2 invalid attempts per capture
    assert result.failed_captures.tolist() == [0, 0]
    assert source.calls == 12


def test_a_capture_that_stays_invalid_is_given_up_and_counted():
    settings = dataclasses.replace(SETTINGS, models=("soap",), captures=2, max_tries=3)
    source, logged = FlakySource(always_empty=True), []
    try:
        result = capture_training_set(settings, source=source, progress=False, log=logged.append)
    finally:
        source.close()
    assert len(result) == 0 and result.model_counts.tolist() == [0]
    assert result.invalid_counts.tolist() == [6] and result.failed_captures.tolist() == [2]
    assert len(logged) == 2 and "no valid sample in 3 tries (empty cloud)" in logged[0]


def test_unknown_model_is_refused_before_capturing():
    with pytest.raises(ModelError, match="unknown model 'no_such_thing'"):
        capture_training_set(dataclasses.replace(SETTINGS, models=("no_such_thing",)), progress=False)


# --- the training-set file ---

def test_save_load_round_trip_without_pickle(tiny_set, tmp_path):
    path = tiny_set.save(tmp_path / "sets" / "training_set.npz")
    with np.load(path, allow_pickle=False) as npz:  # every array loads without pickle: no object arrays
        arrays = {name: npz[name] for name in npz.files}
    assert all(a.dtype != object for a in arrays.values())
    assert arrays["features"].dtype == np.float64 and arrays["labels"].dtype.kind == "U"
    loaded = TrainingSet.load(path)
    np.testing.assert_array_equal(loaded.features, tiny_set.features)
    np.testing.assert_array_equal(loaded.labels, tiny_set.labels)
    assert loaded.feature_config == tiny_set.feature_config and loaded.models == list(MODELS)
    assert loaded.settings == tiny_set.settings and loaded.seed == 5
    assert all(np.array_equal(a, b) for a, b in zip(loaded.clusters, tiny_set.clusters))
    np.testing.assert_array_equal(loaded.partial, tiny_set.partial)
    assert sorted(p.name for p in path.parent.iterdir()) == ["training_set.npz"]  # no temp file left


def test_version_1_files_load_as_full_views(tiny_set, tmp_path):
    arrays = tiny_set.arrays()
    del arrays["partial"]
    arrays["format_version"] = np.array(1, dtype=np.int64)
    np.savez(tmp_path / "v1.npz", **arrays)
    loaded = TrainingSet.load(tmp_path / "v1.npz")
    assert loaded.partial.tolist() == [False] * len(tiny_set)
    np.savez(tmp_path / "v3.npz", **dict(tiny_set.arrays(), format_version=np.array(3, dtype=np.int64)))
    with pytest.raises(TrainingSetError, match="version 3, expected"):
        TrainingSet.load(tmp_path / "v3.npz")
    np.savez(tmp_path / "short.npz", **dict(tiny_set.arrays(), partial=np.zeros(2, dtype=bool)))
    with pytest.raises(TrainingSetError, match="2 partial-view flags for 6 labels"):
        TrainingSet.load(tmp_path / "short.npz")


def test_interrupted_write_leaves_the_old_file_and_no_partial_one(tiny_set, tmp_path, monkeypatch):
    path = tmp_path / "training_set.npz"
    tiny_set.save(path)
    before = path.read_bytes()

    def broken_savez(f, **arrays):
        f.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt("interrupted mid-write")

    monkeypatch.setattr(np, "savez_compressed", broken_savez)
    with pytest.raises(KeyboardInterrupt):
        tiny_set.save(path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["training_set.npz"]
    with pytest.raises(KeyboardInterrupt):
        tiny_set.save(tmp_path / "new.npz")
    assert not (tmp_path / "new.npz").exists()


def test_load_refuses_pickles_and_inconsistent_files(tiny_set, tmp_path):
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, **dict(tiny_set.arrays(), labels=np.array(list(tiny_set.labels), dtype=object)))
    with pytest.raises(TrainingSetError, match="cannot read training set"):
        TrainingSet.load(pickled)
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, **dict(tiny_set.arrays(), features=tiny_set.features[:, :10]))
    with pytest.raises(TrainingSetError, match="do not fit"):
        TrainingSet.load(wrong)
    with zipfile.ZipFile(tmp_path / "other.npz", "w") as z:
        z.writestr("x.npy", b"")
    with pytest.raises(TrainingSetError):
        TrainingSet.load(tmp_path / "other.npz")
    with pytest.raises(TrainingSetError, match="cannot read"):
        TrainingSet.load(tmp_path / "missing.npz")


def test_features_recomputed_from_stored_clusters(tiny_set):
    other = FeatureConfig(color_bins=8, normal_bins=4, include_shape=False)
    recomputed = tiny_set.with_feature_config(other)
    assert recomputed.features.shape == (6, other.n_features) and recomputed.feature_config == other
    assert recomputed.with_feature_config(tiny_set.feature_config).features.tolist() == tiny_set.features.tolist()
    with pytest.raises(TrainingSetError, match="stores no clusters"):
        dataclasses.replace(tiny_set, clusters=None).with_feature_config(other)


def test_model_names_from_names_and_pick_lists(tmp_path):
    names = read_model_names([str(REPO / "config" / "pick_list_3.yaml")])
    assert names == ["sticky_notes", "book", "snacks", "biscuits", "eraser", "soap2", "soap", "glue"]
    assert read_model_names(["soap", str(REPO / "config" / "pick_list_1.yaml"), "glue,book"]) == [
        "soap", "biscuits", "soap2", "glue", "book"]
    bad = tmp_path / "bad.yaml"
    bad.write_text("object_list: [{group: red}]\n")
    with pytest.raises(PickListError, match=r"object_list\[0\]\.name is required"):
        read_model_names([str(bad)])
    features = tmp_path / "features.yaml"
    features.write_text("features: {color_bins: 64, include_shape: false}\n")
    assert FeatureConfig.from_yaml(features) == FeatureConfig(color_bins=64)
    features.write_text("colour_bins: 64\n")
    with pytest.raises(ConfigError, match="colour_bins"):
        FeatureConfig.from_yaml(features)


# --- command line: capture -> train -> load -> predict ---

def test_capture_and_train_round_trip(tmp_path, capsys):
    training_set = tmp_path / "ts.npz"
    assert feature_capture.main(["--in-process", "--models", *MODELS, "--captures", "3", "--seed", "5",
                                  "--out", str(training_set), "--no-progress"]) == 0
    assert "6 samples of 2 models" in capsys.readouterr().out
    model = tmp_path / "out" / "model.npz"
    assert train_svm.main(["--training-set", str(training_set), "--out", str(model), "--folds", "3"]) == 0
    report = capsys.readouterr().out
    for row in ("Features in Training Set         | 6", "Invalid Features in Training Set | 0", "Scores",
                "Accuracy", "Accuracy Score", "Held-out Full Views", "Held-out Partial Views"):
        assert row in report
    assert sorted(p.name for p in model.parent.iterdir()) == [
        "model.json", "model.npz", "model_confusion.png", "model_confusion_normalised.png"]
    assert (model.parent / "model_confusion.png").read_bytes().startswith(b"\x89PNG")

    data = TrainingSet.load(training_set)
    classifier = load_model(model, expected_feature_config=data.feature_config)
    assert classifier.hyper_parameters["kernel"] == DEFAULT_KERNEL
    assert classifier.predict(data.features).tolist() == data.labels.tolist()
    # a model trained with other features is refused where these are expected
    with pytest.raises(ModelFileError, match="trained with other features: include_shape"):
        load_model(model, expected_feature_config=dataclasses.replace(data.feature_config,
                                                                                 include_shape=False))


def test_train_with_other_features_and_search(tiny_set, tmp_path, capsys):
    path = tiny_set.save(tmp_path / "ts.npz")
    model = tmp_path / "m.npz"
    assert train_svm.main(["--training-set", str(path), "--out", str(model), "--folds", "3", "--no-plots",
                              "--color-bins", "16", "--no-shape"]) == 0
    loaded = load_model(model)
    assert loaded.feature_config == dataclasses.replace(tiny_set.feature_config, color_bins=16, include_shape=False)
    capsys.readouterr()
    assert train_svm.main(["--training-set", str(path), "--out", str(model), "--folds", "3", "--no-plots",
                              "--search", "--search-kernels", "linear,rbf", "--search-C", "1,10",
                              "--search-gamma", "scale", "--search-color-bins", "16,32",
                              "--search-normal-bins", "32", "--search-shape", "on"]) == 0
    out = capsys.readouterr().out
    assert "rank" in out and "best: kernel" in out
    assert load_model(model).features_.normal_bins == 32


def test_held_out_view_accuracy_counts_each_kind_of_view():
    accuracy = train_svm.held_out_view_accuracy(["a", "a", "b", "b", "b"], ["a", "b", "b", "a", "b"],
                                                [False, True, False, True, True])
    assert accuracy == {"full": (2, 2), "partial": (1, 3)}
    assert train_svm.held_out_view_accuracy(["a"], ["a"], [False])["partial"] == (0, 0)


def test_command_line_errors(tmp_path, capsys):
    assert train_svm.main(["--training-set", str(tmp_path / "none.npz")]) == 2
    assert "cannot read training set" in capsys.readouterr().err
    assert feature_capture.main(["--jobs", "2", "--out", str(tmp_path / "x.npz")]) == 2
    assert "--jobs N > 1 needs --in-process" in capsys.readouterr().err
    assert feature_capture.main(["--in-process", "--models", "nope", "--out", str(tmp_path / "x.npz"),
                                  "--no-progress"]) == 2
    assert "unknown model 'nope'" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()


@pytest.mark.parametrize("script", ["feature_capture.py", "train_svm.py", "tune_pipeline.py"])
def test_scripts_help(script):
    env = dict(os.environ, PYTHONPATH=str(REPO / "src"))
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / script), "--help"], env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "usage:" in proc.stdout and "--out" in proc.stdout
    assert os.access(REPO / "scripts" / script, os.X_OK)
