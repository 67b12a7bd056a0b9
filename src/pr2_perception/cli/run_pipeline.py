"""`run_pipeline`: run the perception pipeline on a synthetic noisy tabletop frame and print what it found."""
import argparse
import sys

import numpy as np

from ..evaluation.clusters import score_clusters
from ..perception.config import ConfigError, PipelineConfig
from ..perception.pipeline import PerceptionPipeline
from ..resources import config_path
from ..sim.synthetic import object_surface_centroid, render_tabletop


def build_parser():
    parser = argparse.ArgumentParser(
        prog="run_pipeline",
        description="Run the tabletop perception pipeline on a synthetic 640x480 RGBD frame with the original "
                    "RoboND noise model, and print the clusters found, scored against the frame's ground truth.")
    parser.add_argument("--config", default=str(config_path("perception.yaml")),
                        help="pipeline YAML (default: %(default)s)")
    parser.add_argument("--backend", choices=("auto", "pcl", "open3d"), default=None,
                        help="override the config's backend")
    parser.add_argument("--seed", type=int, default=0, help="noise seed of the synthetic frame (default 0)")
    parser.add_argument("--no-noise", action="store_true", help="render the frame without sensor noise")
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        config = PipelineConfig.from_yaml(args.config)
    except ConfigError as exc:
        print(f"run_pipeline: {exc}", file=sys.stderr)
        return 2
    pipe = PerceptionPipeline(config, backend=args.backend)
    frame = render_tabletop(noise=not args.no_noise, seed=args.seed)
    result = pipe.run(frame.points)
    score = score_clusters(result, frame.labels, len(frame.objects))

    print(f"backend {pipe.backend.name}, config {args.config}")
    print(f"input {len(frame.points)} points ({int((frame.labels == -1).sum())} noise); "
          + ", ".join(f"{name} {len(cloud)}" for name, cloud in result.stages.items()))
    if result.plane is not None:
        a, b, c, d = result.plane
        print(f"table plane: normal ({a:+.4f}, {b:+.4f}, {c:+.4f}), height {-d / c:.4f} m")
    if result.reason:
        print(f"note: {result.reason}")
    print(f"\n{'cluster':>7} {'points':>6}  {'truth':<9} {'purity':>6}  {'centroid (m)':<26} {'error (mm)':>10}")
    for i, s in enumerate(score.clusters):
        name = frame.objects[s.label - 1].name if s.label > 0 else {0: "table", -1: "noise"}.get(s.label, "other")
        err = (np.linalg.norm(s.centroid - object_surface_centroid(frame, s.label)) * 1000 if s.label > 0
               else float("nan"))
        cx, cy, cz = s.centroid
        print(f"{i:>7} {s.size:>6}  {name:<9} {s.purity:>6.3f}  ({cx:+.3f}, {cy:+.3f}, {cz:+.3f})     {err:>10.1f}")
    print(f"\nobjects: {len(score.found_once)}/{score.n_objects} found as exactly one cluster"
          + (f"; missing or merged: {[frame.objects[o - 1].name for o in score.missing]}" if score.missing else "")
          + (f"; split: {[frame.objects[o - 1].name for o in score.split]}" if score.split else ""))
    print("timings (ms): " + ", ".join(f"{k} {v * 1000:.1f}" for k, v in result.timings.items()))
    return 0 if score.perfect else 1
