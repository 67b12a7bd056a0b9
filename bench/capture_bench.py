#!/usr/bin/env python3
"""Training-capture throughput: in-process feature_capture (render 640x480 with the original noise model, training
filters + clustering, features) for --jobs 1 and 2, wall clock including the worker processes' start-up.

    python3 bench/capture_bench.py [--captures 25] [--jobs 1 2] [--models config/pick_list_3.yaml]

Prints one row per jobs value: jobs, samples, seconds, samples/s; and whether every run gave the same features
(the result must not depend on --jobs).
"""
import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

import numpy as np  # noqa: E402

from pr2_perception.perception.config import PipelineConfig  # noqa: E402
from pr2_perception.training.capture import CaptureSettings, capture_training_set, read_model_names  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--captures", type=int, default=25, help="captures per model (default %(default)s)")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2], help="jobs values to time (default 1 2)")
    parser.add_argument("--models", nargs="+", default=[os.path.join(HERE, "..", "config", "pick_list_3.yaml")])
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    settings = CaptureSettings(
        models=tuple(read_model_names(args.models)), captures=args.captures, seed=args.seed,
        pipeline_config=PipelineConfig.from_yaml(os.path.join(HERE, "..", "config", "perception.yaml")))
    n = len(settings.models) * settings.captures
    print(f"{len(settings.models)} models x {settings.captures} captures, camera {settings.camera.width}x"
          f"{settings.camera.height} noise {'on' if settings.camera.noise else 'off'}, "
          f"{settings.feature_config.n_features} features, {os.cpu_count()} CPUs")
    print(f"{'jobs':>4}{'samples':>9}{'seconds':>9}{'samples/s':>11}")
    reference = None
    same = True
    for jobs in args.jobs:
        started = time.perf_counter()
        result = capture_training_set(settings, jobs=jobs, progress=False)
        elapsed = time.perf_counter() - started
        print(f"{jobs:>4}{len(result):>9}{elapsed:>9.2f}{len(result) / elapsed:>11.1f}", flush=True)
        if len(result) != n:
            print(f"     ({n - len(result)} captures failed)")
        if reference is None:
            reference = result.features
        else:
            same = same and np.array_equal(reference, result.features)
    print(f"identical features for every jobs value: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
