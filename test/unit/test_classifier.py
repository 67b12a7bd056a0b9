"""pr2_perception.classifier: training on real pipeline clusters, cross-validation, and the safe model files.

Training data: the default tabletop layout (5 objects of distinct colours) rendered with noise seeds 0, 1, 2, run
through the default pipeline; each cluster is labelled with its ground-truth object (fine in tests) and, to get
enough samples per class for 5-fold cross-validation, also contributes random 85 % subsets of its points.
Load failures are tested on a small model over Gaussian blobs (fast to refit).
"""
import hashlib
import io
import json
import os
import pickle

import numpy as np
import pytest

from pr2_perception.backends import get_backend
from pr2_perception.classifier import (
    FORMAT_VERSION, UNKNOWN_LABEL, ModelLoadError, ObjectClassifier, sidecar_path, training_set_sha256,
)
from pr2_perception.config import ConfigError
from pr2_perception.features import FeatureConfig, FeatureExtractor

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
    classifier = ObjectClassifier(config)
    classifier.cross_validate(X, y)
    return classifier.fit(X, y)


def _blobs(seed=0, n=12):
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.normal(centre, 0.4, size=(n, SMALL_CONFIG.n_features)) for centre in (0.0, 1.0, 2.0)])
    return X, np.repeat(["soap", "glue", "book"], n)


@pytest.fixture
def saved_small(tmp_path):
    X, y = _blobs()
    classifier = ObjectClassifier(SMALL_CONFIG, kernel="linear", C=0.5, class_weight="balanced").fit(X, y)
    path = tmp_path / "model.npz"
    classifier.save(path)
    return path, classifier, X


# --- training on pipeline clusters ---

def test_fit_predict_and_confidence(trained, tabletop_set):
    X, y, config = tabletop_set
    assert trained.feature_config == config and trained.feature_config.include_shape
    assert trained.classes_.tolist() == sorted({"biscuits", "soap", "book", "soap2", "glue"})
    assert (trained.predict(X) == y).mean() == 1.0  # distinct colours: separable
    labels, confidence = trained.predict_with_confidence(X)
    np.testing.assert_array_equal(labels, trained.predict(X))
    assert confidence.shape == (len(X),) and ((confidence > 0) & (confidence <= 1)).all()
    assert np.median(confidence) > 0.8
    unsure, _ = trained.predict_with_confidence(X[:5], min_confidence=1.01)
    assert unsure.tolist() == [UNKNOWN_LABEL] * 5
    assert trained.predict(X[0]).shape == (1,)  # one feature vector is one sample


def test_cross_validation_and_confusion(trained, tabletop_set):
    X, y, config = tabletop_set
    scores = ObjectClassifier(config).cross_validate(X, y, folds=5, seed=0)
    assert scores.shape == (5,) and ((scores >= 0) & (scores <= 1)).all() and scores.mean() >= 0.9
    np.testing.assert_array_equal(ObjectClassifier(config).cross_validate(X, y, folds=5, seed=0), scores)
    assert trained.cv_scores_["scores"] == scores.tolist()
    cm = trained.confusion_matrices(X, y)
    assert cm.labels == trained.classes_.tolist() and cm.counts.shape == (5, 5) and cm.counts.sum() == len(y)
    np.testing.assert_allclose(cm.normalised.sum(axis=1), 1)
    with pytest.raises(ValueError, match="samples per class"):
        ObjectClassifier(config).cross_validate(X, y, folds=len(y))


def test_save_load_gives_identical_predictions(trained, tabletop_set, tmp_path):
    X, y, config = tabletop_set
    path = tmp_path / "models" / "tabletop.npz"
    sidecar = trained.save(path)
    assert sorted(p.name for p in path.parent.iterdir()) == ["tabletop.json", "tabletop.npz"]  # no temp files left
    loaded = ObjectClassifier.load(path, expected_feature_config=config)
    np.testing.assert_array_equal(loaded.predict(X), trained.predict(X))
    np.testing.assert_array_equal(loaded.predict_proba(X), trained.predict_proba(X))
    assert loaded.feature_config == config and loaded.classes_.tolist() == trained.classes_.tolist()
    assert loaded.cv_scores_ == trained.cv_scores_ and loaded.hyper_parameters == trained.hyper_parameters
    on_disk = json.loads(sidecar_path(path).read_text())
    assert on_disk == json.loads(json.dumps(sidecar))
    assert on_disk["model_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert on_disk["training_set_sha256"] == training_set_sha256(X, y)
    assert on_disk["feature_config"] == config.to_dict() and on_disk["classes"] == trained.classes_.tolist()
    assert set(on_disk["versions"]) == {"python", "numpy", "scipy", "sklearn"}
    assert len(on_disk["cross_validation"]["scores"]) == 5
    loaded.save(tmp_path / "again.npz")  # a loaded model can be saved again
    ObjectClassifier.load(tmp_path / "again.npz")


def test_load_refuses_other_features(trained, tabletop_set, tmp_path):
    _, _, config = tabletop_set
    path = tmp_path / "model.npz"
    trained.save(path)
    other = FeatureConfig(**dict(config.to_dict(), normal_radius_m=0.02))
    with pytest.raises(ModelLoadError, match=r"normal_radius_m = 0\.03 in the model, 0\.02 expected"):
        ObjectClassifier.load(path, expected_feature_config=other)
    with pytest.raises(ModelLoadError, match="include_shape"):
        ObjectClassifier.load(path, expected_feature_config=dict(config.to_dict(), include_shape=False))


# --- fit / hyper-parameter validation ---

def test_training_set_and_hyper_parameter_checks():
    X, y = _blobs()
    with pytest.raises(ValueError, match="reserved"):
        ObjectClassifier(SMALL_CONFIG).fit(X, np.where(y == "soap", UNKNOWN_LABEL, y))
    with pytest.raises(ValueError, match=r"\(n, 12\)"):
        ObjectClassifier(SMALL_CONFIG).fit(X[:, :5], y)
    with pytest.raises(ValueError, match="2 classes"):
        ObjectClassifier(SMALL_CONFIG).fit(X, np.full(len(y), "soap"))
    with pytest.raises(ValueError, match="one label per"):
        ObjectClassifier(SMALL_CONFIG).fit(X, y[:-1])
    with pytest.raises(ValueError, match="NaN"):
        ObjectClassifier(SMALL_CONFIG).fit(np.where(X > 2.5, np.nan, X), y)
    with pytest.raises(ConfigError, match="kernel"):
        ObjectClassifier(kernel="cubic")
    with pytest.raises(ConfigError, match="random_state"):
        ObjectClassifier(random_state=None)
    with pytest.raises(ConfigError, match="JSON"):
        ObjectClassifier(class_weight={1: 2.0})
    with pytest.raises(Exception, match="not fitted"):
        ObjectClassifier(SMALL_CONFIG).predict(X)


def test_class_weight_dict_round_trips(tmp_path):
    X, y = _blobs()
    classifier = ObjectClassifier(SMALL_CONFIG, kernel="rbf", C=3, gamma=0.1, class_weight={"soap": 2.0}).fit(X, y)
    classifier.save(tmp_path / "m.npz")
    loaded = ObjectClassifier.load(tmp_path / "m.npz")
    assert loaded.hyper_parameters == classifier.hyper_parameters
    np.testing.assert_array_equal(loaded.predict_proba(X), classifier.predict_proba(X))


# --- refusing bad model files ---

def _arrays(path):
    with np.load(path, allow_pickle=False) as npz:
        return {name: npz[name] for name in npz.files}


def _rewrite(path, arrays, update_sidecar=True, **sidecar_changes):
    """Write `arrays` as the model and make the sidecar's SHA-256 match it (a consistent forgery), so the test
    reaches the check behind the hash."""
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    path.write_bytes(buffer.getvalue())
    sidecar = json.loads(sidecar_path(path).read_text())
    if update_sidecar:
        sidecar["model_sha256"] = hashlib.sha256(buffer.getvalue()).hexdigest()
    sidecar.update(sidecar_changes)
    sidecar_path(path).write_text(json.dumps(sidecar))


def test_small_model_loads(saved_small):
    path, classifier, X = saved_small
    loaded = ObjectClassifier.load(path, SMALL_CONFIG)
    np.testing.assert_array_equal(loaded.predict_proba(X), classifier.predict_proba(X))


def test_missing_and_corrupt_files(saved_small, tmp_path):
    path, _, _ = saved_small
    with pytest.raises(ModelLoadError, match="cannot read model file"):
        ObjectClassifier.load(tmp_path / "nothing.npz")
    text = sidecar_path(path).read_text()
    sidecar_path(path).unlink()
    with pytest.raises(ModelLoadError, match="cannot read model sidecar"):
        ObjectClassifier.load(path)
    sidecar_path(path).write_text(text[: len(text) // 2])
    with pytest.raises(ModelLoadError, match="not JSON"):
        ObjectClassifier.load(path)
    sidecar_path(path).write_text(json.dumps(dict(json.loads(text), comment="hello")))
    with pytest.raises(ModelLoadError, match="unexpected keys: comment"):
        ObjectClassifier.load(path)
    sidecar_path(path).write_text(json.dumps(dict(json.loads(text), format_version=FORMAT_VERSION + 1)))
    with pytest.raises(ModelLoadError, match="unknown model format version 2"):
        ObjectClassifier.load(path)
    sidecar_path(path).write_text(text)
    path.write_bytes(os.urandom(2000))
    with pytest.raises(ModelLoadError, match="SHA-256"):
        ObjectClassifier.load(path)


def test_flipped_byte_is_refused(saved_small):
    path, _, _ = saved_small
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ModelLoadError, match="SHA-256 differs"):
        ObjectClassifier.load(path)


def test_swapped_arrays_are_refused(saved_small):
    path, _, _ = saved_small
    arrays = _arrays(path)
    arrays["labels"] = arrays["labels"][::-1].copy()  # same bytes in a different order: the labels swap
    _rewrite(path, arrays)
    with pytest.raises(ModelLoadError, match="training set's SHA-256"):
        ObjectClassifier.load(path)


def test_unexpected_arrays_and_dtypes_are_refused(saved_small):
    path, _, _ = saved_small
    good = _arrays(path)
    cases = [
        (dict(good, extra=np.zeros(3)), "unexpected arrays: extra"),
        ({k: v for k, v in good.items() if k != "probe_features"}, "missing or unexpected arrays: probe_features"),
        (dict(good, features=good["features"].astype(np.float32)), "'features' must be 2-D float64"),
        (dict(good, labels=np.arange(len(good["labels"]))), "'labels' must be 1-D unicode"),
        (dict(good, format_version=np.array(FORMAT_VERSION + 1)), "unknown model format version"),
        (dict(good, meta_json=np.array("{")), "bad hyper-parameters or feature config"),
    ]
    for arrays, message in cases:
        _rewrite(path, arrays)
        with pytest.raises(ModelLoadError, match=message):
            ObjectClassifier.load(path)


def test_refit_that_does_not_reproduce_the_model_is_refused(saved_small):
    path, _, _ = saved_small
    sidecar = json.loads(sidecar_path(path).read_text())
    probes = sidecar["probes"]
    probes["probability"][0][0] += 1e-3  # as if another scikit-learn calibrated differently
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(ModelLoadError, match="does not reproduce the saved model.*sklearn"):
        ObjectClassifier.load(path)
    probes["probability"] = "garbage"
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(ModelLoadError, match="probes unreadable"):
        ObjectClassifier.load(path)


def test_sidecar_disagreeing_with_the_model_is_refused(saved_small):
    path, _, _ = saved_small
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["feature_config"]["color_bins"] = 3
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(ModelLoadError, match="sidecar's feature_config differs from the model's in color_bins"):
        ObjectClassifier.load(path)


class _MarkerBomb:
    """Unpickling this creates the marker file (pickle calls open(marker, 'w')): proof that code ran."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return open, (self.marker, "w")


def test_the_bomb_is_live(tmp_path):
    marker = tmp_path / "control-marker"
    pickle.loads(pickle.dumps(_MarkerBomb(marker))).close()
    assert marker.exists()  # so the tests below would notice if the loader ever unpickled


def test_npz_with_an_object_array_is_refused_without_unpickling(saved_small, tmp_path):
    path, _, _ = saved_small
    marker = tmp_path / "pwned"
    arrays = _arrays(path)
    arrays["labels"] = np.array([_MarkerBomb(marker)] * len(arrays["labels"]), dtype=object)
    _rewrite(path, arrays)
    with pytest.raises(ModelLoadError, match="unsafe"):
        ObjectClassifier.load(path)
    assert not marker.exists()


def test_raw_pickle_is_refused_without_unpickling(saved_small, tmp_path):
    path, classifier, _ = saved_small
    marker = tmp_path / "pwned"
    payload = pickle.dumps({"model": classifier.pipeline, "bomb": _MarkerBomb(marker)})
    path.write_bytes(payload)
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["model_sha256"] = hashlib.sha256(payload).hexdigest()
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(ModelLoadError, match="not an .npz model"):
        ObjectClassifier.load(path)
    assert not marker.exists()


def test_save_refuses_other_suffixes_and_unfitted(tmp_path):
    X, y = _blobs()
    with pytest.raises(ValueError, match=".npz"):
        ObjectClassifier(SMALL_CONFIG).fit(X, y).save(tmp_path / "model.sav")
    with pytest.raises(Exception, match="not fitted"):
        ObjectClassifier(SMALL_CONFIG).save(tmp_path / "model.npz")
