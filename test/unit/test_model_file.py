"""pr2_perception.perception.model_file: the safe model files (save, load, refusals).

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

from pr2_perception.perception.classifier import ClassifierError, ObjectClassifier
from pr2_perception.perception.model_file import (
    FORMAT_VERSION, ModelFileError, load_model, read_sidecar, save_model, sidecar_path, training_set_sha256,
)
from pr2_perception.perception.features import FeatureConfig

from conftest import SMALL_CONFIG, blobs


@pytest.fixture
def saved_small(tmp_path):
    X, y = blobs()
    classifier = ObjectClassifier(SMALL_CONFIG, kernel="linear", C=0.5, class_weight="balanced").fit(X, y)
    path = tmp_path / "model.npz"
    save_model(path, classifier)
    return path, classifier, X


def test_save_load_gives_identical_predictions(trained, tabletop_set, tmp_path):
    X, y, config = tabletop_set
    path = tmp_path / "models" / "tabletop.npz"
    cv = {"folds": 5, "seed": 0, "scores": trained.cross_validate(X, y).tolist()}
    sidecar = save_model(path, trained, cv)
    assert sorted(p.name for p in path.parent.iterdir()) == ["tabletop.json", "tabletop.npz"]  # no temp files left
    loaded = load_model(path, expected_feature_config=config)
    np.testing.assert_array_equal(loaded.predict(X), trained.predict(X))
    np.testing.assert_array_equal(loaded.predict_proba(X), trained.predict_proba(X))
    assert loaded.feature_config == config and loaded.classes_.tolist() == trained.classes_.tolist()
    assert read_sidecar(path)["cross_validation"] == cv and loaded.hyper_parameters == trained.hyper_parameters
    on_disk = json.loads(sidecar_path(path).read_text())
    assert on_disk == json.loads(json.dumps(sidecar))
    assert on_disk["model_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert on_disk["training_set_sha256"] == training_set_sha256(X, y)
    assert on_disk["feature_config"] == config.to_dict() and on_disk["classes"] == trained.classes_.tolist()
    assert set(on_disk["versions"]) == {"python", "numpy", "scipy", "sklearn"}
    assert len(on_disk["cross_validation"]["scores"]) == 5
    save_model(tmp_path / "again.npz", loaded)  # a loaded model can be saved again
    load_model(tmp_path / "again.npz")


def test_load_refuses_other_features(trained, tabletop_set, tmp_path):
    _, _, config = tabletop_set
    path = tmp_path / "model.npz"
    save_model(path, trained)
    other = FeatureConfig(**dict(config.to_dict(), normal_radius_m=0.02))
    with pytest.raises(ModelFileError, match=r"normal_radius_m = 0\.03 in the model, 0\.02 expected"):
        load_model(path, expected_feature_config=other)
    with pytest.raises(ModelFileError, match="include_shape"):
        load_model(path, expected_feature_config=dict(config.to_dict(), include_shape=False))


def test_class_weight_dict_round_trips(tmp_path):
    X, y = blobs()
    classifier = ObjectClassifier(SMALL_CONFIG, kernel="rbf", C=3, gamma=0.1, class_weight={"soap": 2.0}).fit(X, y)
    save_model(tmp_path / "m.npz", classifier)
    loaded = load_model(tmp_path / "m.npz")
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


def test_files_older_than_histogram_map_load_as_raw_histograms(tmp_path):
    """A model file written before histogram_map existed was trained on raw bins: it loads as "none" and still
    reproduces its probes; the same file claiming nothing while trained on square roots does not."""
    X, y = blobs()
    for trained_with, loads in (("none", True), ("sqrt", False)):
        path = tmp_path / f"{trained_with}.npz"
        save_model(path, ObjectClassifier(SMALL_CONFIG, histogram_map=trained_with).fit(X, y))
        arrays = _arrays(path)
        meta = json.loads(str(arrays["meta_json"]))
        del meta["hyper_parameters"]["histogram_map"]
        arrays["meta_json"] = np.array(json.dumps(meta))
        hyper_parameters = dict(meta["hyper_parameters"])
        _rewrite(path, arrays, hyper_parameters=hyper_parameters)
        if loads:
            assert load_model(path).hyper_parameters["histogram_map"] == "none"
        else:
            with pytest.raises(ModelFileError, match="reproduce|probe"):
                load_model(path)


def test_small_model_loads(saved_small):
    path, classifier, X = saved_small
    loaded = load_model(path, SMALL_CONFIG)
    np.testing.assert_array_equal(loaded.predict_proba(X), classifier.predict_proba(X))


def test_missing_and_corrupt_files(saved_small, tmp_path):
    path, _, _ = saved_small
    with pytest.raises(ModelFileError, match="cannot read model file"):
        load_model(tmp_path / "nothing.npz")
    text = sidecar_path(path).read_text()
    sidecar_path(path).unlink()
    with pytest.raises(ModelFileError, match="cannot read model sidecar"):
        load_model(path)
    sidecar_path(path).write_text(text[: len(text) // 2])
    with pytest.raises(ModelFileError, match="not JSON"):
        load_model(path)
    sidecar_path(path).write_text(json.dumps(dict(json.loads(text), comment="hello")))
    with pytest.raises(ModelFileError, match="unexpected keys: comment"):
        load_model(path)
    sidecar_path(path).write_text(json.dumps(dict(json.loads(text), format_version=FORMAT_VERSION + 1)))
    with pytest.raises(ModelFileError, match="unknown model format version 2"):
        load_model(path)
    sidecar_path(path).write_text(text)
    path.write_bytes(os.urandom(2000))
    with pytest.raises(ModelFileError, match="SHA-256"):
        load_model(path)


def test_flipped_byte_is_refused(saved_small):
    path, _, _ = saved_small
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(ModelFileError, match="SHA-256 differs"):
        load_model(path)


def test_swapped_arrays_are_refused(saved_small):
    path, _, _ = saved_small
    arrays = _arrays(path)
    arrays["labels"] = arrays["labels"][::-1].copy()  # same bytes in a different order: the labels swap
    _rewrite(path, arrays)
    with pytest.raises(ModelFileError, match="training set's SHA-256"):
        load_model(path)


def test_unexpected_arrays_and_dtypes_are_refused(saved_small):
    path, _, _ = saved_small
    good = _arrays(path)
    cases = [
        (dict(good, extra=np.zeros(3)), r"unexpected arrays \['extra'\]"),
        ({k: v for k, v in good.items() if k != "probe_features"}, "missing arrays \\['probe_features'\\]"),
        (dict(good, features=good["features"].astype(np.float32)), "'features' must be 2-D float64"),
        (dict(good, labels=np.arange(len(good["labels"]))), "'labels' must be 1-D unicode"),
        (dict(good, format_version=np.array(FORMAT_VERSION + 1)), "unknown model format version"),
        (dict(good, meta_json=np.array("{")), "bad hyper-parameters or feature config"),
    ]
    for arrays, message in cases:
        _rewrite(path, arrays)
        with pytest.raises(ModelFileError, match=message):
            load_model(path)


def test_refit_that_does_not_reproduce_the_model_is_refused(saved_small):
    path, _, _ = saved_small
    sidecar = json.loads(sidecar_path(path).read_text())
    probes = sidecar["probes"]
    probes["probability"][0][0] += 1e-3  # as if another scikit-learn calibrated differently
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(ModelFileError, match="does not reproduce the saved model.*sklearn"):
        load_model(path)
    probes["probability"] = "garbage"
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(ModelFileError, match="probes unreadable"):
        load_model(path)


def test_sidecar_disagreeing_with_the_model_is_refused(saved_small):
    path, _, _ = saved_small
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["feature_config"]["color_bins"] = 3
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(ModelFileError, match="sidecar's feature_config differs from the model's in color_bins"):
        load_model(path)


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
    with pytest.raises(ModelFileError, match="unsafe"):
        load_model(path)
    assert not marker.exists()


def test_raw_pickle_is_refused_without_unpickling(saved_small, tmp_path):
    path, classifier, _ = saved_small
    marker = tmp_path / "pwned"
    payload = pickle.dumps({"model": classifier.pipeline_, "bomb": _MarkerBomb(marker)})
    path.write_bytes(payload)
    sidecar = json.loads(sidecar_path(path).read_text())
    sidecar["model_sha256"] = hashlib.sha256(payload).hexdigest()
    sidecar_path(path).write_text(json.dumps(sidecar))
    with pytest.raises(ModelFileError, match="not an .npz model"):
        load_model(path)
    assert not marker.exists()


def test_save_refuses_other_suffixes_and_unfitted(tmp_path):
    X, y = blobs()
    with pytest.raises(ValueError, match=".npz"):
        save_model(tmp_path / "model.sav", ObjectClassifier(SMALL_CONFIG).fit(X, y))
    with pytest.raises(ClassifierError, match="not fitted"):
        save_model(tmp_path / "model.npz", ObjectClassifier(SMALL_CONFIG))
