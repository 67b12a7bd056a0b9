"""Training the ObjectClassifier on a feature_capture training set (train_svm.py): the --search grid and the
confusion-matrix plots; cli/train_svm.py reports cross-validation the way the seed's train_svm.py does and saves
the model (model_file.save_model: .npz + .json, no pickle).

Defaults, measured on the eight built-in objects (config/pick_list_3.yaml): a linear SVM, C = 1. At 50 captures
per object linear and the seed's sigmoid both reach 5-fold CV accuracy 1.000 (linear gives the same for C from
0.01 to 100) and RBF (gamma = scale, C 1-100) 0.988. With 5 captures per object, tested on captures of another
seed, linear scores 0.946, sigmoid 0.955, RBF 0.748: RBF needs far more data with these 198 histogram features.
Sigmoid is not a positive semi-definite kernel (libsvm's optimum is not guaranteed) and is no better once there
are 10 or more captures per object, so linear is the default.

--search: a small grid over features (colour bins, normal bins, shape on/off; recomputed from the clusters the
training set stores) and SVM (kernel, C, gamma), ranked by mean k-fold accuracy; the best is then fitted and saved.
"""
import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from ..perception.config import ConfigError

DEFAULT_MODEL_NAME = "model.npz"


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
        raise ConfigError(f"search {what}: empty list")
    try:
        return [convert(t) for t in items]
    except ValueError as exc:
        raise ConfigError(f"search {what}: {exc}") from None


def _on_off(text):
    if text.lower() in ("on", "true", "yes", "1"):
        return True
    if text.lower() in ("off", "false", "no", "0"):
        return False
    raise ValueError(f"{text!r}: expected on or off")


def valid_rows(training_set):
    """Mask of the feature rows that are all finite (the seed's "invalid features" are the others)."""
    return np.isfinite(training_set.features).all(axis=1)


@dataclass(frozen=True)
class SearchGrid:
    """The values --search tries: features (recomputed from the stored clusters) x SVM settings."""
    kernels: tuple = ("linear", "rbf", "sigmoid")
    C: tuple = (0.1, 1.0, 10.0, 100.0)
    gamma: tuple = ("scale", 0.001)
    color_bins: tuple = (32, 64)
    normal_bins: tuple = (16, 32)
    shape: tuple = (True, False)

    @classmethod
    def from_strings(cls, **texts):
        """From comma-separated option values (train_svm.py --search-*), e.g. kernels="linear,rbf"."""
        convert = {"kernels": str, "C": float, "gamma": parse_gamma, "color_bins": int, "normal_bins": int,
                   "shape": _on_off}
        return cls(**{name: tuple(_list(text, convert[name], name.replace("_", "-"))) for name, text in texts.items()})


def search(training_set, base_config, grid: SearchGrid, current=("linear", 1.0, "scale"), folds=5, seed=0,
           log=print):
    """Every grid point scored by k-fold CV; Candidates best first (by mean, then the smaller spread; ties keep grid
    order, which starts at the current features and `current` (kernel, C, gamma)). Scores come from a plain scaler
    + SVC (no probability calibration: same predictions, 5x faster)."""
    from sklearn.model_selection import StratifiedKFold, cross_val_score
    from sklearn.pipeline import Pipeline
    from sklearn.preprocessing import StandardScaler
    from sklearn.svm import SVC

    kernel0, c0, gamma0 = current
    # the current settings first, so a tie keeps them
    color = sorted(grid.color_bins, key=lambda v: v != base_config.color_bins)
    normal = sorted(grid.normal_bins, key=lambda v: v != base_config.normal_bins)
    shape = sorted(grid.shape, key=lambda v: v != base_config.include_shape)
    svms = [(k, c, g if k != "linear" else "scale") for k in grid.kernels for c in grid.C
            for g in (grid.gamma if k != "linear" else ["scale"])]
    svms.sort(key=lambda svm: (svm[1] != c0, svm[2] != gamma0))  # stable: kernel order kept
    svms.sort(key=lambda svm: svm[0] != kernel0)
    svms = list(dict.fromkeys(svms))
    cv = StratifiedKFold(n_splits=folds, shuffle=True, random_state=seed)
    candidates = []
    for cb, nb, sh in itertools.product(color, normal, shape):
        config = dataclasses.replace(base_config, color_bins=cb, normal_bins=nb, include_shape=sh)
        variant = training_set.with_feature_config(config)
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
