#!/usr/bin/env python3
"""Pipeline benchmark: per-stage median time and points in/out, for each available backend, on a synthetic
640x480 tabletop frame with the original RoboND noise model (clean cloud + noisy 2 cm voxel centroids).

    OMP_NUM_THREADS=1 python3 bench/pipeline_bench.py [--runs 7] [--config config/perception.yaml] [--seed-config]

Also scores the clusters against the frame's ground truth (objects found as one cluster, lowest purity), so a
faster configuration cannot quietly get worse.
"""
import argparse
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from pr2_perception.perception.backends import available_backends  # noqa: E402
from pr2_perception.perception.config import PipelineConfig  # noqa: E402
from pr2_perception.evaluation.clusters import score_clusters  # noqa: E402
from pr2_perception.perception.pipeline import PerceptionPipeline  # noqa: E402
from pr2_perception.sim.synthetic import render_tabletop  # noqa: E402


def bench(config, backend, frame, runs):
    pipe = PerceptionPipeline(config, backend=backend)
    pipe.run(frame.points)  # warm-up: imports, allocator, KD-tree code paths
    timings, result = [], None
    for _ in range(runs):
        result = pipe.run(frame.points)
        timings.append(result.timings)
    medians = {name: statistics.median(t[name] for t in timings) for name in timings[0]}
    return result, medians


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=7, help="timed runs per backend (default 7, at least 5)")
    parser.add_argument("--config", default=os.path.join(HERE, "..", "config", "perception.yaml"))
    parser.add_argument("--seed-config", action="store_true", help="also time config/perception_seed.yaml")
    parser.add_argument("--frame-seed", type=int, default=0)
    args = parser.parse_args(argv)
    runs = max(args.runs, 5)

    frame = render_tabletop(seed=args.frame_seed)
    configs = [("perception.yaml", PipelineConfig.from_yaml(args.config))]
    if args.seed_config:
        configs.append(("perception_seed.yaml",
                        PipelineConfig.from_yaml(os.path.join(HERE, "..", "config", "perception_seed.yaml"))))
    print(f"frame: {len(frame.points)} points (640x480 synthetic tabletop, {int((frame.labels == -1).sum())} noise),"
          f" {len(frame.objects)} objects; OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')};"
          f" median of {runs} runs")
    for config_name, config in configs:
        for backend in available_backends():
            result, medians = bench(config, backend, frame, runs)
            score = score_clusters(result, frame.labels, len(frame.objects))
            print(f"\n{config_name} / {backend}")
            print(f"  {'stage':<16}{'ms (median)':>12}{'points in':>11}{'points out':>11}")
            n_in = len(frame.points)
            for stage in [s for s in result.stages if s in medians]:
                n_out = len(result.stages[stage])
                if stage == "plane":
                    continue
                print(f"  {stage:<16}{medians[stage] * 1000:>12.1f}{n_in:>11}{n_out:>11}")
                n_in = n_out
            n_table, n_objects = len(result.table), len(result.objects)
            print(f"  {'plane':<16}{medians.get('plane', 0) * 1000:>12.1f}{n_in:>11}"
                  f"{f'{n_table}+{n_objects}':>11}")
            print(f"  {'clustering':<16}{medians.get('clustering', 0) * 1000:>12.1f}{n_objects:>11}"
                  f"{len(result.stages.get('cluster', [])):>11}")
            print(f"  {'total run()':<16}{medians['total'] * 1000:>12.1f}")
            print(f"  objects found as one cluster: {len(score.found_once)}/{score.n_objects}, clusters "
                  f"{len(score.clusters)}, lowest purity {score.min_purity:.3f}"
                  + (f", reason: {result.reason}" if result.reason else ""))


if __name__ == "__main__":
    main()
