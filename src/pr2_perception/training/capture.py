"""feature_capture: spawn each model alone in front of the head camera at random orientations, capture, turn each
cloud into the run-time cluster and its features, and write the labelled training set (training.TrainingSet).

Two sources of clouds:
- ROS (default, as the seed): the pr2_sim node started by launch/training.launch, through /pr2_sim/spawn_model,
  /pr2_sim/capture_sample and /pr2_sim/delete_model; orientations and noise come from the node's own seed.
- in-process (--in-process): a pybullet Simulator inside this process (no ROS master), or one per worker process
  with --jobs N. Every attempt of every (model, capture) draws its orientation and sensor noise from its own
  generator, SeedSequence([seed, crc32(model), capture, attempt]), so the training set depends on --seed only:
  not on --jobs, on scheduling, or on which other models are captured.

An invalid sample (empty cloud, no cluster left after filtering) is counted and retried with a new orientation, up
to --max-tries attempts per capture (20, as the seed); a capture that never succeeds is counted as failed.
"""
import dataclasses
import multiprocessing
import os
import sys
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ..compute_threads import single_threaded
from ..manipulation.pick_list import read_pick_list
from ..perception.config import ConfigError, PipelineConfig
from ..perception.features import FeatureConfig
from ..sim.camera_config import CameraConfig
from ..validation import Checked, spec
from .samples import SampleExtractor
from .training_set import TrainingSet

# the feature defaults of the training scripts: the seed's HSV 32-bin colour and 32-bin normal histograms plus the
# PCA shape descriptor. Measured on the eight built-in objects: 5-fold CV 1.000 with and without shape at 50
# captures per object; with 3-5 captures per object, tested on another seed's captures, shape on is better in every
# one of 36 bins/kernel/captures combinations (linear, 5 captures: 0.946 against 0.931), and with linear at 10-50
# captures equal or better (50: 0.998 against 0.995).
DEFAULT_FEATURES = FeatureConfig(include_shape=True)
DEFAULT_MAX_TRIES = 20
TASKS_PER_JOB = 4  # (model, capture) pairs per work item of a --jobs worker


class CaptureError(RuntimeError):
    """The simulator cannot be reached or refuses a request (unknown model): capture cannot go on."""


@dataclass(frozen=True)
class CaptureSettings(Checked):
    error = ConfigError

    models: Tuple[str, ...] = spec(nonempty=True)
    # valid samples wanted per model: 100 told the look-alike pair apart in partly hidden views where 50 missed
    # 3-4 in 50 (bench/novel_objects_bench.py); 150 was no better
    captures: int = spec(100, ge=1)
    max_tries: int = spec(DEFAULT_MAX_TRIES, ge=1)    # attempts per capture before it counts as failed
    seed: int = spec(0, ge=0)
    models_dirs: Tuple[str, ...] = ()
    camera: CameraConfig = CameraConfig()    # in-process only: the run-time camera (640x480, noise on)
    pipeline_config: PipelineConfig = PipelineConfig()
    feature_config: FeatureConfig = DEFAULT_FEATURES
    # the share of captures that are partly hidden views (partial_view): at run time objects stand behind others
    partial_fraction: float = spec(0.3, ge=0, le=1)


@dataclass
class Sample:
    model: str
    index: int
    features: Optional[np.ndarray]           # None: every attempt was invalid (a failed capture)
    cluster: Optional[np.ndarray]
    invalid: int = 0                         # invalid attempts before the valid one (or all of them)
    reasons: List[str] = field(default_factory=list)
    partial: bool = False                    # a partly hidden view


def attempt_seed(seed, model, capture, attempt):
    """The generator seed of one attempt: a function of (seed, model name, capture index, attempt) only."""
    return np.random.SeedSequence([int(seed), zlib.crc32(model.encode("utf-8")), int(capture), int(attempt)])


def read_model_names(specs: Sequence[str]) -> List[str]:
    """Model names from names (comma-separated allowed) and/or pick-list YAML files, in order, without repeats. An
    argument is a file when it ends in .yaml/.yml or is an existing file."""
    names = []
    for spec_ in specs:
        spec_ = str(spec_)
        if spec_.endswith((".yaml", ".yml")) or os.path.isfile(spec_):
            names.extend(item.name for item in read_pick_list(spec_))
        elif spec_.strip():
            names.extend(n for n in spec_.split(",") if n.strip())
    names = [n.strip() for n in names]
    if not names:
        raise ConfigError("no model names given")
    return list(dict.fromkeys(names))


# --- capture ---

def partial_view(cluster, rng, min_points=8, keep=(0.4, 0.85)):
    """The cluster as an occluder would leave it: the points on one side of a cut, which hides its lower part (an
    object standing in front) or one side; the kept share of points is drawn from `keep`. None when too few would
    be left. The cut is made on the downsampled cluster, so the kept voxels are exactly those a partly hidden
    object gives at run time (their normals come from the neighbours left, as they would)."""
    xyz = cluster[:, :3].astype(np.float64)
    if rng.random() < 0.5:
        values = xyz[:, 2]                          # the bottom hidden
        share = rng.uniform(*keep)
        kept = values >= np.quantile(values, 1.0 - share)
    else:
        angle = rng.uniform(0, 2 * np.pi)           # a side hidden
        values = xyz[:, :2] @ np.array([np.cos(angle), np.sin(angle)])
        kept = values <= np.quantile(values, rng.uniform(*keep))
    return cluster[kept] if kept.sum() >= min_points else None


def capture_one(source, extractor, model, index, seed, max_tries, partial_fraction=0.0) -> Sample:
    sample = Sample(model, index, None, None)
    for attempt in range(max_tries):
        rng = np.random.default_rng(attempt_seed(seed, model, index, attempt))
        partial = rng.random() < partial_fraction   # drawn first: the same captures are partial for any jobs
        points = source.capture(model, rng)
        cluster, why = extractor.cluster(points)
        if cluster is not None and partial:
            cluster = partial_view(cluster, rng, extractor.pipeline_config.clustering.min_cluster_size)
            why = "too few points left in the partial view" if cluster is None else None
        if cluster is not None:
            features = extractor.features(cluster)
            if np.isfinite(features).all():
                sample.features, sample.cluster, sample.partial = features, cluster, partial
                return sample
            why = "non-finite features"
        sample.invalid += 1
        sample.reasons.append(why)
    return sample


_WORKER = None  # (source, extractor, settings) of a worker process
_LIMITS = None


def _in_process_source(settings):
    from ..sim.training_source import InProcessSource  # pybullet only when capturing in-process
    return InProcessSource(settings.models_dirs, settings.camera)


def _init_worker(settings):
    global _WORKER, _LIMITS
    _LIMITS = single_threaded()  # for the worker's lifetime
    _WORKER = (_in_process_source(settings),
               SampleExtractor(settings.pipeline_config, settings.feature_config), settings)


def _run_tasks(tasks):
    source, extractor, settings = _WORKER
    return [capture_one(source, extractor, model, index, settings.seed, settings.max_tries,
                        settings.partial_fraction)
            for model, index in tasks]


def capture_training_set(settings: CaptureSettings, jobs=1, source=None, progress=True,
                         log=None) -> TrainingSet:
    """Capture settings.captures samples of every model. source: a cloud source for jobs == 1 (default: an
    InProcessSource); jobs > 1 always captures in-process, one Simulator per worker process. The result is the
    same for any jobs (in-process)."""
    if jobs > 1 and source is not None:
        raise ValueError("jobs > 1 captures in-process: pass no source")
    log = log or (lambda message: print(message, file=sys.stderr))
    extractor = SampleExtractor(settings.pipeline_config, settings.feature_config)
    tasks = [(m, i) for m in settings.models for i in range(settings.captures)]
    samples = {}
    bar = _progress_bar(len(tasks), progress)
    counter = _Counter(bar, log)
    try:
        if jobs > 1:
            from ..sim.training_source import check_models
            check_models(settings.models, settings.models_dirs)
            _capture_parallel(settings, tasks, jobs, samples, counter)
        else:
            own = source is None
            source = source or _in_process_source(settings)
            try:
                source.check_models(settings.models)
                with single_threaded():
                    _capture_sequential(source, extractor, settings, samples, counter)
            finally:
                if own:
                    source.close()
    finally:
        if bar is not None:
            bar.close()
    return _assemble(settings, extractor, [samples[t] for t in tasks], source_name(source, jobs))


class _Counter:
    """Progress: the bar (or None) and a log line per failed capture."""

    def __init__(self, bar, log):
        self.bar, self.log, self.invalid = bar, log, 0

    def __call__(self, sample):
        self.invalid += sample.invalid
        if sample.features is None:
            self.log(f"feature_capture: {sample.model} capture {sample.index}: no valid sample in "
                     f"{sample.invalid} tries ({sample.reasons[-1]})")
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(invalid=self.invalid, refresh=False)


def _capture_sequential(source, extractor, settings, samples, tick):
    for model in settings.models:
        for index in range(settings.captures):
            sample = capture_one(source, extractor, model, index, settings.seed, settings.max_tries,
                                 settings.partial_fraction)
            samples[(model, index)] = sample
            tick(sample)
        source.end_model()


def _capture_parallel(settings, tasks, jobs, samples, tick):
    # spawn, not fork: each worker starts clean (no inherited pybullet client or OpenMP threads). A worker that
    # dies (say its initializer failed) breaks the pool with an error, rather than being respawned forever
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=_init_worker, initargs=(settings,)) as pool:
        futures = [pool.submit(_run_tasks, tasks[i:i + TASKS_PER_JOB]) for i in range(0, len(tasks), TASKS_PER_JOB)]
        try:
            for future in as_completed(futures):
                for sample in future.result():
                    samples[(sample.model, sample.index)] = sample
                    tick(sample)
        except BrokenProcessPool as exc:
            raise CaptureError(f"a capture worker process died: {exc}") from None
        finally:
            for future in futures:
                future.cancel()


def source_name(source, jobs):
    return "in-process" if source is None or jobs > 1 else getattr(source, "name", type(source).__name__)


def _progress_bar(total, enabled):
    if not enabled:
        return None
    from tqdm import tqdm
    return tqdm(total=total, unit="sample", desc="capture", file=sys.stderr, dynamic_ncols=True)


def _assemble(settings, extractor, samples, source) -> TrainingSet:
    good = [s for s in samples if s.features is not None]
    models = list(settings.models)
    count = {m: 0 for m in models}
    bad = {m: 0 for m in models}
    failed = {m: 0 for m in models}
    for s in samples:
        bad[s.model] += s.invalid
        if s.features is None:
            failed[s.model] += 1
        else:
            count[s.model] += 1
    config = settings.feature_config
    info = {
        "source": source, "captures_per_object": settings.captures, "max_tries": settings.max_tries,
        "models_dirs": [os.path.abspath(d) for d in settings.models_dirs], "backend": extractor.backend_name,
        "camera": dataclasses.asdict(settings.camera) if source == "in-process" else None,
        "pipeline_config": extractor.pipeline_config.to_dict(),
        "seed_scheme": "in-process: SeedSequence([seed, crc32(model), capture, attempt]) per attempt"
                       if source == "in-process" else "the pr2_sim node's ~seed",
    }
    return TrainingSet(
        features=np.array([s.features for s in good]).reshape(-1, config.n_features),
        labels=np.array([s.model for s in good], dtype=str), feature_config=config, models=models,
        model_counts=[count[m] for m in models], invalid_counts=[bad[m] for m in models],
        failed_captures=[failed[m] for m in models], seed=settings.seed, settings=info,
        clusters=[s.cluster for s in good], partial=[s.partial for s in good])
