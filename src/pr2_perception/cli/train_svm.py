"""train_svm.py: fit the ObjectClassifier on a feature_capture training set, report cross-validation the way the
seed's train_svm.py does (scores, accuracy +/- 2 std, accuracy score, feature counts), plot the confusion matrices
next to the model and save it (no pickle). See pr2_perception.training.fit for the measured defaults."""
import argparse
import os
import sys
import time
from typing import Optional, Sequence

import numpy as np

from ..perception.classifier import (DEFAULT_C, DEFAULT_GAMMA, DEFAULT_HISTOGRAM_MAP, DEFAULT_KERNEL, HISTOGRAM_MAPS,
                                     KERNELS, ObjectClassifier)
from ..perception.config import ConfigError
from ..perception.model_file import save_model
from ..resources import results_dir
from ..training.fit import (DEFAULT_MODEL_NAME, SearchGrid, confusion_paths, parse_gamma, plot_confusion, search,
                            valid_rows)

# --search-* defaults, as the comma-separated text the options take
SEARCH_DEFAULTS = {"kernels": "linear,rbf,sigmoid", "C": "0.1,1,10,100", "gamma": "scale,0.001",
                   "color_bins": "32,64", "normal_bins": "16,32", "shape": "on,off"}
from ..training.training_set import DEFAULT_TRAINING_SET_NAME, TrainingSet
from ..validation import InputError
from .options import add_feature_options, feature_config_from_args


def build_parser():
    out = results_dir()
    parser = argparse.ArgumentParser(
        prog="train_svm",
        description="Train the object classifier (scaler + SVM) on a feature_capture training set, report "
                    "k-fold cross-validation and write the model plus confusion-matrix PNGs.")
    parser.add_argument("--training-set", default=str(out / DEFAULT_TRAINING_SET_NAME),
                        help="feature_capture output (default %(default)s)")
    parser.add_argument("--out", default=str(out / DEFAULT_MODEL_NAME),
                        help="model to write (.npz + .json sidecar; default %(default)s)")
    parser.add_argument("--kernel", default=DEFAULT_KERNEL, choices=KERNELS,
                        help="SVM kernel (default %(default)s)")
    parser.add_argument("--C", type=float, default=DEFAULT_C, help="SVM C (default %(default)s)")
    parser.add_argument("--gamma", default=DEFAULT_GAMMA, help="rbf/poly/sigmoid gamma: scale, auto or a number")
    parser.add_argument("--histogram-map", default=DEFAULT_HISTOGRAM_MAP, choices=HISTOGRAM_MAPS,
                        help="sqrt: the SVM sees the square roots of the histogram bins (Hellinger); none: the raw "
                             "bins, as the seed (default %(default)s)")
    parser.add_argument("--folds", type=int, default=5, help="cross-validation folds (default %(default)s)")
    parser.add_argument("--cv-seed", type=int, default=0, help="fold shuffling seed (default %(default)s)")
    parser.add_argument("--no-plots", action="store_true", help="do not write the confusion-matrix PNGs")
    parser.add_argument("--backend", default=None, help="ignored: features are the same numpy code for every backend "
                        "(kept so older command lines still run)")
    add_feature_options(parser, "the training set's own; other values recompute features from its clusters")
    group = parser.add_argument_group("search (--search)")
    group.add_argument("--search", action="store_true", help="grid-search features and SVM, then train the best")
    for name, default in SEARCH_DEFAULTS.items():
        group.add_argument(f"--search-{name.replace('_', '-')}", dest=f"search_{name}", default=default,
                           help=f"comma-separated (default {default})")
    return parser


def main(argv: Optional[Sequence[str]] = None):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    args = build_parser().parse_args(argv)
    try:
        return _train(args)
    except (InputError, OSError) as exc:
        print(f"train_svm: {exc}", file=sys.stderr)
        return 2


def _train(args):
    started = time.perf_counter()
    training_set = TrainingSet.load(args.training_set)
    config = feature_config_from_args(args, training_set.feature_config)
    kernel, C, gamma = args.kernel, args.C, parse_gamma(args.gamma)
    if args.search:
        print(f"search: {args.folds}-fold CV over features and SVM settings")
        grid = SearchGrid.from_strings(**{name: getattr(args, f"search_{name}") for name in SEARCH_DEFAULTS})
        ranked = search(training_set, config, grid, (args.kernel, args.C, parse_gamma(args.gamma)), args.folds,
                        args.cv_seed)
        print(f"\n{'rank':>4}  {'accuracy':>15}  {'kernel':<8}{'C':>7}  {'gamma':<7}{'colour':>7}{'normal':>7}"
              f"{'shape':>6}")
        for rank, c in enumerate(ranked[:10], 1):
            print(f"{rank:>4}  {c.mean:.3f} (+/- {2 * c.std:.3f})  {c.kernel:<8}{c.C:>7g}  {str(c.gamma):<7}"
                  f"{c.feature_config.color_bins:>7}{c.feature_config.normal_bins:>7}"
                  f"{'on' if c.feature_config.include_shape else 'off':>6}")
        best = ranked[0]
        config, kernel, C, gamma = best.feature_config, best.kernel, best.C, best.gamma
        print(f"best: kernel {kernel}, C {C:g}, gamma {gamma}, colour bins {config.color_bins}, normal bins "
              f"{config.normal_bins}, shape {'on' if config.include_shape else 'off'}\n")
    training_set = training_set.with_feature_config(config)
    keep = valid_rows(training_set)
    X, y = training_set.features[keep], training_set.labels[keep]
    try:
        classifier = ObjectClassifier(config, kernel=kernel, C=C, gamma=gamma, histogram_map=args.histogram_map)
        scores = classifier.cross_validate(X, y, folds=args.folds, seed=args.cv_seed)
        matrices = classifier.confusion_matrices(X, y, folds=args.folds, seed=args.cv_seed)
        classifier.fit(X, y)
    except ValueError as exc:  # too few samples or classes, bad hyper-parameter
        raise ConfigError(str(exc)) from None
    accuracy_score = float(np.trace(matrices.counts)) / max(int(matrices.counts.sum()), 1)
    view_accuracy = held_out_view_accuracy(y, matrices.predicted, training_set.partial[keep])
    save_model(args.out, classifier, {"folds": int(args.folds), "seed": int(args.cv_seed),
                                      "scores": [float(s) for s in scores]})
    plots = []
    if not args.no_plots:
        counts_png, normalised_png = confusion_paths(args.out)
        plots.append(plot_confusion(counts_png, matrices.labels, matrices.counts,
                                    "Confusion matrix, without normalization", "d"))
        plots.append(plot_confusion(normalised_png, matrices.labels, matrices.normalised,
                                    "Normalized confusion matrix", ".2f"))
    _report(training_set, keep, classifier, scores, accuracy_score, view_accuracy, args, plots,
            time.perf_counter() - started)
    return 0


def held_out_view_accuracy(labels, predicted, partial):
    """{"full": (correct, n), "partial": (correct, n)} of the cross-validated predictions: each sample is labelled
    by a model fitted without it, so the partial views' figure is accuracy on held-out partly hidden views."""
    right = np.asarray(labels) == np.asarray(predicted)
    partial = np.asarray(partial, dtype=bool)
    return {"full": (int(right[~partial].sum()), int((~partial).sum())),
            "partial": (int(right[partial].sum()), int(partial.sum()))}


def _fraction(pair):
    correct, n = pair
    return f"{correct / n:.3f} ({correct}/{n})" if n else "none in the training set"


def _report(training_set, keep, classifier, scores, accuracy_score, view_accuracy, args, plots, elapsed):
    config, hp = classifier.features_, classifier.hyper_parameters
    rows = [
        ("Features in Training Set", f"{len(training_set)}"),
        ("Invalid Features in Training Set", f"{int((~keep).sum())}"),
        ("Scores", "[" + " ".join(f"{s:.3f}" for s in scores) + "]"),
        ("Accuracy", f"{scores.mean():.3f} (+/- {2 * scores.std():.3f})"),
        ("Accuracy Score", f"{accuracy_score:.3f}"),
        ("Held-out Full Views", _fraction(view_accuracy["full"])),
        ("Held-out Partial Views", _fraction(view_accuracy["partial"])),
        ("SVM", f"{hp['kernel']}, C {hp['C']:g}" + (f", gamma {hp['gamma']}" if hp["kernel"] != "linear" else "")
         + f", histogram map {hp['histogram_map']}"),
        ("Features", f"{config.n_features}: {'HSV' if config.using_hsv else 'RGB'} {config.color_bins} bins, "
                     f"normals {config.normal_bins} bins, shape {'on' if config.include_shape else 'off'}"),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"| {'Parameters':<{width}} | Values |")
    print(f"|{'-' * (width + 2)}|--------|")
    for name, value in rows:
        print(f"| {name:<{width}} | {value} |")
    print(f"\n{'model':<16}{'samples':>8}{'invalid captures':>18}{'failed':>8}")
    for model, n, bad, failed in training_set.summary_rows():
        print(f"{model:<16}{n:>8}{bad:>18}{failed:>8}")
    print(f"\nmodel -> {args.out}" + "".join(f"\nplot  -> {p}" for p in plots))
    print(f"{args.folds}-fold CV, fit and save in {elapsed:.1f} s")
