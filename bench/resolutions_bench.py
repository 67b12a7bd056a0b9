#!/usr/bin/env python3
"""The reference scenes at other camera resolutions: does recognition hold from 320x240 to 1024x576, with the model
trained at 640x480, and are there phantom objects?

    source tools/env.sh
    OMP_NUM_THREADS=1 python3 bench/resolutions_bench.py [--model results/model.npz] [--seeds 3]
        [--resolutions 320x240,640x480,1024x576] [--backend auto]

For each resolution, scenes 1-3 (config/worlds/test1-3.yaml) with --seeds noise seeds each: visible objects (at least
30 clean points in the crop, over at least min_cluster_size voxels the voxel grid keeps) labelled, wrong labels, and
two kinds of clusters that should not be there: phantoms (mostly no object: table, robot, noise) and fragments (a
second cluster of an object that already has one, labelled or not); the centroid error of the labelled ones against
their visible surface; the median recognition time. Truth comes from the simulator's per-point body ids (evaluation
only).
"""
import argparse
import os
import statistics
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pr2_perception.evaluation.recognition import crop_mask, score_recognition, visible_objects  # noqa: E402
from pr2_perception.perception.config import PipelineConfig  # noqa: E402
from pr2_perception.perception.model_file import load_model  # noqa: E402
from pr2_perception.perception.pipeline import PerceptionPipeline  # noqa: E402
from pr2_perception.perception.recognition import ObjectRecognizer  # noqa: E402
from pr2_perception.resources import config_path, results_dir  # noqa: E402
from pr2_perception.sim.camera_config import CameraConfig  # noqa: E402
from pr2_perception.sim.world import SceneSpec, Simulator  # noqa: E402

SCENES = ("test1", "test2", "test3")


def fragments(recognition, point_body):
    """Clusters beyond the first of each body (pieces of one object)."""
    seen, extra = set(), 0
    for obj in recognition.objects:
        bodies, counts = np.unique(point_body[obj.members], return_counts=True)
        body = int(bodies[np.argmax(counts)])
        extra += body in seen
        seen.add(body)
    return extra


def run(args):
    classifier = load_model(args.model)
    config = PipelineConfig.from_yaml(args.config)
    recognizer = ObjectRecognizer(PerceptionPipeline(config, backend=args.backend), classifier, args.min_confidence)
    trained = list(classifier.classes_)
    rows = []
    for resolution in args.resolutions.split(","):
        width, height = (int(v) for v in resolution.lower().split("x"))
        totals = dict(visible=0, labelled=0, wrong=0, phantoms=0, fragments=0)
        errors, seconds = [], []
        for scene_name in SCENES:
            scene = SceneSpec.load(scene_name)
            for seed in range(args.seeds):
                with Simulator(camera=CameraConfig(width=width, height=height), seed=seed) as sim:
                    sim.load_scene(scene)
                    names = sim.body_names()
                    visible = visible_objects(sim.capture(noise=False), names, [o.name for o in scene.objects],
                                              crop=crop_mask(config), min_voxels=config.clustering.min_cluster_size,
                                              leaf_size_m=config.voxel_grid.leaf_size_m,
                                              voxel_minimum=recognizer.pipeline.voxel_minimum)
                    frame = sim.capture()
                tick = time.perf_counter()
                recognition = recognizer.recognize(frame.points)
                seconds.append(time.perf_counter() - tick)
                score = score_recognition(recognition, frame.body, names, visible, (), trained)
                totals["visible"] += len(score.visible)
                totals["labelled"] += len(score.labelled)
                totals["wrong"] += len(score.wrong)
                totals["phantoms"] += score.extra
                totals["fragments"] += fragments(recognition, frame.body)
                errors += [v * 1000 for v in score.centroid_errors_m.values()]
                if args.verbose and (score.missing or score.wrong or score.extra):
                    print(f"  {resolution} {scene_name} seed {seed}: missing {score.missing} wrong {score.wrong} "
                          f"phantoms {score.extra}", file=sys.stderr)
        rows.append((resolution, totals, errors, statistics.median(seconds)))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default=str(results_dir() / "model.npz"))
    parser.add_argument("--config", default=str(config_path("perception.yaml")))
    parser.add_argument("--seeds", type=int, default=3, help="noise seeds per scene (default %(default)s)")
    parser.add_argument("--resolutions", default="320x240,640x480,1024x576")
    parser.add_argument("--backend", default="auto")
    parser.add_argument("--min-confidence", type=float, default=0.6)
    parser.add_argument("-v", "--verbose", action="store_true", help="print every miss")
    args = parser.parse_args(argv)
    if not os.path.isfile(args.model):
        sys.exit(f"resolutions_bench: no model at {args.model}: `make demo` trains one, or pass --model")
    rows = run(args)
    print(f"scenes 1-3 x {args.seeds} noise seeds, model {args.model}\n"
          f"{'camera':<10}{'visible':>8}{'labelled':>15}{'wrong':>6}{'phantoms':>9}{'fragments':>10}"
          f"{'centroid mm mean/max':>22}{'ms':>6}")
    for resolution, t, errors, sec in rows:
        err = f"{np.mean(errors):.1f} / {np.max(errors):.1f}" if errors else "-"
        rate = f"{t['labelled']} ({100 * t['labelled'] / max(t['visible'], 1):.1f}%)"
        print(f"{resolution:<10}{t['visible']:>8}{rate:>15}{t['wrong']:>6}{t['phantoms']:>9}{t['fragments']:>10}"
              f"{err:>22}{sec * 1000:>6.0f}")


if __name__ == "__main__":
    main()
