"""pr2_perception.perception.classifier: training on real pipeline clusters, cross-validation, and the safe model files.

Training data: the default tabletop layout (5 objects of distinct colours) rendered with noise seeds 0, 1, 2, run
through the default pipeline; each cluster is labelled with its ground-truth object (fine in tests) and, to get
enough samples per class for 5-fold cross-validation, also contributes random 85 % subsets of its points.
Load failures are tested on a small model over Gaussian blobs (fast to refit).
"""

import numpy as np
import pytest

from pr2_perception.labels import UNKNOWN_LABEL
from pr2_perception.perception.classifier import (ClassifierError, ObjectClassifier, _kth_distance, histogram_width,
                                                  sqrt_histograms)
from pr2_perception.perception.config import ConfigError

from conftest import SMALL_CONFIG, blobs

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


def test_linear_votes_are_libsvms(tabletop_set):
    """predict_with_confidence counts a linear SVM's one-vs-one votes itself: the same labels as libsvm's predict,
    on samples between the classes too (contested votes), with 3 and 5 classes; other kernels use predict."""
    X, y, config = tabletop_set
    rng = np.random.default_rng(3)
    between = rng.uniform(X.min(axis=0), X.max(axis=0), size=(400, X.shape[1]))
    mixed = 0.5 * (X[rng.integers(len(X), size=400)] + X[rng.integers(len(X), size=400)])
    for keep in (np.isin(y, ["soap", "book", "glue"]), np.ones(len(y), dtype=bool)):
        for kernel in ("linear", "rbf"):
            model = ObjectClassifier(config, kernel=kernel).fit(X[keep], y[keep])
            assert (model.linear_decision_ is not None) == (kernel == "linear")
            for probe in (X, between, mixed):
                labels, _ = model.predict_with_confidence(probe)
                np.testing.assert_array_equal(labels, model.pipeline_.predict(probe))


def test_linear_probabilities_are_libsvms_coupling(tabletop_set):
    """A linear SVM's probabilities come from its decision values and the exact solution of libsvm's pairwise
    coupling: within 5e-3 of its predict_proba (libsvm stops iterating 0.005/k from that solution), on samples
    between the classes too, summing to 1; predict_proba and predict_with_confidence agree."""
    X, y, config = tabletop_set
    rng = np.random.default_rng(4)
    mixed = 0.5 * (X[rng.integers(len(X), size=400)] + X[rng.integers(len(X), size=400)])
    for keep in (np.isin(y, ["soap", "book", "glue"]), np.ones(len(y), dtype=bool)):
        model = ObjectClassifier(config).fit(X[keep], y[keep])
        for probe in (X, mixed):
            ours = model.predict_proba(probe)
            np.testing.assert_allclose(ours, model.pipeline_.predict_proba(probe), rtol=0, atol=5e-3)
            np.testing.assert_allclose(ours.sum(axis=1), 1.0)
            labels, confidence, proba = model.predict_with_confidence(probe, return_proba=True)
            np.testing.assert_array_equal(proba, ours)
            np.testing.assert_array_equal(confidence, ours[np.arange(len(probe)),
                                                           np.searchsorted(model.classes_, labels)])
    assert model.predict_proba(X[:0]).shape == (0, len(model.classes_))


def test_cross_validation_and_confusion(trained, tabletop_set):
    X, y, config = tabletop_set
    scores = ObjectClassifier(config).cross_validate(X, y, folds=5, seed=0)
    assert scores.shape == (5,) and ((scores >= 0) & (scores <= 1)).all() and scores.mean() >= 0.9
    np.testing.assert_array_equal(ObjectClassifier(config).cross_validate(X, y, folds=5, seed=0), scores)
    assert not hasattr(trained, "cv_scores_")  # cross-validation fits copies: the estimator is untouched
    cm = trained.confusion_matrices(X, y)
    assert cm.labels == trained.classes_.tolist() and cm.counts.shape == (5, 5) and cm.counts.sum() == len(y)
    np.testing.assert_allclose(cm.normalised.sum(axis=1), 1)
    with pytest.raises(ValueError, match="samples per class"):
        ObjectClassifier(config).cross_validate(X, y, folds=len(y))


# --- fit / hyper-parameter validation ---

def test_training_set_and_hyper_parameter_checks():
    X, y = blobs()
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
    # the estimator contract: parameters are checked at fit, not in __init__
    for params, message in (({"kernel": "cubic"}, "kernel"), ({"random_state": None}, "random_state"),
                            ({"class_weight": {1: 2.0}}, "JSON"), ({"histogram_map": "log"}, "histogram_map")):
        unfitted = ObjectClassifier(SMALL_CONFIG, **params)
        with pytest.raises(ConfigError, match=message):
            unfitted.fit(X, y)
    with pytest.raises(ClassifierError, match="not fitted"):
        ObjectClassifier(SMALL_CONFIG).predict(X)


def test_histogram_map_takes_square_roots_of_the_bins_only(tabletop_set):
    X, y, config = tabletop_set
    width = histogram_width(config)
    assert width == 3 * config.color_bins + 3 * config.normal_bins == X.shape[1] - 6   # then the 6 shape values
    mapped = sqrt_histograms(X, width)
    np.testing.assert_array_equal(mapped[:, :width], np.sqrt(X[:, :width]))
    np.testing.assert_array_equal(mapped[:, width:], X[:, width:])                    # metres left as they are
    assert mapped is not X and not np.shares_memory(mapped, X)
    sqrt = ObjectClassifier(config).fit(X, y)
    raw = ObjectClassifier(config, histogram_map="none").fit(X, y)
    assert [name for name, _ in sqrt.pipeline_.steps] == ["map", "scale", "svc"]
    assert [name for name, _ in raw.pipeline_.steps] == ["scale", "svc"]             # the seed's pipeline
    np.testing.assert_allclose(sqrt.pipeline_.named_steps["scale"].mean_[:width], np.sqrt(X[:, :width]).mean(0))
    assert (sqrt.predict(X) == y).all() and (raw.predict(X) == y).all()


def test_estimator_contract():
    """scikit-learn's contract: __init__ stores its parameters as given, get/set_params and clone work, fit returns
    self, and what fit learns ends in an underscore and is absent before."""
    from sklearn.base import clone
    X, y = blobs()
    classifier = ObjectClassifier(SMALL_CONFIG, kernel="rbf", C=2, gamma=0.5)
    assert classifier.get_params() == {"feature_config": SMALL_CONFIG, "kernel": "rbf", "C": 2, "gamma": 0.5,
                                       "class_weight": None, "random_state": 0, "novelty_margin": 1.3,
                                       "size_ratio": 1.1, "size_margin_m": 0.01, "histogram_map": "sqrt"}
    assert ObjectClassifier().kernel == "linear"  # one default kernel, the one train_svm.py uses
    copy = clone(classifier).set_params(C=4.0)
    assert copy.C == 4.0 and classifier.C == 2 and copy.kernel == "rbf"
    learned = ("pipeline_", "classes_", "training_X_", "training_y_", "class_trees_", "novelty_threshold_",
               "novelty_neighbour_")
    assert not any(hasattr(classifier, name) for name in learned)
    assert classifier.fit(X, y) is classifier
    assert all(hasattr(classifier, name) for name in learned)
    assert not any(hasattr(copy, name) for name in learned)


def test_novel_clusters_are_told_from_known_ones(trained, tabletop_set):
    """The training clusters are not novel; clusters far from every sample of their predicted class (the training
    set's own features moved by 3 standard deviations) are, and so is one bigger than its class ever was."""
    X, y, config = tabletop_set
    labels = trained.predict(X)
    assert trained.novel(X, labels).mean() < 0.02
    far = X + 3 * trained.pipeline_.named_steps["scale"].scale_
    far[:, -6:] = X[:, -6:]                                                      # same sizes: only unlike
    assert trained.novel(far, trained.predict(far)).mean() > 0.9
    big = X.copy()
    big[:, -6] = trained.max_extents_[labels[0]][0] * 1.5 + 0.05                  # the major extent: a merge
    assert trained.novel(big[:1], labels[:1]).all()
    rejected, confidence = trained.predict_with_confidence(far, reject_novel=True)
    assert (rejected == UNKNOWN_LABEL).mean() > 0.9 and (confidence[rejected == UNKNOWN_LABEL] == 0).all()
    off = ObjectClassifier(config, novelty_margin=0, size_ratio=0).fit(X, y)
    assert not off.novel(far, off.predict(far)).any()


def test_kth_distance_is_the_kd_trees():
    from scipy.spatial import cKDTree
    rng = np.random.default_rng(8)
    samples = rng.normal(size=(300, 96))
    tree = cKDTree(samples)
    for x in rng.normal(size=(20, 96)):
        for k in (1, 2, 6):
            assert _kth_distance(samples, x, k) == pytest.approx(tree.query(x, k=[k])[0][0], rel=1e-12)
    assert _kth_distance(samples[:3], samples[0], 4) == np.inf


def test_novelty_threshold_does_not_shrink_with_more_training_samples():
    """Colour histograms of one object vary along few directions, so the nearest training sample gets nearer as
    captures grow (here two: 400 samples a class put the nearest at half the distance 100 do), and with it a
    nearest-neighbour threshold; a cluster's own sampling noise does not shrink. The k-th neighbour, one more per
    50 samples, keeps the threshold where fewer samples put it."""
    def thresholds(n):
        rng = np.random.default_rng(n)
        plane = rng.uniform(0, 1, size=(3 * n, 2)) + np.repeat([0.0, 2.0, 4.0], n)[:, None]
        X = plane @ np.random.default_rng(0).normal(size=(2, SMALL_CONFIG.n_features))   # a 2-D sheet
        fitted = ObjectClassifier(SMALL_CONFIG, size_ratio=0).fit(X, np.repeat(["soap", "glue", "book"], n))
        return np.array([fitted.novelty_threshold_[label] for label in ("soap", "glue", "book")])

    ratio = thresholds(400) / thresholds(100)      # a 99th percentile is noisy: the mean over the three classes
    assert 0.8 < ratio.mean() < 1.25, ratio         # (the nearest neighbour's: 0.49)


def test_larger_than_trained_allows_a_margin(trained, tabletop_set):
    """An extent a few mm past the class's largest training extent is larger only without a margin; one a margin
    beyond is larger with it too."""
    X, _, _ = tabletop_set
    labels = trained.predict(X[:1])
    x = X[:1].copy()
    x[:, -6] = trained.max_extents_[labels[0]][0] + 0.003
    assert trained.larger_than_trained(x, labels).all()
    assert not trained.larger_than_trained(x, labels, margin_m=0.005).any()
    x[:, -6] += 0.005
    assert trained.larger_than_trained(x, labels, margin_m=0.005).all()
