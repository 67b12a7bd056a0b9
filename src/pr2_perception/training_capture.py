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
import argparse
import dataclasses
import multiprocessing
import os
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import List, Optional, Sequence

import numpy as np

from .config import ConfigError, PipelineConfig
from .features import FeatureConfig
from .sim.camera import CameraConfig
from .training import (DEFAULT_TRAINING_SET_NAME, SampleExtractor, TrainingSet, add_feature_options, config_path,
                       feature_config_from_args, read_model_names, results_dir)

# the feature defaults of the training scripts: the seed's HSV 32-bin colour and 32-bin normal histograms plus the
# PCA shape descriptor. Measured on the eight built-in objects: 5-fold CV 1.000 with and without shape at 50
# captures per object; with 3-5 captures per object, tested on another seed's captures, shape on is better in every
# one of 36 bins/kernel/captures combinations (linear, 5 captures: 0.946 against 0.931), and with linear at 10-50
# captures equal or better (50: 0.998 against 0.995).
DEFAULT_FEATURES = FeatureConfig(include_shape=True)
DEFAULT_MAX_TRIES = 20
SIM_NAMESPACE = "/pr2_sim"
TASKS_PER_JOB = 4  # (model, capture) pairs per work item of a --jobs worker


class CaptureError(RuntimeError):
    """The simulator cannot be reached or refuses a request (unknown model): capture cannot go on."""


@dataclass(frozen=True)
class CaptureSettings:
    models: tuple
    captures: int = 50                       # valid samples wanted per model
    max_tries: int = DEFAULT_MAX_TRIES       # attempts per capture before it counts as failed
    seed: int = 0
    models_dirs: tuple = ()
    camera: CameraConfig = CameraConfig()    # in-process only: the run-time camera (640x480, noise on)
    pipeline_config: PipelineConfig = PipelineConfig()
    feature_config: FeatureConfig = DEFAULT_FEATURES

    def validate(self):
        if not self.models:
            raise ConfigError("no models to capture")
        if self.captures < 1 or self.max_tries < 1:
            raise ConfigError(f"captures ({self.captures}) and max_tries ({self.max_tries}) must be >= 1")
        if self.seed < 0:
            raise ConfigError(f"seed = {self.seed}: must be >= 0")
        return self


@dataclass
class Sample:
    model: str
    index: int
    features: Optional[np.ndarray]           # None: every attempt was invalid (a failed capture)
    cluster: Optional[np.ndarray]
    invalid: int = 0                         # invalid attempts before the valid one (or all of them)
    reasons: List[str] = field(default_factory=list)


def attempt_seed(seed, model, capture, attempt):
    """The generator seed of one attempt: a function of (seed, model name, capture index, attempt) only."""
    return np.random.SeedSequence([int(seed), zlib.crc32(model.encode("utf-8")), int(capture), int(attempt)])


# --- cloud sources ---

def check_models(models, models_dirs=(), library=None):
    """Raise CaptureError naming the first model in no model library."""
    if library is None:
        from .sim.models import ModelLibrary
        library = ModelLibrary(list(models_dirs))
    known = library.names()
    missing = [m for m in models if m not in known]
    if missing:
        raise CaptureError(f"unknown model {missing[0]!r}; available: {', '.join(known)}")


class InProcessSource:
    """Clouds from a pybullet Simulator in this process: the training world (no floor, no scene)."""
    name = "in-process"

    def __init__(self, models_dirs=(), camera: Optional[CameraConfig] = None):
        from .sim.world import Simulator  # pybullet only when capturing in-process
        self.sim = Simulator(models_dirs=list(models_dirs), camera=camera or CameraConfig(), floor=False)

    def check_models(self, models):
        check_models(models, library=self.sim.library)

    def capture(self, model, rng):
        self.sim.rng = rng  # the sensor noise of this attempt comes from its own generator too
        self.sim.spawn_model(model, rng=rng)
        return self.sim.capture_sample().points

    def end_model(self):
        self.sim.delete_model()

    def close(self):
        self.sim.close()


class RosServiceSource:
    """Clouds from the pr2_sim node's training services (launch/training.launch). rng is not used: the node
    draws orientations and noise from its own seed."""
    name = "ros"

    def __init__(self, namespace=SIM_NAMESPACE, timeout_s=30.0):
        import rospy
        from .srv import CaptureSample, DeleteModel, SpawnModel
        proxies = {}
        for name, kind in (("spawn_model", SpawnModel), ("capture_sample", CaptureSample),
                           ("delete_model", DeleteModel)):
            service = f"{namespace.rstrip('/')}/{name}"
            try:
                rospy.wait_for_service(service, timeout=timeout_s)
            except rospy.ROSException:
                raise CaptureError(f"service {service} not available after {timeout_s:.0f} s: "
                                   "is `roslaunch pr2_perception training.launch` running?") from None
            proxies[name] = rospy.ServiceProxy(service, kind)
        self._spawn, self._capture, self._delete = (proxies[n] for n in ("spawn_model", "capture_sample",
                                                                         "delete_model"))

    def check_models(self, models):
        pass  # the node refuses unknown models at spawn_model

    def capture(self, model, rng=None):
        import rospy
        from .cloud import cloud_msg_to_array
        try:
            spawned = self._spawn(model)
            if not spawned.success:
                raise CaptureError(f"spawn_model {model!r} failed: {spawned.message}")
            response = self._capture()
        except rospy.ServiceException as exc:  # the node went away or failed
            raise CaptureError(f"simulator service call failed: {exc}") from None
        if not response.success:
            return np.empty((0, 4), dtype=np.float32)  # an invalid sample: retried
        return cloud_msg_to_array(response.cloud)

    def end_model(self):
        import rospy
        try:
            self._delete()
        except rospy.ServiceException as exc:
            raise CaptureError(f"simulator service call failed: {exc}") from None

    def close(self):
        pass


# --- capture ---

def capture_one(source, extractor, model, index, seed, max_tries) -> Sample:
    sample = Sample(model, index, None, None)
    for attempt in range(max_tries):
        points = source.capture(model, np.random.default_rng(attempt_seed(seed, model, index, attempt)))
        cluster, why = extractor.cluster(points)
        if cluster is not None:
            features = extractor.features(cluster)
            if np.isfinite(features).all():
                sample.features, sample.cluster = features, cluster
                return sample
            why = "non-finite features"
        sample.invalid += 1
        sample.reasons.append(why)
    return sample


_WORKER = None  # (source, extractor, settings) of a worker process
_LIMITS = None


def single_threaded():
    """Context that limits BLAS/OpenMP to one thread: a multi-threaded BLAS sums in another order, and the shape
    feature's PCA then differs in the last bits between a parent and a --jobs worker (measured: 1e-15)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - sklearn depends on it
        import contextlib
        return contextlib.nullcontext()
    return threadpool_limits(limits=1)


def _init_worker(settings):
    global _WORKER, _LIMITS
    _LIMITS = single_threaded()  # for the worker's lifetime
    _WORKER = (InProcessSource(settings.models_dirs, settings.camera),
               SampleExtractor(settings.pipeline_config, settings.feature_config), settings)


def _run_tasks(tasks):
    source, extractor, settings = _WORKER
    return [capture_one(source, extractor, model, index, settings.seed, settings.max_tries)
            for model, index in tasks]


def capture_training_set(settings: CaptureSettings, jobs=1, source=None, progress=True,
                         log=None) -> TrainingSet:
    """Capture settings.captures samples of every model. source: a cloud source for jobs == 1 (default: an
    InProcessSource); jobs > 1 always captures in-process, one Simulator per worker process. The result is the
    same for any jobs (in-process)."""
    settings.validate()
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
            check_models(settings.models, settings.models_dirs)
            _capture_parallel(settings, tasks, jobs, samples, counter)
        else:
            own = source is None
            source = source or InProcessSource(settings.models_dirs, settings.camera)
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
            sample = capture_one(source, extractor, model, index, settings.seed, settings.max_tries)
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
        clusters=[s.cluster for s in good])


# --- command line ---

def build_parser():
    default_out = results_dir() / DEFAULT_TRAINING_SET_NAME
    parser = argparse.ArgumentParser(
        prog="feature_capture",
        description="Capture labelled training features: each model alone in front of the head camera at random "
                    "orientations, filtered and clustered like run-time clouds (the seed's feature_capture.py). "
                    "Default: through the pr2_sim services (roslaunch pr2_perception training.launch); "
                    "--in-process: a pybullet simulator in this process, no ROS.")
    parser.add_argument("--models", nargs="+", metavar="NAME|YAML",
                        help="model names and/or pick-list YAML files (object_list: [{name, group}]); "
                             "default: config/pick_list_3.yaml (all eight objects)")
    parser.add_argument("--models-dir", action="append", default=[], metavar="DIR",
                        help="in-process: a model library searched before the built-in one (repeatable)")
    parser.add_argument("--captures", type=int, default=50, help="valid samples per model (default %(default)s)")
    parser.add_argument("--max-tries", type=int, default=DEFAULT_MAX_TRIES,
                        help="attempts per capture before giving it up (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="in-process: orientations and noise (default 0)")
    parser.add_argument("--out", default=str(default_out),
                        help="training set to write (.npz; default %(default)s)")
    parser.add_argument("--in-process", action="store_true", help="capture with a pybullet simulator in this "
                        "process (no ROS master needed)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="in-process: capture in N processes (same result as 1; default 1)")
    parser.add_argument("--pipeline-config", metavar="YAML",
                        help="run-time pipeline config whose filters the training clouds go through "
                             "(default config/perception.yaml)")
    parser.add_argument("--sim-ns", default=SIM_NAMESPACE, help="ROS: namespace of the simulator's services")
    parser.add_argument("--timeout", type=float, default=30.0, help="ROS: seconds to wait for the services")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_feature_options(parser, "HSV, 32 colour and 32 normal bins, 3 cm normal radius, shape descriptor on")
    return parser


def settings_from_args(args) -> CaptureSettings:
    models = read_model_names(args.models or [str(config_path("pick_list_3.yaml") or "pick_list_3.yaml")])
    pipeline_path = args.pipeline_config or config_path("perception.yaml")
    pipeline = PipelineConfig.from_yaml(pipeline_path) if pipeline_path else PipelineConfig()
    return CaptureSettings(models=tuple(models), captures=args.captures, max_tries=args.max_tries, seed=args.seed,
                           models_dirs=tuple(args.models_dir), pipeline_config=pipeline,
                           feature_config=feature_config_from_args(args, DEFAULT_FEATURES)).validate()


def main(argv: Optional[Sequence[str]] = None):
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # repeatable normals; parallelism is --jobs
    if argv is None:
        argv = sys.argv[1:]
        try:  # drop ROS remapping arguments (name:=value) when started by rosrun/roslaunch
            import rospy
            argv = rospy.myargv(sys.argv)[1:]
        except ImportError:
            pass
    args = build_parser().parse_args(argv)
    try:
        settings = settings_from_args(args)
        if args.jobs < 1 or (args.jobs > 1 and not args.in_process):
            raise ConfigError("--jobs N > 1 needs --in-process (the ROS simulator is one process)")
        if not args.out.endswith(".npz"):
            raise ConfigError(f"--out {args.out}: the training set is an .npz file")
        source = None
        if not args.in_process:
            import rospy
            rospy.init_node("feature_capture", disable_signals=True)
            source = RosServiceSource(args.sim_ns, args.timeout)
        started = time.perf_counter()
        training_set = capture_training_set(settings, jobs=args.jobs, source=source, progress=not args.no_progress)
        elapsed = time.perf_counter() - started
        path = training_set.save(args.out)
    except (ConfigError, CaptureError, OSError) as exc:
        print(f"feature_capture: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("feature_capture: interrupted; nothing written", file=sys.stderr)
        return 130
    print(f"{'model':<16}{'samples':>8}{'invalid':>9}{'failed':>8}")
    for model, n, bad, failed in training_set.summary_rows():
        print(f"{model:<16}{n:>8}{bad:>9}{failed:>8}")
    print(f"{len(training_set)} samples of {len(settings.models)} models in {elapsed:.1f} s "
          f"({len(training_set) / max(elapsed, 1e-9):.1f} samples/s, jobs {args.jobs}); "
          f"{training_set.feature_config.n_features} features each -> {path}")
    empty = [m for m, n, _, _ in training_set.summary_rows() if n == 0]
    if empty:
        print(f"feature_capture: no valid sample of {', '.join(empty)}", file=sys.stderr)
        return 1
    return 0
