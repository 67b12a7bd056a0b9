#!/usr/bin/env python3
"""Perception in clutter: seeded layouts whose neighbours stand a controlled gap apart (0 = touching), with an
object partly hidden behind another and, optionally, distractor models the classifier was never trained on.

    source tools/env.sh
    OMP_NUM_THREADS=1 python3 bench/clutter_bench.py [--layouts 30] [--gaps 0,0.005,0.01,0.02,0.05]
        [--distractors soda_can,mug,tea_box --distractors-per-layout 1] [--backends pcl,open3d]
        [--width 640 --height 480] [--png results/clutter.png]

For each gap and backend: trained objects visible in the camera (at least 30 points in the crop, over at least
min_cluster_size voxels the voxel grid keeps, each with the points it needs: what a cluster needs), labelled
(exactly one cluster, mostly that object, with its name), wrong labels, missing, extra clusters (mostly table, robot
or noise), distractors accepted (given any name but unknown) out of those seen, and the centroid error of the
labelled ones against the visible surface's centroid. Truth comes from the simulator's per-point body ids
(evaluation only). --png plots recall against gap.
"""
import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pr2_perception.evaluation.recognition import (  # noqa: E402
    RecognitionScore, crop_mask, score_recognition, visible_objects)
from pr2_perception.perception.backends import available_backends  # noqa: E402
from pr2_perception.perception.config import PipelineConfig  # noqa: E402
from pr2_perception.perception.model_file import load_model  # noqa: E402
from pr2_perception.perception.pipeline import PerceptionPipeline  # noqa: E402
from pr2_perception.perception.recognition import ObjectRecognizer  # noqa: E402
from pr2_perception.resources import config_path, results_dir  # noqa: E402
from pr2_perception.sim.camera_config import CameraConfig  # noqa: E402
from pr2_perception.sim.clutter import clutter_layout  # noqa: E402
from pr2_perception.sim.world import SceneError, Simulator  # noqa: E402


def run(args):
    classifier = load_model(args.model)
    config = PipelineConfig.from_yaml(args.config)
    trained = list(classifier.classes_)
    backends = args.backends.split(",") if args.backends else available_backends()
    recognizers = {b: ObjectRecognizer(PerceptionPipeline(config, backend=b), classifier, args.min_confidence)
                   for b in backends}
    voxel_minimum = PerceptionPipeline(config).voxel_minimum   # what visible means: see visible_objects
    distractors = [d for d in args.distractors.split(",") if d]
    per_layout = min(args.distractors_per_layout, len(distractors))
    camera = CameraConfig(width=args.width, height=args.height)
    rows = {}
    for gap in [float(g) for g in args.gaps.split(",")]:
        totals = {b: RecognitionScore() for b in backends}
        seconds = {b: [] for b in backends}
        for seed in range(args.layouts):
            try:
                chosen = [distractors[i] for i in np.random.default_rng([seed, 7]).permutation(len(distractors))]
                layout = clutter_layout(seed, gap, trained, n_objects=args.objects, distractors=chosen[:per_layout],
                                        occluders=args.occluders)
            except SceneError as exc:
                print(f"  gap {gap}: seed {seed} skipped: {exc}", file=sys.stderr)
                continue
            with Simulator(models_dirs=args.models_dir, camera=camera, seed=seed) as sim:
                sim.load_scene(layout.scene)
                names = sim.body_names()
                visible = visible_objects(sim.capture(noise=False), names, layout.objects, crop=crop_mask(config),
                                          min_voxels=config.clustering.min_cluster_size,
                                          leaf_size_m=config.voxel_grid.leaf_size_m,
                                          voxel_minimum=voxel_minimum)
                frame = sim.capture()
            for b, recognizer in recognizers.items():
                tick = time.perf_counter()
                recognition = recognizer.recognize(frame.points)
                seconds[b].append(time.perf_counter() - tick)
                score = score_recognition(recognition, frame.body, names, visible, layout.distractors, trained)
                totals[b].merge(score)
                if args.verbose and (score.wrong or score.missing or score.extra or score.distractors_accepted):
                    print(f"  gap {gap} seed {seed} {b}: missing {score.missing} wrong {score.wrong} extra "
                          f"{score.extra} distractors {score.distractors_accepted}", file=sys.stderr)
        for b in backends:
            rows[(gap, b)] = (totals[b], statistics.median(seconds[b]) if seconds[b] else float("nan"))
    return rows


def print_table(rows, layouts):
    print(f"{layouts} layouts per gap\n{'gap cm':>6} {'backend':<8}{'visible':>8}{'labelled':>13}{'wrong':>6}"
          f"{'missing':>8}{'extra':>6}{'distractors':>12}{'centroid mm mean/max':>22}{'ms':>6}")
    for (gap, b), (s, sec) in rows.items():
        errors = [v * 1000 for v in s.centroid_errors_m.values()]
        err = f"{np.mean(errors):.1f} / {np.max(errors):.1f}" if errors else "-"
        rate = f"{len(s.labelled)} ({100 * len(s.labelled) / max(len(s.visible), 1):.1f}%)"
        print(f"{gap * 100:>6g} {b:<8}{len(s.visible):>8}{rate:>13}{len(s.wrong):>6}{len(s.missing):>8}"
              f"{s.extra:>6}{f'{len(s.distractors_accepted)}/{s.distractors_seen}':>12}{err:>22}{sec * 1000:>6.0f}")


def plot(rows, path):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from pr2_perception.atomic import atomic_write
    fig = Figure(figsize=(6, 4), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for b in sorted({b for _, b in rows}):
        gaps = sorted(g for g, bb in rows if bb == b)
        recall = [100 * len(rows[(g, b)][0].labelled) / max(len(rows[(g, b)][0].visible), 1) for g in gaps]
        ax.plot([g * 100 for g in gaps], recall, marker="o", label=b)
    ax.set_xlabel("gap between neighbours (cm)")
    ax.set_ylabel("visible objects labelled (%)")
    ax.set_ylim(0, 101)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png"))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=str(results_dir() / "model.npz"))
    parser.add_argument("--config", default=str(config_path("perception.yaml")))
    parser.add_argument("--layouts", type=int, default=30, help="layouts per gap (default %(default)s)")
    parser.add_argument("--gaps", default="0,0.005,0.01,0.02,0.05", help="metres, comma-separated")
    parser.add_argument("--objects", type=int, default=5, help="trained objects per layout (default %(default)s)")
    parser.add_argument("--occluders", type=int, default=1, help="objects moved to hide another (default 1)")
    parser.add_argument("--distractors", default="soda_can,mug,tea_box",
                        help="untrained models to draw from, comma-separated (default %(default)s; '' for none)")
    parser.add_argument("--distractors-per-layout", type=int, default=1, help="drawn per layout (default 1)")
    parser.add_argument("--models-dir", action="append", default=[])
    parser.add_argument("--backends", default="", help="comma-separated (default: every available one)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--min-confidence", type=float, default=0.6)
    parser.add_argument("--png", help="write recall against gap here")
    parser.add_argument("-v", "--verbose", action="store_true", help="print every miss")
    args = parser.parse_args(argv)
    if not os.path.isfile(args.model):
        sys.exit(f"clutter_bench: no model at {args.model}: `make demo` trains one, or pass --model")
    rows = run(args)
    print_table(rows, args.layouts)
    if args.png:
        plot(rows, args.png)
        print(f"plot -> {args.png}")


if __name__ == "__main__":
    main()
