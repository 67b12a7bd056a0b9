"""Tuning the pipeline's parameters against the simulator's per-point truth (cli/tune_pipeline.py; evaluation only:
the truth scores the clusters, it never reaches the pipeline, which sees the noisy cloud alone).

A scene is scored on the objects the clean camera frame shows (at least MIN_VISIBLE_POINTS of them inside the
REFERENCE crop, the base config's: a candidate whose crop cuts an object must lose it, not stop being asked for
it). A visible object is found when it is the majority of exactly one cluster, that cluster is at least
MIN_PURITY that object and holds at least MIN_COVERAGE of the object's points in the noisy cloud. An extra
cluster is one that is mostly no visible object (table, robot, noise). The quality of a set of scenes, in points
out of 100, is the share found, less EXTRA_COST objects per extra cluster, less CENTROID_COST_PER_MM per mm of
mean centroid error of the found ones (against the clean visible surface's centroid, what a pick aims at).

Time per cloud is measured but, by default, not part of the objective: a measured time differs from run to run,
and a sampler fed it would not repeat its trials for a given seed (time_weight_per_ms > 0 trades reproducibility
for speed). The trade-off is shown instead (plot_tradeoff) and the ms of every trial kept.
"""
import dataclasses
import math
import statistics
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import yaml

from ..atomic import atomic_write, atomic_write_text
from ..perception.config import ConfigError, PassthroughLimit, PipelineConfig
from ..perception.pipeline import PerceptionPipeline
from ..validation import InputError
from .clusters import score_clusters
from .recognition import crop_mask, visible_objects

MIN_VISIBLE_POINTS = 30     # clean points an object needs inside the reference crop to be asked for
MIN_PURITY = 0.9            # a found object's cluster is at least this share that object ...
MIN_COVERAGE = 0.5          # ... and holds at least this share of the object's points
EXTRA_COST = 0.5            # an extra cluster costs half a missed object (a wasted pick or an "unknown" label)
CENTROID_COST_PER_MM = 0.1  # 10 mm of mean centroid error costs 1 point: finding objects comes first


class TuningError(InputError):
    """The tuning cannot run (optuna missing, no scene, no completed trial); the message says what to do."""


# --- scenes: the noisy cloud for the pipeline, the truth kept beside it ---

@dataclass(frozen=True)
class SceneTruth:
    name: str
    points: np.ndarray                       # (N,4) noisy cloud: the only thing the pipeline is given
    body: np.ndarray                         # (N,) truth: body id of each point (evaluation only)
    body_of: Dict[str, int]                  # visible object -> body id
    visible: Dict[str, Tuple[np.ndarray, int]]  # visible object -> (clean surface centroid (3,), clean points)
    object_points: Dict[str, int]            # visible object -> its points in the noisy cloud, reference crop


def scene_truth(name, noisy, clean, body_names, objects, reference: PipelineConfig) -> SceneTruth:
    """noisy/clean: the frames of one camera pose (RgbdFrame: .points, .body); body_names: body id -> name;
    objects: the scene's object names; reference: the config whose crop says what is on the table."""
    crop = crop_mask(reference)
    visible = visible_objects(clean, body_names, objects, MIN_VISIBLE_POINTS, crop=crop)
    by_name = {v: k for k, v in body_names.items()}
    inside = crop(noisy.points)
    counts = {n: int(np.count_nonzero(inside & (noisy.body == by_name[n]))) for n in visible}
    return SceneTruth(name, noisy.points, np.asarray(noisy.body), {n: by_name[n] for n in visible}, visible, counts)


# --- scoring a pipeline result ---

@dataclass
class SceneScore:
    visible: int = 0
    found: List[str] = field(default_factory=list)
    split: List[str] = field(default_factory=list)     # the majority of several clusters
    merged: List[str] = field(default_factory=list)    # one cluster's majority, but it holds other things too
    partial: List[str] = field(default_factory=list)   # one pure cluster, but less than MIN_COVERAGE of it
    missing: List[str] = field(default_factory=list)   # no cluster's majority (lost, or swallowed by another)
    extra: int = 0
    centroid_errors_m: List[float] = field(default_factory=list)
    seconds: List[float] = field(default_factory=list)  # pipeline time of each cloud

    def merge(self, other: "SceneScore"):
        for f in dataclasses.fields(self):
            value = getattr(other, f.name)
            if isinstance(value, list):
                getattr(self, f.name).extend(value)
        self.visible += other.visible
        self.extra += other.extra
        return self

    @property
    def found_pct(self):
        return 100.0 * len(self.found) / self.visible if self.visible else 0.0

    @property
    def centroid_mm(self):
        return 1000.0 * float(np.mean(self.centroid_errors_m)) if self.centroid_errors_m else float("nan")

    @property
    def ms_per_cloud(self):
        """Median: one slow cloud on a shared machine should not decide between two configs."""
        return 1000.0 * statistics.median(self.seconds) if self.seconds else float("nan")

    def quality(self, time_weight_per_ms=0.0):
        """Points out of 100 (see the module doc); higher is better."""
        if not self.visible:
            return 0.0
        value = 100.0 * (len(self.found) - EXTRA_COST * self.extra) / self.visible
        if self.centroid_errors_m:
            value -= CENTROID_COST_PER_MM * self.centroid_mm
        return value - time_weight_per_ms * (self.ms_per_cloud if self.seconds else 0.0)


def score_scene(result, truth: SceneTruth) -> SceneScore:
    """result: the PipelineResult of truth.points."""
    names = sorted(truth.visible)
    labels = np.zeros(len(truth.body), dtype=np.int64)     # 0: no visible object (table, robot, noise, hidden)
    for k, name in enumerate(names, 1):
        labels[truth.body == truth.body_of[name]] = k
    seg = score_clusters(result, labels, len(names), full_resolution=True)
    score = SceneScore(visible=len(names), extra=sum(1 for c in seg.clusters if c.label <= 0))
    score.split = [names[k - 1] for k in seg.split]
    score.missing = [names[k - 1] for k in seg.missing]
    for k in seg.found_once:
        name, cluster = names[k - 1], next(c for c in seg.clusters if c.label == k)
        if cluster.purity < MIN_PURITY:
            score.merged.append(name)
        elif cluster.label_counts[k] < MIN_COVERAGE * truth.object_points[name]:
            score.partial.append(name)
        else:
            score.found.append(name)
            score.centroid_errors_m.append(float(np.linalg.norm(cluster.centroid - truth.visible[name][0])))
    return score


def evaluate(config: PipelineConfig, scenes: Sequence[SceneTruth], backend=None, repeats=1) -> SceneScore:
    """Run the pipeline on every scene's cloud and score it; backend: a name or a Backend instance. repeats > 1:
    each cloud's time is the fastest of that many runs (on a shared machine the others' load only ever adds
    time; the result itself is the same every run)."""
    pipeline = PerceptionPipeline(config, backend=backend)
    total = SceneScore()
    for truth in scenes:
        result = pipeline.run(truth.points)
        score = score_scene(result, truth)
        seconds = [result.timings["total"]] + [pipeline.run(truth.points).timings["total"]
                                               for _ in range(repeats - 1)]
        score.seconds.append(min(seconds))
        total.merge(score)
    return total


# --- the search space: ranges around the base config, on a grid through its values ---

@dataclass(frozen=True)
class Knob:
    section: str          # the PipelineConfig field holding it
    name: str             # the field of that section
    low: float
    high: float
    step: Optional[float] = None   # floats: the grid (None with integer)
    integer: bool = False
    log: bool = False     # integers spanning decades

    @property
    def key(self):
        return f"{self.section}.{self.name}"


KNOBS = (
    Knob("voxel_grid", "leaf_size_m", 0.004, 0.02, step=0.0005),
    Knob("voxel_grid", "min_points_per_voxel", 1, 8, integer=True),
    Knob("plane", "distance_threshold_m", 0.003, 0.03, step=0.0005),
    Knob("clustering", "cluster_tolerance_m", 0.005, 0.05, step=0.0005),
    Knob("clustering", "min_cluster_size", 1, 200, integer=True, log=True),
    Knob("clustering", "max_cluster_size", 2000, 100000, integer=True, log=True),
)
CROP_SPAN_M = 0.1     # each crop limit is searched this far either side of the base's
CROP_STEP_M = 0.005
PLOT_FLOOR = -20.0    # quality axis of the trade-off plot starts here (lower trials drawn on the edge)


def _grid(base_value, low, high, step):
    """(low, high), widened to hold base_value if need be, on a grid of `step` through base_value: the base
    config is then exactly one of the candidates (it is enqueued as the first trial)."""
    below = max(0, math.floor((base_value - low) / step + 1e-9))
    above = max(0, math.floor((high - base_value) / step + 1e-9))
    return round(base_value - below * step, 6), round(base_value + above * step, 6)


def search_space(base: PipelineConfig, crop_span_m=CROP_SPAN_M) -> Dict[str, dict]:
    """name -> {kind: int|float, low, high, step, log, path}: path says where in the config the value goes
    ((section, field) or ("passthrough", index, "min_m"|"max_m"))."""
    space = {}
    for knob in KNOBS:
        value = getattr(getattr(base, knob.section), knob.name)
        if knob.integer:
            space[knob.key] = dict(kind="int", low=min(int(knob.low), value), high=max(int(knob.high), value),
                                   step=None, log=knob.log, path=(knob.section, knob.name))
        else:
            low, high = _grid(value, knob.low, knob.high, knob.step)
            space[knob.key] = dict(kind="float", low=low, high=high, step=knob.step, log=False,
                                   path=(knob.section, knob.name))
    axes = [limit.axis for limit in base.passthrough]
    for i, limit in enumerate(base.passthrough):
        tag = limit.axis if axes.count(limit.axis) == 1 else f"{limit.axis}{i}"
        for end in ("min_m", "max_m"):
            value = getattr(limit, end)
            low, high = _grid(value, value - crop_span_m, value + crop_span_m, CROP_STEP_M)
            space[f"passthrough.{tag}.{end}"] = dict(kind="float", low=low, high=high, step=CROP_STEP_M, log=False,
                                                     path=("passthrough", i, end))
    return space


def value_at(config: PipelineConfig, path):
    """The value at a search_space path of config."""
    if path[0] == "passthrough":
        return getattr(config.passthrough[path[1]], path[2])
    return getattr(getattr(config, path[0]), path[1])


def base_params(base: PipelineConfig, space) -> Dict[str, float]:
    """The base config's value of every parameter of the space (its trial)."""
    return {name: value_at(base, dim["path"]) for name, dim in space.items()}


def config_of(base: PipelineConfig, space, params) -> PipelineConfig:
    """base with the params of a trial; ConfigError when the combination is invalid (a pruned trial)."""
    sections, limits = {}, [dataclasses.asdict(limit) for limit in base.passthrough]
    for name, value in params.items():
        path = space[name]["path"]
        value = round(value, 6) if isinstance(value, float) else value   # 0.0105, not 0.010499999999999999
        if path[0] == "passthrough":
            limits[path[1]][path[2]] = value
        else:
            sections.setdefault(path[0], {})[path[1]] = value
    changes = {s: dataclasses.replace(getattr(base, s), **values) for s, values in sections.items()}
    changes["passthrough"] = tuple(PassthroughLimit(**limit) for limit in limits)
    return dataclasses.replace(base, **changes)


def suggest(trial, space):
    """An optuna trial's params over the space."""
    params = {}
    for name, dim in space.items():
        if dim["kind"] == "int":
            params[name] = trial.suggest_int(name, dim["low"], dim["high"], log=dim["log"])
        else:
            params[name] = trial.suggest_float(name, dim["low"], dim["high"], step=dim["step"])
    return params


# --- the search ---

@dataclass
class TrialResult:
    number: int
    params: Dict[str, float]
    quality: Optional[float]        # None: pruned (an invalid combination)
    score: Optional[SceneScore]
    config: Optional[PipelineConfig]


def load_optuna():
    try:
        import optuna
    except ImportError:
        raise TuningError("optuna is not installed: apt-get install python3-optuna") from None
    return optuna


def run_search(base: PipelineConfig, scenes, trials, seed=0, backend=None, timeout_s=None, time_weight_per_ms=0.0,
               crop_span_m=CROP_SPAN_M, on_trial=None) -> List[TrialResult]:
    """TPE search (optuna, TPESampler(seed)) maximising quality on `scenes`; trial 0 is the base config itself,
    so the best is never worse than it on these scenes. on_trial(TrialResult) is called after each trial."""
    optuna = load_optuna()
    if not scenes:
        raise TuningError("no scenes to tune on")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = search_space(base, crop_span_m)
    evaluate(base, scenes[:1], backend)   # warm-up (first calls load libraries, fill caches): trial 0 is timed fairly
    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.TPESampler(seed=int(seed)))
    study.enqueue_trial(base_params(base, space))
    results: List[TrialResult] = []

    def objective(trial):
        params = suggest(trial, space)
        try:
            config = config_of(base, space, params)
        except ConfigError:
            results.append(TrialResult(trial.number, params, None, None, None))
        else:
            score = evaluate(config, scenes, backend)
            results.append(TrialResult(trial.number, params, score.quality(time_weight_per_ms), score, config))
        if on_trial is not None:
            on_trial(results[-1])
        if results[-1].quality is None:
            raise optuna.TrialPruned()
        return results[-1].quality

    study.optimize(objective, n_trials=int(trials), timeout=timeout_s, gc_after_trial=False)
    return results


def best_trial(results: Sequence[TrialResult]) -> TrialResult:
    """The highest quality; the earliest of equals (trial 0, the base, wins a tie: no change without a gain)."""
    done = [r for r in results if r.quality is not None]
    if not done:
        raise TuningError("no trial completed (every candidate was an invalid combination)")
    return max(done, key=lambda r: (r.quality, -r.number))


def simplify(base: PipelineConfig, best: TrialResult, scenes, backend=None, time_weight_per_ms=0.0,
             crop_span_m=CROP_SPAN_M) -> Tuple[TrialResult, List[str]]:
    """best with every parameter put back to the base's value that does not lose quality on `scenes` (one at a
    time, in the space's order): the search moves parameters that make no difference (a crop limit beyond the
    table, a size limit no cluster reaches) at random, and such a change is noise, not tuning. Returns (the
    simplified result, the names put back); deterministic, as the quality is."""
    space = search_space(base, crop_span_m)
    original = base_params(base, space)
    current, reverted = best, []
    for name in space:
        if current.params[name] == original[name]:
            continue
        params = dict(current.params, **{name: original[name]})
        try:
            config = config_of(base, space, params)
        except ConfigError:
            continue
        score = evaluate(config, scenes, backend)
        quality = score.quality(time_weight_per_ms)
        if quality >= current.quality:
            current, reverted = TrialResult(best.number, params, quality, score, config), reverted + [name]
    return current, reverted


# --- outputs ---

def config_yaml(config: PipelineConfig, header: str = "") -> str:
    """config as config/perception.yaml lays it out (sections as blocks, the crop limits one per line); loads
    back with PipelineConfig.from_yaml."""
    data = config.to_dict()
    text = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    for key, value in data.items():
        flow = None if key in ("passthrough", "filter_order") else False
        text += yaml.safe_dump({key: value}, sort_keys=False, default_flow_style=flow)
    return text


def write_config(path, config: PipelineConfig, header: str = ""):
    return atomic_write_text(path, config_yaml(config, header))


def pareto_front(points: Sequence[Tuple[float, float]]) -> List[int]:
    """Indices of the (ms, quality) points no other point beats on both (faster or as fast, and better or as
    good), ordered by ms."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], -points[i][1]))
    front, best = [], -math.inf
    for i in order:
        if points[i][1] > best:
            front.append(i)
            best = points[i][1]
    return front


def plot_tradeoff(path, results: Sequence[TrialResult], default: TrialResult, tuned: TrialResult, title=""):
    """Quality against ms per cloud of every completed trial, the Pareto front, default and tuned marked; PNG
    written atomically through matplotlib's Agg canvas (no display, no global backend)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    done = [r for r in results if r.quality is not None]
    xy = [(r.score.ms_per_cloud, r.quality) for r in done]
    # a candidate that shatters the table into hundreds of extra clusters scores far below zero: drawn on the
    # bottom edge (a triangle), so the interesting top of the plot keeps its scale
    floor = min(PLOT_FLOOR, default.quality - 5)
    low = [p for p in xy if p[1] < floor]
    fig = Figure(figsize=(7, 4.5), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.scatter([p[0] for p in xy if p[1] >= floor], [p[1] for p in xy if p[1] >= floor], s=14, color="0.6",
               label="trials")
    if low:
        ax.scatter([p[0] for p in low], [floor] * len(low), s=18, marker="v", color="0.6",
                   label=f"trials below {floor:g}")
    candidates = xy + [(tuned.score.ms_per_cloud, tuned.quality)]   # tuned: the best trial, simplified
    front = [candidates[i] for i in pareto_front(candidates)]
    ax.step([p[0] for p in front], [p[1] for p in front], where="post", color="tab:blue", label="Pareto front")
    for trial, marker, colour, label in ((default, "s", "tab:red", "default"), (tuned, "*", "tab:green", "tuned")):
        ax.scatter([trial.score.ms_per_cloud], [trial.quality], s=120, marker=marker, color=colour, zorder=3,
                   label=f"{label} (trial {trial.number})")
    times = [p[0] for p in candidates]
    if max(times) > 10 * min(times):   # a fine voxel grid can cost 10x: a log axis keeps the fast end readable
        ax.set_xscale("log")
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1, 2, 5)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_ylim(floor - 3, 102)
    ax.set_xlabel("ms per cloud (median over the search scenes)")
    ax.set_ylabel("quality (points out of 100)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png"))
    return path


__all__ = ["SceneTruth", "SceneScore", "TrialResult", "TuningError", "scene_truth", "score_scene", "evaluate",
           "search_space", "base_params", "config_of", "value_at", "run_search", "best_trial", "simplify",
           "config_yaml", "write_config", "pareto_front", "plot_tradeoff", "load_optuna"]
