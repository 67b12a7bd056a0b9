"""Object classifier: StandardScaler + SVC over extract_features vectors, as a scikit-learn estimator.

``ObjectClassifier`` follows scikit-learn's estimator contract: ``__init__`` only stores its parameters (so
get_params / set_params / clone work), ``fit`` checks them and the data and returns self, and what it learns ends
in ``_`` (``pipeline_``, ``classes_``, ``training_X_``, ``training_y_``). Saving and loading are functions of their
own (``model_file.save_model`` / ``load_model``): the file format is not the estimator's business.

Default: a linear SVM with C 1 (measured on the eight built-in objects; see training/fit.py).
"""
import json
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import StratifiedKFold, cross_val_predict, cross_val_score
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from ..labels import UNKNOWN_LABEL
from .config import ConfigError
from .features import FeatureConfig

KERNELS = ("linear", "rbf", "poly", "sigmoid")
DEFAULT_KERNEL = "linear"
DEFAULT_C = 1.0
DEFAULT_GAMMA = "scale"


class ClassifierError(Exception):
    """A classifier cannot be used as asked (not fitted) or its model file cannot be used."""


@dataclass
class ConfusionMatrices:
    labels: list              # row/column order
    counts: np.ndarray        # (K,K) int: row = true label, column = predicted (cross-validated)
    normalised: np.ndarray    # counts / row sums (a row of zeros for a label never seen)


class ObjectClassifier(ClassifierMixin, BaseEstimator):
    """Pipeline([scale, svc]) with string labels; feature_config is what X is computed with (None: the default)."""

    def __init__(self, feature_config=None, kernel=DEFAULT_KERNEL, C=DEFAULT_C, gamma=DEFAULT_GAMMA,
                 class_weight=None, random_state=0):
        self.feature_config = feature_config
        self.kernel = kernel
        self.C = C
        self.gamma = gamma
        self.class_weight = class_weight
        self.random_state = random_state

    # --- parameters ---

    @property
    def features_(self) -> FeatureConfig:
        """The FeatureConfig in use (the default when feature_config is None)."""
        return self.feature_config if self.feature_config is not None else FeatureConfig()

    @property
    def hyper_parameters(self):
        """The SVM parameters, checked, as the JSON values a model file stores."""
        return _checked_hyper_parameters(dict(kernel=self.kernel, C=self.C, gamma=self.gamma,
                                              class_weight=self.class_weight, random_state=self.random_state))

    def make_pipeline(self):
        hp = self.hyper_parameters
        svc = SVC(kernel=hp["kernel"], C=hp["C"], gamma=hp["gamma"], class_weight=hp["class_weight"],
                  probability=True, random_state=hp["random_state"])
        return Pipeline([("scale", StandardScaler()), ("svc", svc)])

    # --- learning ---

    def fit(self, X, y):
        X, y = self._checked_training_set(X, y)
        self.pipeline_ = self.make_pipeline().fit(X, y)
        self.classes_ = self.pipeline_.classes_
        self.training_X_, self.training_y_ = X, y   # the model file stores the training set, not the fitted state
        return self

    def predict(self, X):
        self._require_fitted()
        return self.pipeline_.predict(self._checked_features(X))

    def predict_proba(self, X):
        self._require_fitted()
        return self.pipeline_.predict_proba(self._checked_features(X))

    def predict_with_confidence(self, X, min_confidence=None):
        """(labels, confidence): the SVM's label (libsvm's vote, as predict()) and its calibrated probability.

        Platt-scaled probabilities can disagree with the vote; taking the vote's own probability keeps label and
        confidence consistent, and a contested label simply gets a low confidence. With min_confidence, labels
        below it become UNKNOWN_LABEL.
        """
        self._require_fitted()
        X = self._checked_features(X)
        labels = self.pipeline_.predict(X).astype(object)
        proba = self.pipeline_.predict_proba(X)
        column = np.searchsorted(self.classes_, labels.astype(str))
        confidence = proba[np.arange(len(X)), column] if len(X) else np.empty(0)
        if min_confidence is not None:
            labels[confidence < float(min_confidence)] = UNKNOWN_LABEL
        return labels.astype(str), confidence

    def cross_validate(self, X, y, folds=5, seed=0):
        """Accuracy per fold of StratifiedKFold(folds, shuffled with `seed`); fits copies, self is untouched."""
        X, y = self._checked_training_set(X, y, folds)
        cv = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
        return cross_val_score(self.make_pipeline(), X, y, cv=cv)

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

    def __sklearn_is_fitted__(self):
        return hasattr(self, "pipeline_")

    def _require_fitted(self):
        if not self.__sklearn_is_fitted__():
            raise ClassifierError("the classifier is not fitted: call fit() or model_file.load_model()")

    def _checked_features(self, X):
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 1:
            X = X[None, :]
        expected = self.features_.n_features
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


def _checked_hyper_parameters(hp):
    """Kernel checked here; SVC checks the values' ranges at fit. They must survive JSON unchanged: they are saved."""
    if hp["kernel"] not in KERNELS:
        raise ConfigError(f"kernel = {hp['kernel']!r}: must be one of {', '.join(KERNELS)}")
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


__all__ = ["ObjectClassifier", "ClassifierError", "ConfusionMatrices", "KERNELS", "DEFAULT_KERNEL", "DEFAULT_C",
           "DEFAULT_GAMMA"]
