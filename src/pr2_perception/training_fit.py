"""train_svm: fit the ObjectClassifier on a feature_capture training set, report cross-validation the way the seed's
train_svm.py does (scores, accuracy +/- 2 std, accuracy score, feature counts), plot the confusion matrices next to
the model and save it (ObjectClassifier.save: .npz + .json, no pickle).

Defaults, measured on the eight built-in objects (config/pick_list_3.yaml): a linear SVM, C = 1. At 50 captures
per object linear and the seed's sigmoid both reach 5-fold CV accuracy 1.000 (linear gives the same for C from
0.01 to 100) and RBF (gamma = scale, C 1-100) 0.988. With 5 captures per object, tested on captures of another
seed, linear scores 0.946, sigmoid 0.955, RBF 0.748: RBF needs far more data with these 198 histogram features.
Sigmoid is not a positive semi-definite kernel (libsvm's optimum is not guaranteed) and is no better once there
are 10 or more captures per object, so linear is the default.

--search: a small grid over features (colour bins, normal bins, shape on/off; recomputed from the clusters the
training set stores) and SVM (kernel, C, gamma), ranked by mean k-fold accuracy; the best is then fitted and saved.
"""
import argparse
import dataclasses
import itertools
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from .classifier import ObjectClassifier
from .config import ConfigError
from .training import (DEFAULT_MODEL_NAME, DEFAULT_TRAINING_SET_NAME, TrainingSet, TrainingSetError,
                       add_feature_options, atomic_write, feature_config_from_args, results_dir)

DEFAULT_KERNEL = "linear"
DEFAULT_C = 1.0
DEFAULT_GAMMA = "scale"
SEARCH_DEFAULTS = {"kernels": "linear,rbf,sigmoid", "C": "0.1,1,10,100", "gamma": "scale,0.001",
                   "color_bins": "32,64", "normal_bins": "16,32", "shape": "on,off"}


@dataclass
class Candidate:
    feature_config: object
    kernel: str
    C: float
    gamma: object
    scores: np.ndarray

    @property
    def mean(self):
        return float(np.mean(self.scores))

    @property
    def std(self):
        return float(np.std(self.scores))


def parse_gamma(text):
    text = str(text).strip()
    if text in ("scale", "auto"):
        return text
    try:
        value = float(text)
    except ValueError:
        raise ConfigError(f"gamma = {text!r}: expected scale, auto or a number > 0") from None
    if not value > 0:
        raise ConfigError(f"gamma = {text!r}: must be > 0")
    return value


def _list(text, convert, what):
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise ConfigError(f"--search-{what}: empty list")
    try:
        return [convert(t) for t in items]
    except ValueError as exc:
        raise ConfigError(f"--search-{what}: {exc}") from None


def _on_off(text):
    if text.lower() in ("on", "true", "yes", "1"):
        return True
    if text.lower() in ("off", "false", "no", "0"):
        return False
    raise ValueError(f"{text!r}: expected on or off")


def valid_rows(training_set):
    """Mask of the feature rows that are all finite (the seed's "invalid features" are the others)."""
    return np.isfinite(training_set.features).all(axis=1)


def search(training_set, base_config, args, folds, seed, backend="auto", log=print):
    """Grid over feature variants x SVM settings; Candidates best first (ties keep grid order, which starts at the
    current settings). Scores come from a plain scaler + SVC (no probability calibration: same predictions,
    5x faster)."""
    from sklearn.model_selection import StratifiedKFold, cross_val_score
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    color = _list(args.search_color_bins, int, "color-bins")
    normal = _list(args.search_normal_bins, int, "normal-bins")
    shape = _list(args.search_shape, _on_off, "shape")
    kernels = _list(args.search_kernels, str, "kernels")
    cs = _list(args.search_C, float, "C")
    gammas = _list(args.search_gamma, parse_gamma, "gamma")
    # the current settings first, so a tie keeps them
    color.sort(key=lambda v: v != base_config.color_bins)
    normal.sort(key=lambda v: v != base_config.normal_bins)
    shape.sort(key=lambda v: v != base_config.include_shape)
    svms = [(k, c, g if k != "linear" else "scale") for k in kernels for c in cs
            for g in (gammas if k != "linear" else ["scale"])]
    svms.sort(key=lambda svm: (svm[1] != args.C, svm[2] != parse_gamma(args.gamma)))  # stable: kernel order kept
    svms.sort(key=lambda svm: svm[0] != args.kernel)
    svms = list(dict.fromkeys(svms))
    cv = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
    candidates = []
    for cb, nb, sh in itertools.product(color, normal, shape):
        config = dataclasses.replace(base_config, color_bins=cb, normal_bins=nb, include_shape=sh)
        variant = training_set.with_feature_config(config, backend)
        keep = valid_rows(variant)
        X, y = variant.features[keep], variant.labels[keep]
        for kernel, C, gamma in svms:
            model = Pipeline([("scale", StandardScaler()), ("svc", SVC(kernel=kernel, C=C, gamma=gamma))])
            candidates.append(Candidate(config, kernel, C, gamma, cross_val_score(model, X, y, cv=cv)))
        log(f"  searched colour bins {cb}, normal bins {nb}, shape {'on' if sh else 'off'}: best "
            f"{max(c.mean for c in candidates[-len(svms):]):.3f}")
    order = sorted(range(len(candidates)), key=lambda i: (-round(candidates[i].mean, 9),
                                                          round(candidates[i].std, 9), i))
    return [candidates[i] for i in order]


def plot_confusion(path, labels, matrix, title, fmt):
    """Write a confusion-matrix PNG atomically (matplotlib's Agg canvas: no display, no global backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(labels)
    fig = Figure(figsize=(1.0 + 0.75 * n, 0.8 + 0.7 * n), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    image = ax.imshow(matrix, interpolation="nearest", cmap="Blues", vmin=0)
    fig.colorbar(image, ax=ax)
    ax.set_title(title)
    ax.set_xticks(range(n))
    ax.set_xticklabels(labels, rotation=45, ha="right")
    ax.set_yticks(range(n))
    ax.set_yticklabels(labels)
    threshold = matrix.max() / 2.0 if matrix.size else 0
    for i, j in itertools.product(range(n), range(n)):
        ax.text(j, i, format(matrix[i, j], fmt), ha="center", va="center",
                color="white" if matrix[i, j] > threshold else "black", fontsize=8)
    ax.set_ylabel("True label")
    ax.set_xlabel("Predicted label")
    fig.tight_layout()
    atomic_write(Path(path), lambda f: fig.savefig(f, format="png"))
    return path


def confusion_paths(model_path):
    model_path = Path(model_path)
    return (model_path.with_name(model_path.stem + "_confusion.png"),
            model_path.with_name(model_path.stem + "_confusion_normalised.png"))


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
    parser.add_argument("--kernel", default=DEFAULT_KERNEL, choices=("linear", "rbf", "poly", "sigmoid"),
                        help="SVM kernel (default %(default)s)")
    parser.add_argument("--C", type=float, default=DEFAULT_C, help="SVM C (default %(default)s)")
    parser.add_argument("--gamma", default=DEFAULT_GAMMA, help="rbf/poly/sigmoid gamma: scale, auto or a number")
    parser.add_argument("--folds", type=int, default=5, help="cross-validation folds (default %(default)s)")
    parser.add_argument("--cv-seed", type=int, default=0, help="fold shuffling seed (default %(default)s)")
    parser.add_argument("--no-plots", action="store_true", help="do not write the confusion-matrix PNGs")
    parser.add_argument("--backend", default=None, help="backend to recompute features with (default: the one "
                        "the training set was captured with)")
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
    except (ConfigError, TrainingSetError, OSError) as exc:
        print(f"train_svm: {exc}", file=sys.stderr)
        return 2


def _train(args):
    started = time.perf_counter()
    training_set = TrainingSet.load(args.training_set)
    backend = args.backend or training_set.settings.get("backend") or "auto"
    config = feature_config_from_args(args, training_set.feature_config)
    kernel, C, gamma = args.kernel, args.C, parse_gamma(args.gamma)
    if args.search:
        print(f"search: {args.folds}-fold CV over features and SVM settings")
        ranked = search(training_set, config, args, args.folds, args.cv_seed, backend)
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
    training_set = training_set.with_feature_config(config, backend)
    keep = valid_rows(training_set)
    X, y = training_set.features[keep], training_set.labels[keep]
    try:
        classifier = ObjectClassifier(config, kernel=kernel, C=C, gamma=gamma)
        scores = classifier.cross_validate(X, y, folds=args.folds, seed=args.cv_seed)
        matrices = classifier.confusion_matrices(X, y, folds=args.folds, seed=args.cv_seed)
        classifier.fit(X, y)
    except ValueError as exc:  # too few samples or classes, bad hyper-parameter
        raise ConfigError(str(exc)) from None
    accuracy_score = float(np.trace(matrices.counts)) / max(int(matrices.counts.sum()), 1)
    classifier.save(args.out)
    plots = []
    if not args.no_plots:
        counts_png, normalised_png = confusion_paths(args.out)
        plots.append(plot_confusion(counts_png, matrices.labels, matrices.counts,
                                    "Confusion matrix, without normalization", "d"))
        plots.append(plot_confusion(normalised_png, matrices.labels, matrices.normalised,
                                    "Normalized confusion matrix", ".2f"))
    _report(training_set, keep, classifier, scores, accuracy_score, args, plots, time.perf_counter() - started)
    return 0


def _report(training_set, keep, classifier, scores, accuracy_score, args, plots, elapsed):
    config, hp = classifier.feature_config, classifier.hyper_parameters
    rows = [
        ("Features in Training Set", f"{len(training_set)}"),
        ("Invalid Features in Training Set", f"{int((~keep).sum())}"),
        ("Scores", "[" + " ".join(f"{s:.3f}" for s in scores) + "]"),
        ("Accuracy", f"{scores.mean():.3f} (+/- {2 * scores.std():.3f})"),
        ("Accuracy Score", f"{accuracy_score:.3f}"),
        ("SVM", f"{hp['kernel']}, C {hp['C']:g}" + (f", gamma {hp['gamma']}" if hp["kernel"] != "linear" else "")),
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
