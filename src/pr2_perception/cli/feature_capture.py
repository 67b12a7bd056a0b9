"""feature_capture.py: capture labelled training features (pr2_perception.training.capture), through the pr2_sim
node's training services or --in-process."""
import argparse
import os
import sys
import time
from typing import Optional, Sequence

from ..perception.config import ConfigError, PipelineConfig
from ..resources import config_path, results_dir
from ..training.capture import (DEFAULT_FEATURES, DEFAULT_MAX_TRIES, CaptureError, CaptureSettings,
                                capture_training_set, read_model_names)
from ..training.training_set import DEFAULT_TRAINING_SET_NAME
from ..validation import InputError
from .options import add_feature_options, feature_config_from_args, without_ros_arguments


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
    parser.add_argument("--captures", type=int, default=CaptureSettings.captures,
                        help="valid samples per model (default %(default)s)")
    parser.add_argument("--max-tries", type=int, default=DEFAULT_MAX_TRIES,
                        help="attempts per capture before giving it up (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="in-process: orientations and noise (default 0)")
    parser.add_argument("--partial-fraction", type=float, default=CaptureSettings.partial_fraction,
                        help="share of captures that are partly hidden views: the bottom or one side of the object "
                             "cut away, as an object in front leaves it (default %(default)s)")
    parser.add_argument("--out", default=str(default_out),
                        help="training set to write (.npz; default %(default)s)")
    parser.add_argument("--in-process", action="store_true", help="capture with a pybullet simulator in this "
                        "process (no ROS master needed)")
    parser.add_argument("--jobs", type=int, default=1, metavar="N",
                        help="in-process: capture in N processes (same result as 1; default 1)")
    parser.add_argument("--pipeline-config", metavar="YAML",
                        help="run-time pipeline config whose filters the training clouds go through "
                             "(default config/perception.yaml)")
    parser.add_argument("--sim-ns", default="/pr2_sim", help="ROS: namespace of the simulator's services")
    parser.add_argument("--timeout", type=float, default=30.0, help="ROS: seconds to wait for the services")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_feature_options(parser, "HSV, 32 colour and 32 normal bins, 3 cm normal radius, shape descriptor on")
    return parser


def settings_from_args(args) -> CaptureSettings:
    models = read_model_names(args.models or [str(config_path("pick_list_3.yaml"))])
    pipeline = PipelineConfig.from_yaml(args.pipeline_config or config_path("perception.yaml"))
    return CaptureSettings(models=tuple(models), captures=args.captures, max_tries=args.max_tries, seed=args.seed,
                           partial_fraction=args.partial_fraction, models_dirs=tuple(args.models_dir),
                           pipeline_config=pipeline,
                           feature_config=feature_config_from_args(args, DEFAULT_FEATURES))


def main(argv: Optional[Sequence[str]] = None):
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # repeatable normals; parallelism is --jobs
    args = build_parser().parse_args(without_ros_arguments(sys.argv[1:] if argv is None else argv))
    try:
        settings = settings_from_args(args)
        if args.jobs < 1 or (args.jobs > 1 and not args.in_process):
            raise ConfigError("--jobs N > 1 needs --in-process (the ROS simulator is one process)")
        if not args.out.endswith(".npz"):
            raise ConfigError(f"--out {args.out}: the training set is an .npz file")
        source = None
        if not args.in_process:
            from ..ros.training_client import RosServiceSource, start_client_node
            start_client_node("feature_capture")
            source = RosServiceSource(args.sim_ns, args.timeout)
        started = time.perf_counter()
        training_set = capture_training_set(settings, jobs=args.jobs, source=source, progress=not args.no_progress)
        elapsed = time.perf_counter() - started
        path = training_set.save(args.out)
    except (InputError, CaptureError, OSError) as exc:
        print(f"feature_capture: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("feature_capture: interrupted; nothing written", file=sys.stderr)
        return 130
    print(f"{'model':<16}{'samples':>8}{'invalid':>9}{'failed':>8}")
    for model, n, bad, failed in training_set.summary_rows():
        print(f"{model:<16}{n:>8}{bad:>9}{failed:>8}")
    print(f"{len(training_set)} samples of {len(settings.models)} models ({int(training_set.partial.sum())} "
          f"partly hidden views) in {elapsed:.1f} s "
          f"({len(training_set) / max(elapsed, 1e-9):.1f} samples/s, jobs {args.jobs}); "
          f"{training_set.feature_config.n_features} features each -> {path}")
    empty = [m for m, n, _, _ in training_set.summary_rows() if n == 0]
    if empty:
        print(f"feature_capture: no valid sample of {', '.join(empty)}", file=sys.stderr)
        return 1
    return 0
