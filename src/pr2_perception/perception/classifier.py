"""Object classifier: StandardScaler + SVC over extract_features vectors, as a scikit-learn estimator.

``ObjectClassifier`` follows scikit-learn's estimator contract: ``__init__`` only stores its parameters (so
get_params / set_params / clone work), ``fit`` checks them and the data and returns self, and what it learns ends
in ``_`` (``pipeline_``, ``classes_``, ``training_X_``, ``training_y_``). Saving and loading are functions of their
own (``model_file.save_model`` / ``load_model``): the file format is not the estimator's business.

Default: a linear SVM with C 1 (measured on the eight built-in objects; see training/fit.py), on the square roots
of the histogram bins (histogram_map "sqrt": a linear SVM on them is the Hellinger kernel on the histograms).
Standardising raw histogram bins blows a bin that is nearly always empty up to the weight of the bins that carry
the colours; the square root evens them out. Measured (bench/novel_objects_bench.py's captures: 10 objects x 50,
tested on 80 other captures each), the look-alike pair told apart in 98.1% of views against 96.3% raw, and better
or equal at every colour/normal bin count from 8 to 64; the course's objects 100% either way. "none" is the
seed's: StandardScaler on the raw features.

An SVM answers with one of the classes it knows, whatever it is shown, and Platt's probabilities can be high for a
cluster far from all training data. So fit() also learns what the training set looks like, and novel() tells a
cluster that is unlike everything of its predicted class: (1) its colour histograms, standardised on the training
set (raw bins: here an empty bin blown up is what tells a new colour), are farther from the class's k-th nearest
training sample than novelty_margin x the class's own 99th-percentile k-th-neighbour distance (k: one per 50
samples of the class, novelty_neighbour(), so the threshold does not shrink as captures grow); (2) with shape
features, its extents exceed the class's largest training extents by more than size_ratio and size_margin_m (two
objects merged into one cluster, two copies of one side by side; measured on touching and 0.5-1 cm layouts, a single
object's extents reach at most 0.99 of its class's largest, merged clusters 1.15-1.44 at the 10th-50th
percentiles). Measured on single views of the 10 trained objects and the 3 built-in
distractors (bench/novel_objects_bench.py's captures): the colour distance accepts 3.3% of distractor views and
rejects 0.13% of trained ones; the whole feature vector instead accepts 7.5% and rejects 0.9% (normals vary with
the view as much as between objects), in the SVM's square-root space 30-35% and 0%.
"""
import json
import math
from dataclasses import dataclass

import numpy as np
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.metrics import confusion_matrix
from sklearn.model_selection import StratifiedKFold, cross_val_predict, cross_val_score
from sklearn.pipeline import Pipeline
from sklearn.preprocessing import FunctionTransformer, StandardScaler
from sklearn.svm import SVC
from scipy.spatial import cKDTree

from ..labels import UNKNOWN_LABEL
from .config import ConfigError
from .features import FeatureConfig

KERNELS = ("linear", "rbf", "poly", "sigmoid")
DEFAULT_KERNEL = "linear"
DEFAULT_C = 1.0
DEFAULT_GAMMA = "scale"
HISTOGRAM_MAPS = ("sqrt", "none")
DEFAULT_HISTOGRAM_MAP = "sqrt"


class ClassifierError(Exception):
    """A classifier cannot be used as asked (not fitted) or its model file cannot be used."""


@dataclass
class ConfusionMatrices:
    labels: list              # row/column order
    counts: np.ndarray        # (K,K) int: row = true label, column = predicted (cross-validated)
    normalised: np.ndarray    # counts / row sums (a row of zeros for a label never seen)
    predicted: np.ndarray = None   # (n,) the cross-validated label of every sample, in X's order


class ObjectClassifier(ClassifierMixin, BaseEstimator):
    """Pipeline([scale, svc]) with string labels; feature_config is what X is computed with (None: the default)."""

    def __init__(self, feature_config=None, kernel=DEFAULT_KERNEL, C=DEFAULT_C, gamma=DEFAULT_GAMMA,
                 class_weight=None, random_state=0, novelty_margin=1.3, size_ratio=1.1, size_margin_m=0.01,
                 histogram_map=DEFAULT_HISTOGRAM_MAP):
        self.feature_config = feature_config
        self.kernel = kernel
        self.C = C
        self.gamma = gamma
        self.class_weight = class_weight
        self.random_state = random_state
        self.novelty_margin = novelty_margin
        self.size_ratio = size_ratio
        self.size_margin_m = size_margin_m
        self.histogram_map = histogram_map

    # --- parameters ---

    @property
    def features_(self) -> FeatureConfig:
        """The FeatureConfig in use (the default when feature_config is None)."""
        return self.feature_config if self.feature_config is not None else FeatureConfig()

    @property
    def hyper_parameters(self):
        """The SVM parameters, checked, as the JSON values a model file stores."""
        return _checked_hyper_parameters(dict(kernel=self.kernel, C=self.C, gamma=self.gamma,
                                              class_weight=self.class_weight, random_state=self.random_state,
                                              novelty_margin=self.novelty_margin, size_ratio=self.size_ratio,
                                              size_margin_m=self.size_margin_m, histogram_map=self.histogram_map))

    def make_pipeline(self):
        hp = self.hyper_parameters
        svc = SVC(kernel=hp["kernel"], C=hp["C"], gamma=hp["gamma"], class_weight=hp["class_weight"],
                  probability=True, random_state=hp["random_state"])
        steps = [("scale", StandardScaler()), ("svc", svc)]
        if hp["histogram_map"] == "sqrt":
            steps.insert(0, ("map", FunctionTransformer(sqrt_histograms,
                                                        kw_args={"n_bins": histogram_width(self.features_)})))
        return Pipeline(steps)

    # --- learning ---

    def fit(self, X, y):
        X, y = self._checked_training_set(X, y)
        self.pipeline_ = self.make_pipeline().fit(X, y)
        self.classes_ = self.pipeline_.classes_
        self.training_X_, self.training_y_ = X, y   # the model file stores the training set, not the fitted state
        self._fit_novelty(X, y)
        scaler = self.pipeline_.named_steps["scale"]
        # the map and the scaling as numpy steps: sklearn's checks of each step cost 0.1 ms a call (measured)
        self.scaling_ = (histogram_width(self.features_) if "map" in self.pipeline_.named_steps else 0,
                         scaler.mean_.copy(), scaler.scale_.copy())
        svc = self.pipeline_[-1]
        # a linear SVM's one-vs-one decision values as one product: svc.coef_ is recomputed on every access
        self.linear_decision_ = ((np.ascontiguousarray(svc.coef_.T), svc.intercept_.copy())
                                 if svc.kernel == "linear" and len(self.classes_) > 2 else None)
        self.platt_ = (svc.probA_.copy(), svc.probB_.copy())   # each pair's sigmoid over its decision value
        return self

    def _fit_novelty(self, X, y):
        colour = X[:, :3 * self.features_.color_bins]
        self.colour_scaler_ = StandardScaler().fit(colour)
        scaled = self.colour_scaler_.transform(colour)
        self.class_trees_, self.novelty_threshold_, self.max_extents_ = {}, {}, {}
        self.novelty_neighbour_ = {}
        for label in self.classes_:
            rows = scaled[y == label]
            tree = cKDTree(rows)
            k = novelty_neighbour(len(rows))
            nearest = tree.query(rows, k=k + 1)[0][:, k] if len(rows) > k else np.zeros(1)
            self.class_trees_[label] = tree
            self.novelty_neighbour_[label] = k
            self.novelty_threshold_[label] = float(np.quantile(nearest, 0.99))
            if self.features_.include_shape:   # extents: the first 3 of the 6 shape features, at the end
                self.max_extents_[label] = X[y == label, -6:-3].max(axis=0)

    def novel(self, X, labels):
        """(n,) bool: each cluster unlike every training sample of its label (see the module docstring)."""
        self._require_fitted()
        X = self._checked_features(X)
        scaled = X[:, :3 * self.features_.color_bins] - self.colour_scaler_.mean_   # StandardScaler's transform
        scaled /= self.colour_scaler_.scale_
        out = np.zeros(len(X), dtype=bool)
        for i, label in enumerate(labels):
            if label not in self.class_trees_:
                continue   # unknown already
            if self.novelty_margin:
                distance = _kth_distance(self.class_trees_[label].data, scaled[i], self.novelty_neighbour_[label])
                out[i] |= distance > self.novelty_margin * self.novelty_threshold_[label]
            if self.max_extents_ and self.size_ratio:
                limit = self.max_extents_[label] * self.size_ratio + self.size_margin_m
                out[i] |= bool((X[i, -6:-3] > limit).any())
        return out

    def larger_than_trained(self, X, labels, margin_m=0.0):
        """(n,) bool: some extent of each cluster exceeds the largest its label ever had in training by more than
        margin_m (False without shape features): a hint that it holds more than that object, weaker than novel()'s
        margin."""
        self._require_fitted()
        X = self._checked_features(X)
        if not self.max_extents_:
            return np.zeros(len(X), dtype=bool)
        return np.array([label in self.max_extents_ and bool((x[-6:-3] > self.max_extents_[label] + margin_m).any())
                         for x, label in zip(X, labels)], dtype=bool)

    def predict(self, X):
        self._require_fitted()
        return self._decide(self._mapped(self._checked_features(X)))[0]

    def predict_proba(self, X):
        """(n, len(classes_)) calibrated probabilities (see _decide)."""
        self._require_fitted()
        return self._decide(self._mapped(self._checked_features(X)))[1]

    def predict_with_confidence(self, X, min_confidence=None, reject_novel=False, return_proba=False):
        """(labels, confidence): the SVM's label (libsvm's vote, as predict()) and its calibrated probability.

        Platt-scaled probabilities can disagree with the vote; taking the vote's own probability keeps label and
        confidence consistent, and a contested label simply gets a low confidence. With min_confidence, labels
        below it become UNKNOWN_LABEL; with reject_novel, so do those novel() flags (confidence 0). return_proba:
        also every class's probability, (n, len(classes_)), as predict_proba (labels, confidence, proba).
        """
        self._require_fitted()
        X = self._checked_features(X)
        labels, proba = self._decide(self._mapped(X))
        labels = labels.astype(object)
        column = np.searchsorted(self.classes_, labels.astype(str))
        confidence = proba[np.arange(len(X)), column] if len(X) else np.empty(0)
        if reject_novel and len(X):
            novel = self.novel(X, labels)
            labels[novel], confidence = UNKNOWN_LABEL, np.where(novel, 0.0, confidence)
        if min_confidence is not None:
            labels[confidence < float(min_confidence)] = UNKNOWN_LABEL
        return (labels.astype(str), confidence, proba) if return_proba else (labels.astype(str), confidence)

    def _mapped(self, X):
        """X through the pipeline's steps before the SVM, as their transform() computes it: the histograms'
        square roots, then X -= mean, X /= scale."""
        n_bins, mean, scale = self.scaling_
        mapped = sqrt_histograms(X, n_bins) if n_bins else np.array(X, dtype=np.float64)
        mapped -= mean
        mapped /= scale
        return mapped

    def _decide(self, mapped):
        """(labels, probabilities) of mapped features. A linear SVM with three or more classes: from its one-vs-one
        decision values, one product with the weights cached at fit: libsvm's vote (_votes) and the pairwise
        coupling of its Platt probabilities (_coupled); other SVMs: libsvm's predict and predict_proba. libsvm's
        predict_proba computes every support vector's kernel per sample: 0.67 ms a frame on Debian 13 (0.22 on
        12), the product and the coupling 0.15 (measured)."""
        if self.linear_decision_ is None:
            svc = self.pipeline_[-1]
            return svc.predict(mapped), svc.predict_proba(mapped)
        weights, intercept = self.linear_decision_
        values = mapped @ weights + intercept
        return self._votes(values), self._coupled(values)

    def _votes(self, values):
        """svc.predict from the one-vs-one decision values: libsvm's vote (pair (i, j) votes i when its value is
        > 0, ties to the lowest class)."""
        k = len(self.classes_)
        first, second = np.triu_indices(k, 1)            # libsvm's pair order: (0,1), (0,2), ..., (k-2,k-1)
        winner = np.where(values > 0, first, second)
        votes = (winner[:, :, None] == np.arange(k)).sum(axis=1)
        return self.classes_[np.argmax(votes, axis=1)]

    def _coupled(self, values):
        """(n, k) class probabilities from the one-vs-one decision values, as libsvm's predict_proba: each pair's
        Platt sigmoid (clipped to [1e-7, 1 - 1e-7]), coupled by Wu, Lin and Weng's second method, which minimises
        p'Qp over the probabilities summing to 1. libsvm iterates to within 0.005/k of that minimum; this solves its
        linear system exactly, so the two differ by the iteration's slack: the built-in model's eight classes at most
        1.5e-3, 6e-5 on average, over its training views and their pairwise mixtures; three classes up to 2.3e-3
        (measured; the test allows 5e-3)."""
        k = len(self.classes_)
        if not len(values):
            return np.zeros((0, k))
        prob_a, prob_b = self.platt_
        f = values * prob_a + prob_b
        e = np.exp(-np.abs(f))                           # libsvm's two-sided form: no overflow, no cancellation
        r = np.clip(np.where(f >= 0, e / (1 + e), 1 / (1 + e)), 1e-7, 1 - 1e-7)   # P(first of the pair)
        first, second = np.triu_indices(k, 1)
        pair = np.zeros((len(values), k, k))
        pair[:, first, second], pair[:, second, first] = r, 1 - r      # pair[i, j]: P(i | i or j)
        system = np.zeros((len(values), k + 1, k + 1))
        q = system[:, :k, :k]
        q[...] = -pair * pair.transpose(0, 2, 1)                       # Q[t, j] = -r_jt r_tj
        diagonal = np.arange(k)
        q[:, diagonal, diagonal] = (pair * pair).sum(axis=1)           # Q[t, t] = sum over j of r_jt^2
        system[:, :k, k] = system[:, k, :k] = 1.0                      # the constraint: p sums to 1
        rhs = np.zeros((len(values), k + 1, 1))
        rhs[:, k] = 1.0
        p = np.maximum(np.linalg.solve(system, rhs)[:, :k, 0], 0.0)
        return p / p.sum(axis=1, keepdims=True)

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
        return ConfusionMatrices(labels, counts, normalised, predicted)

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


NOVELTY_SAMPLES_PER_NEIGHBOUR = 50


def novelty_neighbour(n_samples):
    """Which neighbour novel() measures to, for a class of n_samples training samples: the k-th nearest, one more
    per NOVELTY_SAMPLES_PER_NEIGHBOUR samples. The nearest-neighbour distance shrinks as a class gets more samples
    (and with it the threshold), while a cluster's own sampling noise (a sliver of 10-30 voxels) does not; the k-th
    keeps the same typical spacing however many captures trained the model."""
    return max(1, int(round(n_samples / NOVELTY_SAMPLES_PER_NEIGHBOUR)))


def histogram_width(config):
    """How many of the leading features are histogram bins (colour, then normals; shape features follow)."""
    return 3 * config.color_bins + 3 * config.normal_bins


def _kth_distance(samples, x, k):
    """Distance from x to its k-th nearest (k from 1) of the (n,F) samples, inf with fewer than k: what the class's
    KD-tree query gives, by brute force, which a class of hundreds of samples makes 3x cheaper (measured)."""
    if k > len(samples):
        return np.inf
    gap = samples - x
    squared = np.einsum("ij,ij->i", gap, gap)
    return float(np.sqrt(np.partition(squared, k - 1)[k - 1]))


def sqrt_histograms(X, n_bins):
    """X with the square root of its first n_bins columns (histogram fractions, >= 0); the rest unchanged."""
    X = np.array(X, dtype=np.float64)
    X[:, :n_bins] = np.sqrt(np.maximum(X[:, :n_bins], 0.0))
    return X


def _checked_hyper_parameters(hp):
    """Kernel checked here; SVC checks the values' ranges at fit. They must survive JSON unchanged: they are saved."""
    if hp["kernel"] not in KERNELS:
        raise ConfigError(f"kernel = {hp['kernel']!r}: must be one of {', '.join(KERNELS)}")
    if isinstance(hp["random_state"], bool) or not isinstance(hp["random_state"], int):
        raise ConfigError(f"random_state = {hp['random_state']!r}: must be an int (the calibration must repeat)")
    if hp["histogram_map"] not in HISTOGRAM_MAPS:
        raise ConfigError(f"histogram_map = {hp['histogram_map']!r}: must be one of {', '.join(HISTOGRAM_MAPS)}")
    hp = dict(hp, C=float(hp["C"]) if isinstance(hp["C"], int) and not isinstance(hp["C"], bool) else hp["C"])
    for name in ("novelty_margin", "size_ratio", "size_margin_m"):
        value = hp[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
            raise ConfigError(f"{name} = {value!r}: must be a number >= 0 (0 turns that check off)")
        hp[name] = float(value)
    try:
        same = json.loads(json.dumps(hp, allow_nan=False)) == hp
    except (TypeError, ValueError):
        same = False
    if not same:
        raise ConfigError(f"hyper-parameters {hp!r} must be JSON values (class_weight keys: label strings)")
    return hp


__all__ = ["ObjectClassifier", "ClassifierError", "ConfusionMatrices", "KERNELS", "DEFAULT_KERNEL", "DEFAULT_C",
           "DEFAULT_GAMMA", "HISTOGRAM_MAPS", "DEFAULT_HISTOGRAM_MAP", "histogram_width", "sqrt_histograms"]
