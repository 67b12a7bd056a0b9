"""The classifier's model file: safe to load, because nothing in it is code.

Why not pickle (the seed's model.sav): unpickling runs whatever code the file names, so a model file from a
download, a shared drive or a bag of test data could do anything on the robot. skops (sklearn's safe format) is no
option here: skops 0.16 needs numpy >= 1.25, which would replace Debian's numpy, and 0.10 drags in huggingface-hub.
So a model is saved as DATA and rebuilt on load:

- ``<name>.npz`` (np.savez, read with allow_pickle=False: only plain numeric/unicode arrays): the training features,
  labels, hyper-parameters and FeatureConfig (as a JSON string), and a few probe rows.
- ``<name>.json`` sidecar: class names, FeatureConfig, hyper-parameters, library versions, SHA-256 of the training set
  and of the .npz, cross-validation scores, and the fitted model's decision_function / predict_proba on the probes.

load_model() refits the classifier on the stored training set (libsvm is deterministic, and the probability
calibration's internal cross-validation uses a fixed random_state), then checks that the refit reproduces the stored
probe outputs; a different scikit-learn whose refit differs beyond tolerance is refused rather than silently giving
other answers. The SHA-256 sums detect corruption and mismatched pairs of files; they are not a signature (whoever
can write both files can forge them, but still only ever gets data loaded, never code run). Writes are atomic.
"""
import hashlib
import io
import json
import platform
import zipfile
from pathlib import Path

import numpy as np
import scipy
import sklearn

from ..atomic import atomic_write_bytes
from ..validation import InputError, check_arrays
from .classifier import ClassifierError, ObjectClassifier
from .features import FeatureConfig

FORMAT = "pr2_perception.object_classifier"
FORMAT_VERSION = 1
# the arrays of a .npz model: name -> (dtype, ndim)
NPZ_ARRAYS = {"format_version": ("int64", 0), "features": ("float64", 2), "labels": ("unicode", 1),
              "probe_features": ("float64", 2), "meta_json": ("unicode", 0)}
SIDECAR_KEYS = {"format", "format_version", "model_file", "model_sha256", "training_set_sha256", "classes",
                "n_samples", "n_features", "hyper_parameters", "feature_config", "versions", "cross_validation",
                "probes"}
PROBE_RTOL, PROBE_ATOL = 1e-6, 1e-6
# hyper-parameters added after the first model files, as those files were trained: raw histogram bins. (Others
# missing from an older file, the novelty checks', take their defaults: they only act after the SVM.)
OLDER_FILES_HYPER_PARAMETERS = {"histogram_map": "none"}
MAX_MODEL_BYTES = 512 * 1024 * 1024


class ModelFileError(ClassifierError, InputError):
    """A model file pair is missing, corrupt, tampered with, of an unknown version, made with other features, or
    cannot be reproduced here. The message says which and why."""


def save_model(path, classifier: ObjectClassifier, cross_validation=None):
    """Write <path> (.npz) and its .json sidecar atomically; cross_validation (JSON values, e.g. folds, seed and
    scores) goes into the sidecar. Returns the sidecar dict."""
    classifier._require_fitted()
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"model path must end in .npz, got {path}")
    X, y = classifier.training_X_, classifier.training_y_
    probe_features = _probe_rows(X, y)
    config = classifier.features_
    meta = {"hyper_parameters": classifier.hyper_parameters, "feature_config": config.to_dict()}
    buffer = io.BytesIO()
    np.savez(buffer, format_version=np.array(FORMAT_VERSION, dtype=np.int64), features=X,
             labels=y.astype(str), probe_features=probe_features, meta_json=np.array(json.dumps(meta)))
    model_bytes = buffer.getvalue()
    sidecar = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "model_file": path.name,
        "model_sha256": hashlib.sha256(model_bytes).hexdigest(), "training_set_sha256": training_set_sha256(X, y),
        "classes": classifier.classes_.tolist(), "n_samples": len(X), "n_features": X.shape[1],
        "hyper_parameters": classifier.hyper_parameters, "feature_config": config.to_dict(),
        "versions": library_versions(), "cross_validation": cross_validation,
        "probes": _probe_outputs(classifier, probe_features),
    }
    atomic_write_bytes(path, model_bytes)
    atomic_write_bytes(sidecar_path(path), (json.dumps(sidecar, indent=2) + "\n").encode())
    return sidecar


def load_model(path, expected_feature_config=None) -> ObjectClassifier:
    """Rebuild a saved classifier, or raise ModelFileError. Nothing in the files is executed or unpickled."""
    path = Path(path)
    model_bytes = _read_bytes(path)
    sidecar = read_sidecar(path)
    if hashlib.sha256(model_bytes).hexdigest() != sidecar["model_sha256"]:
        raise ModelFileError(f"{path}: SHA-256 differs from its sidecar's: the file was modified, corrupted or "
                             "belongs to another sidecar")
    arrays = _read_npz(path, model_bytes)
    if int(arrays["format_version"]) != FORMAT_VERSION:
        raise ModelFileError(f"{path}: unknown model format version {int(arrays['format_version'])}")
    X, y, probes = arrays["features"], arrays["labels"], arrays["probe_features"]
    try:
        meta = json.loads(str(arrays["meta_json"]))
        config = FeatureConfig.from_dict(meta["feature_config"], complete=True)
        stored = meta["hyper_parameters"]
        classifier = ObjectClassifier(config, **dict(OLDER_FILES_HYPER_PARAMETERS, **stored))
        hyper_parameters = classifier.hyper_parameters
    except (ValueError, KeyError, TypeError) as exc:  # ConfigError is a ValueError
        raise ModelFileError(f"{path}: bad hyper-parameters or feature config: {exc}") from None
    for section, ours, saved in (("feature_config", config.to_dict(), meta["feature_config"]),
                                 ("hyper_parameters", hyper_parameters, stored)):
        theirs = sidecar[section] if isinstance(sidecar[section], dict) else {}
        # a parameter newer than the file is in neither: it has its default (OLDER_FILES_...), nothing to compare
        differ = sorted(k for k in set(saved) | set(theirs) if ours.get(k) != theirs.get(k))
        if differ:
            raise ModelFileError(f"{path}: the sidecar's {section} differs from the model's in {differ[0]}")
    if X.shape != (len(y), config.n_features) or probes.shape[1:] != (config.n_features,) \
            or not (np.isfinite(X).all() and np.isfinite(probes).all()):
        raise ModelFileError(f"{path}: features {X.shape} / probes {probes.shape} do not fit {len(y)} labels "
                             f"and {config.n_features} features, or are not finite")
    if training_set_sha256(X, y) != sidecar["training_set_sha256"]:
        raise ModelFileError(f"{path}: the training set's SHA-256 differs from the sidecar's (arrays swapped?)")
    _check_expected_config(path, config, expected_feature_config)
    try:
        classifier.fit(X, y)
    except ValueError as exc:
        raise ModelFileError(f"{path}: cannot refit the stored training set: {exc}") from None
    _verify_probes(path, classifier, probes, sidecar)
    return classifier


def sidecar_path(path):
    return Path(path).with_suffix(".json")


def read_sidecar(path):
    """The checked sidecar of a model file (classes, cross-validation, versions...), or ModelFileError."""
    side = sidecar_path(path)
    try:
        sidecar = json.loads(_read_bytes(side, "model sidecar").decode("utf-8"))
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise ModelFileError(f"{side}: corrupt model sidecar (not JSON): {exc}") from None
    if not isinstance(sidecar, dict) or sidecar.get("format") != FORMAT:
        raise ModelFileError(f"{side}: not a {FORMAT} sidecar")
    if sidecar.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(f"{side}: unknown model format version {sidecar.get('format_version')!r} "
                             f"(this code reads version {FORMAT_VERSION})")
    if set(sidecar) != SIDECAR_KEYS:
        odd = sorted(set(sidecar) ^ SIDECAR_KEYS)
        raise ModelFileError(f"{side}: sidecar has missing or unexpected keys: {', '.join(odd)}")
    return sidecar


def training_set_sha256(X, y):
    digest = hashlib.sha256(np.ascontiguousarray(X, dtype="<f8").tobytes())
    digest.update(b"\0" + "\n".join(np.asarray(y, dtype=str).tolist()).encode("utf-8"))
    return digest.hexdigest()


def library_versions():
    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "sklearn": sklearn.__version__}


def _probe_rows(X, y):
    """A few rows whose outputs load_model() re-checks: the first sample of each class (confident) and the midpoints
    of consecutive class means (near the boundaries, where a different solver would show first). At most 16."""
    classes = sorted(set(y))
    firsts = [X[np.flatnonzero(y == c)[0]] for c in classes]
    means = [X[y == c].mean(axis=0) for c in classes]
    mids = [(a + b) / 2 for a, b in zip(means, means[1:])]
    return np.array((firsts + mids)[:16], dtype=np.float64)


def _probe_outputs(classifier, probe_features):
    pipeline = classifier.pipeline_
    return {"labels": pipeline.predict(probe_features).tolist(),
            "decision_function": np.atleast_2d(pipeline.decision_function(probe_features)).tolist(),
            "probability": pipeline.predict_proba(probe_features).tolist()}


# --- load helpers: each refuses with a ModelFileError that says what is wrong with which file ---

def _read_bytes(path, what="model file"):
    try:
        size = path.stat().st_size
        if size > MAX_MODEL_BYTES:
            raise ModelFileError(f"{what} {path}: {size} bytes, larger than any model ({MAX_MODEL_BYTES})")
        return path.read_bytes()
    except OSError as exc:
        raise ModelFileError(f"cannot read {what} {path}: {exc.strerror or exc}") from None


def _read_npz(path, model_bytes):
    """The arrays, refusing anything but a zip of exactly NPZ_ARRAYS with their dtypes. Only a zip (an .npz) is
    handed to np.load, so a pickle never reaches it; object arrays make it raise (allow_pickle=False)."""
    if not model_bytes.startswith(b"PK\x03\x04"):
        raise ModelFileError(f"{path}: not an .npz model (not a zip file; a pickle is never loaded)")
    try:
        with zipfile.ZipFile(io.BytesIO(model_bytes)) as archive:  # refuse a zip bomb before inflating it
            if sum(info.file_size for info in archive.infolist()) > MAX_MODEL_BYTES:
                raise ModelFileError(f"{path}: arrays larger than any model ({MAX_MODEL_BYTES} bytes)")
        with np.load(io.BytesIO(model_bytes), allow_pickle=False) as npz:
            arrays = {name: npz[name] for name in npz.files}
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ModelFileError(f"{path}: corrupt or unsafe .npz: {exc}") from None
    return check_arrays(arrays, NPZ_ARRAYS, path, ModelFileError)


def _check_expected_config(path, config, expected):
    if expected is None:
        return
    expected = expected if isinstance(expected, FeatureConfig) else FeatureConfig.from_dict(expected)
    saved, wanted = config.to_dict(), expected.to_dict()
    differ = [name for name in saved if saved[name] != wanted[name]]
    if differ:
        detail = "; ".join(f"{n} = {saved[n]!r} in the model, {wanted[n]!r} expected" for n in differ)
        raise ModelFileError(f"{path}: trained with other features: {detail}")


def _verify_probes(path, classifier, probes, sidecar):
    got = _probe_outputs(classifier, probes)
    saved = sidecar["probes"]
    try:
        same_labels = list(saved["labels"]) == got["labels"] and sidecar["classes"] == classifier.classes_.tolist()
        gaps = [np.abs(np.asarray(saved[k], dtype=np.float64) - np.asarray(got[k])).max()
                for k in ("decision_function", "probability")]
        close = all(np.allclose(saved[k], got[k], rtol=PROBE_RTOL, atol=PROBE_ATOL)
                    for k in ("decision_function", "probability"))
    except (KeyError, TypeError, ValueError) as exc:  # wrong shapes or types in the sidecar
        raise ModelFileError(f"{path}: sidecar probes unreadable: {exc}") from None
    if not (same_labels and close):
        raise ModelFileError(
            f"{path}: refitting here does not reproduce the saved model (labels equal: {same_labels}; max difference "
            f"decision {gaps[0]:.3g}, probability {gaps[1]:.3g}); saved with {sidecar['versions']}, "
            f"here {library_versions()}")


__all__ = ["save_model", "load_model", "read_sidecar", "sidecar_path", "ModelFileError", "FORMAT", "FORMAT_VERSION",
           "training_set_sha256", "library_versions"]
