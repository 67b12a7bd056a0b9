"""Object classifier: StandardScaler + SVC over extract_features vectors, with a model file that is safe to load.

Why not pickle (the seed's model.sav): unpickling runs whatever code the file names, so a model file from a
download, a shared drive or a bag of test data could do anything on the robot. skops (sklearn's safe format) is no
option here: skops 0.16 needs numpy >= 1.25, which would replace Debian's numpy, and 0.10 drags in huggingface-hub.
So a model is saved as DATA and rebuilt on load:

- ``<name>.npz`` (np.savez, read with allow_pickle=False: only plain numeric/unicode arrays): the training features,
  labels, hyper-parameters and FeatureConfig (as a JSON string), and a few probe rows.
- ``<name>.json`` sidecar: class names, FeatureConfig, hyper-parameters, library versions, SHA-256 of the training set
  and of the .npz, cross-validation scores, and the fitted model's decision_function / predict_proba on the probes.

load() refits the pipeline on the stored training set (libsvm is deterministic, and the probability calibration's
internal cross-validation uses a fixed random_state), then checks that the refit reproduces the stored probe outputs;
a different scikit-learn whose refit differs beyond tolerance is refused rather than silently giving other answers.
The SHA-256 sums detect corruption and mismatched pairs of files; they are not a signature (whoever can write both
files can forge them, but still only ever gets data loaded, never code run). Writes are atomic (temp + os.replace).
"""
import hashlib
import io
import json
import os
import platform
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy
import sklearn
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import StratifiedKFold, cross_val_predict, cross_val_score
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from .atomic import atomic_write_bytes
from .config import ConfigError
from .features import FeatureConfig

FORMAT = "pr2_perception.object_classifier"
FORMAT_VERSION = 1
UNKNOWN_LABEL = "unknown"
KERNELS = ("linear", "rbf", "poly", "sigmoid")
# the arrays of a .npz model: name -> (dtype, ndim)
NPZ_ARRAYS = {"format_version": ("int64", 0), "features": ("float64", 2), "labels": ("unicode", 1),
              "probe_features": ("float64", 2), "meta_json": ("unicode", 0)}
SIDECAR_KEYS = {"format", "format_version", "model_file", "model_sha256", "training_set_sha256", "classes",
                "n_samples", "n_features", "hyper_parameters", "feature_config", "versions", "cross_validation",
                "probes"}
PROBE_RTOL, PROBE_ATOL = 1e-6, 1e-6
MAX_MODEL_BYTES = 512 * 1024 * 1024


class ModelError(Exception):
    """A model cannot be used as asked (not fitted, bad training data)."""


class ModelLoadError(ModelError):
    """A model file pair is missing, corrupt, tampered with, of an unknown version, made with other features, or
    cannot be reproduced here. The message says which and why."""


@dataclass
class ConfusionMatrices:
    labels: list              # row/column order
    counts: np.ndarray        # (K,K) int: row = true label, column = predicted (cross-validated)
    normalised: np.ndarray    # counts / row sums (a row of zeros for a label never seen)


class ObjectClassifier:
    """One sklearn Pipeline([scale, svc]); labels are strings. feature_config is what X was computed with."""

    def __init__(self, feature_config=None, kernel="rbf", C=1.0, gamma="scale", class_weight=None, random_state=0):
        self.feature_config = feature_config or FeatureConfig()
        self.hyper_parameters = _checked_hyper_parameters(
            dict(kernel=kernel, C=C, gamma=gamma, class_weight=class_weight, random_state=random_state))
        self.pipeline = None
        self.cv_scores_ = None
        self._training = None  # (features, labels) kept for save()

    def make_pipeline(self):
        hp = self.hyper_parameters
        svc = SVC(kernel=hp["kernel"], C=hp["C"], gamma=hp["gamma"], class_weight=hp["class_weight"],
                  probability=True, random_state=hp["random_state"])
        return Pipeline([("scale", StandardScaler()), ("svc", svc)])

    @property
    def classes_(self):
        self._require_fitted()
        return self.pipeline.classes_

    def fit(self, X, y):
        X, y = self._checked_training_set(X, y)
        self.pipeline = self.make_pipeline().fit(X, y)
        self._training = (X, y)
        return self

    def predict(self, X):
        self._require_fitted()
        return self.pipeline.predict(self._checked_features(X))

    def predict_proba(self, X):
        self._require_fitted()
        return self.pipeline.predict_proba(self._checked_features(X))

    def predict_with_confidence(self, X, min_confidence=None):
        """(labels, confidence): the SVM's label (libsvm's vote, as predict()) and its calibrated probability.

        Platt-scaled probabilities can disagree with the vote; taking the vote's own probability keeps label and
        confidence consistent, and a contested label simply gets a low confidence. With min_confidence, labels
        below it become UNKNOWN_LABEL.
        """
        X = self._checked_features(X)
        labels = self.predict(X).astype(object)
        proba = self.pipeline.predict_proba(X)
        column = np.searchsorted(self.pipeline.classes_, labels.astype(str))
        confidence = proba[np.arange(len(X)), column] if len(X) else np.empty(0)
        if min_confidence is not None:
            labels[confidence < float(min_confidence)] = UNKNOWN_LABEL
        return labels.astype(str), confidence

    def cross_validate(self, X, y, folds=5, seed=0):
        """Accuracy per fold of StratifiedKFold(folds, shuffled with `seed`); kept in cv_scores_ and saved."""
        X, y = self._checked_training_set(X, y, folds)
        cv = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
        scores = cross_val_score(self.make_pipeline(), X, y, cv=cv)
        self.cv_scores_ = {"folds": int(folds), "seed": int(seed), "scores": [float(s) for s in scores]}
        return scores

    def confusion_matrices(self, X, y, folds=5, seed=0):
        """Cross-validated confusion matrix (raw and row-normalised), as the seed's train_svm.py plots."""
        X, y = self._checked_training_set(X, y, folds)
        cv = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
        predicted = cross_val_predict(self.make_pipeline(), X, y, cv=cv)
        labels = sorted(set(y))
        counts = confusion_matrix(y, predicted, labels=labels)
        rows = counts.sum(axis=1, keepdims=True)
        normalised = np.divide(counts, rows, out=np.zeros(counts.shape), where=rows > 0)
        return ConfusionMatrices(labels, counts, normalised)

    # --- checks ---

    def _require_fitted(self):
        if self.pipeline is None:
            raise ModelError("the classifier is not fitted: call fit() or ObjectClassifier.load()")

    def _checked_features(self, X):
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 1:
            X = X[None, :]
        expected = self.feature_config.n_features
        if X.ndim != 2 or X.shape[1] != expected:
            raise ValueError(f"features must be (n, {expected}) for this FeatureConfig, got shape {X.shape}")
        if not np.isfinite(X).all():
            raise ValueError("features contain NaN or infinity")
        return X

    def _checked_training_set(self, X, y, folds=None):
        X = self._checked_features(X)
        y = np.asarray(y)
        if y.ndim != 1 or len(y) != len(X):
            raise ValueError(f"need one label per feature row: {len(X)} rows, labels of shape {y.shape}")
        y = y.astype(str)
        if UNKNOWN_LABEL in set(y):
            raise ValueError(f"{UNKNOWN_LABEL!r} is reserved for low-confidence predictions; rename that class")
        names, counts = np.unique(y, return_counts=True)
        if len(names) < 2:
            raise ValueError(f"need at least 2 classes to train, got {names.tolist()}")
        if folds is not None and counts.min() < folds:
            raise ValueError(f"{folds}-fold cross-validation needs >= {folds} samples per class; "
                             f"{names[counts.argmin()]!r} has {counts.min()}")
        return X, y

    # --- save / load ---

    def save(self, path):
        """Write <path> (.npz) and its .json sidecar atomically. Returns the sidecar dict."""
        self._require_fitted()
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"model path must end in .npz, got {path}")
        X, y = self._training
        probe_features = _probe_rows(X, y)
        meta = {"hyper_parameters": self.hyper_parameters, "feature_config": self.feature_config.to_dict()}
        buffer = io.BytesIO()
        np.savez(buffer, format_version=np.array(FORMAT_VERSION, dtype=np.int64), features=X,
                 labels=y.astype(str), probe_features=probe_features, meta_json=np.array(json.dumps(meta)))
        model_bytes = buffer.getvalue()
        sidecar = {
            "format": FORMAT, "format_version": FORMAT_VERSION, "model_file": path.name,
            "model_sha256": hashlib.sha256(model_bytes).hexdigest(), "training_set_sha256": training_set_sha256(X, y),
            "classes": self.pipeline.classes_.tolist(), "n_samples": len(X), "n_features": X.shape[1],
            "hyper_parameters": self.hyper_parameters, "feature_config": self.feature_config.to_dict(),
            "versions": library_versions(), "cross_validation": self.cv_scores_,
            "probes": _probe_outputs(self.pipeline, probe_features),
        }
        atomic_write_bytes(path, model_bytes)
        atomic_write_bytes(sidecar_path(path), (json.dumps(sidecar, indent=2) + "\n").encode())
        return sidecar

    @classmethod
    def load(cls, path, expected_feature_config=None):
        """Rebuild a saved classifier, or raise ModelLoadError. Nothing in the files is executed or unpickled."""
        path = Path(path)
        model_bytes = _read_bytes(path)
        sidecar = _read_sidecar(sidecar_path(path))
        if hashlib.sha256(model_bytes).hexdigest() != sidecar["model_sha256"]:
            raise ModelLoadError(f"{path}: SHA-256 differs from its sidecar's: the file was modified, corrupted or "
                                 "belongs to another sidecar")
        arrays = _read_npz(path, model_bytes)
        if int(arrays["format_version"]) != FORMAT_VERSION:
            raise ModelLoadError(f"{path}: unknown model format version {int(arrays['format_version'])}")
        X, y, probes = arrays["features"], arrays["labels"], arrays["probe_features"]
        try:
            meta = json.loads(str(arrays["meta_json"]))
            config = FeatureConfig.from_dict(meta["feature_config"], complete=True)
            hyper_parameters = meta["hyper_parameters"]
            classifier = cls(config, **hyper_parameters)
        except (ValueError, KeyError, TypeError) as exc:  # ConfigError is a ValueError
            raise ModelLoadError(f"{path}: bad hyper-parameters or feature config: {exc}") from None
        for section, ours in (("feature_config", config.to_dict()), ("hyper_parameters", hyper_parameters)):
            theirs = sidecar[section] if isinstance(sidecar[section], dict) else {}
            differ = sorted(k for k in set(ours) | set(theirs) if ours.get(k) != theirs.get(k))
            if differ:
                raise ModelLoadError(f"{path}: the sidecar's {section} differs from the model's in {differ[0]}")
        if X.shape != (len(y), config.n_features) or probes.shape[1:] != (config.n_features,) \
                or not (np.isfinite(X).all() and np.isfinite(probes).all()):
            raise ModelLoadError(f"{path}: features {X.shape} / probes {probes.shape} do not fit {len(y)} labels "
                                 f"and {config.n_features} features, or are not finite")
        if training_set_sha256(X, y) != sidecar["training_set_sha256"]:
            raise ModelLoadError(f"{path}: the training set's SHA-256 differs from the sidecar's (arrays swapped?)")
        _check_expected_config(path, config, expected_feature_config)
        try:
            classifier.fit(X, y)
        except ValueError as exc:
            raise ModelLoadError(f"{path}: cannot refit the stored training set: {exc}") from None
        _verify_probes(path, classifier, probes, sidecar)
        classifier.cv_scores_ = sidecar["cross_validation"]
        return classifier


def sidecar_path(path):
    return Path(path).with_suffix(".json")


def training_set_sha256(X, y):
    digest = hashlib.sha256(np.ascontiguousarray(X, dtype="<f8").tobytes())
    digest.update(b"\0" + "\n".join(np.asarray(y, dtype=str).tolist()).encode("utf-8"))
    return digest.hexdigest()


def library_versions():
    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__,
            "sklearn": sklearn.__version__}


def _probe_rows(X, y):
    """A few rows whose outputs load() re-checks: the first sample of each class (confident) and the midpoints of
    consecutive class means (near the boundaries, where a different solver would show first). At most 16."""
    classes = sorted(set(y))
    firsts = [X[np.flatnonzero(y == c)[0]] for c in classes]
    means = [X[y == c].mean(axis=0) for c in classes]
    mids = [(a + b) / 2 for a, b in zip(means, means[1:])]
    return np.array((firsts + mids)[:16], dtype=np.float64)


def _probe_outputs(pipeline, probe_features):
    return {"labels": pipeline.predict(probe_features).tolist(),
            "decision_function": np.atleast_2d(pipeline.decision_function(probe_features)).tolist(),
            "probability": pipeline.predict_proba(probe_features).tolist()}


def _checked_hyper_parameters(hp):
    """Kernel checked here; SVC checks the values' ranges at fit. They must survive JSON unchanged: they are saved."""
    if hp["kernel"] not in KERNELS:
        raise ConfigError(f"kernel = {hp['kernel']!r}: choose one of {', '.join(KERNELS)}")
    if isinstance(hp["random_state"], bool) or not isinstance(hp["random_state"], int):
        raise ConfigError(f"random_state = {hp['random_state']!r}: must be an int (the calibration must repeat)")
    hp = dict(hp, C=float(hp["C"]) if isinstance(hp["C"], int) and not isinstance(hp["C"], bool) else hp["C"])
    try:
        same = json.loads(json.dumps(hp, allow_nan=False)) == hp
    except (TypeError, ValueError):
        same = False
    if not same:
        raise ConfigError(f"hyper-parameters {hp!r} must be JSON values (class_weight keys: label strings)")
    return hp


# --- load helpers: each refuses with a ModelLoadError that says what is wrong with which file ---

def _read_bytes(path, what="model file"):
    try:
        size = path.stat().st_size
        if size > MAX_MODEL_BYTES:
            raise ModelLoadError(f"{what} {path}: {size} bytes, larger than any model ({MAX_MODEL_BYTES})")
        return path.read_bytes()
    except OSError as exc:
        raise ModelLoadError(f"cannot read {what} {path}: {exc.strerror or exc}") from None


def _read_sidecar(path):
    try:
        sidecar = json.loads(_read_bytes(path, "model sidecar").decode("utf-8"))
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise ModelLoadError(f"{path}: corrupt model sidecar (not JSON): {exc}") from None
    if not isinstance(sidecar, dict) or sidecar.get("format") != FORMAT:
        raise ModelLoadError(f"{path}: not a {FORMAT} sidecar")
    if sidecar.get("format_version") != FORMAT_VERSION:
        raise ModelLoadError(f"{path}: unknown model format version {sidecar.get('format_version')!r} "
                             f"(this code reads version {FORMAT_VERSION})")
    if set(sidecar) != SIDECAR_KEYS:
        odd = sorted(set(sidecar) ^ SIDECAR_KEYS)
        raise ModelLoadError(f"{path}: sidecar has missing or unexpected keys: {', '.join(odd)}")
    return sidecar


def _read_npz(path, model_bytes):
    """The arrays, refusing anything but a zip of exactly NPZ_ARRAYS with their dtypes. Only a zip (an .npz) is
    handed to np.load, so a pickle never reaches it; object arrays make it raise (allow_pickle=False)."""
    if not model_bytes.startswith(b"PK\x03\x04"):
        raise ModelLoadError(f"{path}: not an .npz model (not a zip file; a pickle is never loaded)")
    try:
        with zipfile.ZipFile(io.BytesIO(model_bytes)) as archive:  # refuse a zip bomb before inflating it
            if sum(info.file_size for info in archive.infolist()) > MAX_MODEL_BYTES:
                raise ModelLoadError(f"{path}: arrays larger than any model ({MAX_MODEL_BYTES} bytes)")
        with np.load(io.BytesIO(model_bytes), allow_pickle=False) as npz:
            if set(npz.files) != set(NPZ_ARRAYS):
                odd = sorted(set(npz.files) ^ set(NPZ_ARRAYS))
                raise ModelLoadError(f"{path}: missing or unexpected arrays: {', '.join(odd)}")
            arrays = {name: npz[name] for name in NPZ_ARRAYS}
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile) as exc:
        raise ModelLoadError(f"{path}: corrupt or unsafe .npz: {exc}") from None
    for name, (dtype, ndim) in NPZ_ARRAYS.items():
        array = arrays[name]
        if not isinstance(array, np.ndarray) or array.ndim != ndim or not _dtype_ok(array.dtype, dtype):
            raise ModelLoadError(f"{path}: array {name!r} must be {ndim}-D {dtype}, got "
                                 f"{getattr(array, 'dtype', type(array))} with shape {getattr(array, 'shape', '?')}")
    return arrays


def _dtype_ok(dtype, expected):
    return dtype.kind == "U" if expected == "unicode" else dtype == np.dtype(expected)


def _check_expected_config(path, config, expected):
    if expected is None:
        return
    expected = expected if isinstance(expected, FeatureConfig) else FeatureConfig.from_dict(expected)
    saved, wanted = config.to_dict(), expected.to_dict()
    differ = [name for name in saved if saved[name] != wanted[name]]
    if differ:
        detail = "; ".join(f"{n} = {saved[n]!r} in the model, {wanted[n]!r} expected" for n in differ)
        raise ModelLoadError(f"{path}: trained with other features: {detail}")


def _verify_probes(path, classifier, probes, sidecar):
    got = _probe_outputs(classifier.pipeline, probes)
    saved = sidecar["probes"]
    try:
        same_labels = list(saved["labels"]) == got["labels"] and sidecar["classes"] == classifier.classes_.tolist()
        gaps = [np.abs(np.asarray(saved[k], dtype=np.float64) - np.asarray(got[k])).max()
                for k in ("decision_function", "probability")]
        close = all(np.allclose(saved[k], got[k], rtol=PROBE_RTOL, atol=PROBE_ATOL)
                    for k in ("decision_function", "probability"))
    except (KeyError, TypeError, ValueError) as exc:  # wrong shapes or types in the sidecar
        raise ModelLoadError(f"{path}: sidecar probes unreadable: {exc}") from None
    if not (same_labels and close):
        raise ModelLoadError(
            f"{path}: refitting here does not reproduce the saved model (labels equal: {same_labels}; max difference "
            f"decision {gaps[0]:.3g}, probability {gaps[1]:.3g}); saved with {sidecar['versions']}, "
            f"here {library_versions()}")


__all__ = ["ObjectClassifier", "ModelError", "ModelLoadError", "ConfusionMatrices", "UNKNOWN_LABEL",
           "FORMAT_VERSION", "sidecar_path", "training_set_sha256", "library_versions"]
