#!/usr/bin/env python3
"""Pick-and-place benchmark: scenes 1-3 x seeds, in-process (no ROS), through PickPlaceExecutor.

For each run: load the scene, take one noisy frame, recognise the objects (ObjectRecognizer with the trained model,
results/model.npz by default; if there is none, ground-truth visible-surface centroids are used instead and a
warning says so), plan the pick list (pick_place.plan_pick_place: arm and dropbox by group) and execute every
request in pick-list order. The seed changes the sensor noise and so the perceived pick positions. Scored from the
simulator's final state: each pick-list item in its correct dropbox, dropped (grasped, not in its box), knocked
(another object moved > 2 cm or left the table while an item was picked), simulated seconds per pick.

    python3 bench/pick_place_bench.py [--scenes 1 2 3] [--seeds 0 1 2] [--model results/model.npz] [--truth]
                                      [--jitter 0.02] [--cluster-yaw]
"""
import argparse
import logging
import math
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, ".."))
sys.path.insert(0, os.path.join(ROOT, "src"))

import numpy as np  # noqa: E402

from pr2_perception.manipulation.pick_list import read_dropboxes, read_pick_list  # noqa: E402
from pr2_perception.manipulation.pick_place import Detection, centroid, plan_pick_place  # noqa: E402
from pr2_perception.evaluation.outcomes import in_dropbox  # noqa: E402
from pr2_perception.manipulation.grasp import grasp_yaw_from_cluster  # noqa: E402
from pr2_perception.evaluation.scenes import true_surface_centroids  # noqa: E402
from pr2_perception.sim.pick_place_executor import PickPlaceExecutor  # noqa: E402
from pr2_perception.sim.world import Simulator  # noqa: E402


def load_recognizer(model_path, min_confidence):
    if not model_path or not os.path.isfile(model_path):
        return None
    from pr2_perception.perception.model_file import load_model
    from pr2_perception.perception.config import PipelineConfig
    from pr2_perception.perception.pipeline import PerceptionPipeline
    from pr2_perception.perception.recognition import ObjectRecognizer
    config = PipelineConfig.from_yaml(os.path.join(ROOT, "config", "perception.yaml"))
    return ObjectRecognizer(PerceptionPipeline(config), load_model(model_path), min_confidence)


def perceived_requests(sim, scene, pick_list, dropboxes, recognizer, cluster_yaw=False):
    """Requests (name, arm, pick, place[, grasp yaw from the cluster]) from one noisy frame, or from ground truth
    when recognizer is None."""
    if recognizer is None:
        truth = true_surface_centroids(sim, sim.object_names())
        detections = [Detection(name, c.reshape(1, 3), 1.0) for name, c in truth.items()]
    else:
        recognition = recognizer.recognize(sim.capture().points)
        detections = [Detection(o.label, o.full_cluster, o.confidence) for o in recognition.objects]
    plan = plan_pick_place(scene, pick_list, dropboxes, detections, logger=logging.getLogger("plan"))
    requests = [(r.object_name, r.arm_name, r.pick_position, r.place_position) for r in plan.requests]
    if cluster_yaw and recognizer is not None:
        by_centroid = {centroid(d.points): d for d in detections}
        requests = [r + (grasp_yaw_from_cluster(by_centroid[r[2]].points),) for r in requests]
    return requests, plan.missing


def jittered(requests, jitter_m, seed):
    """Shift each pick position by a random x-y offset of up to jitter_m (a worse perception, for robustness)."""
    rng = np.random.default_rng(1000 + seed)
    out = []
    for name, arm, pick, *rest in requests:
        r, a = jitter_m * math.sqrt(rng.uniform()), rng.uniform(-math.pi, math.pi)
        out.append((name, arm, (pick[0] + r * math.cos(a), pick[1] + r * math.sin(a), pick[2]), *rest))
    return out


def run(scene, seed, recognizer, dropboxes, jitter_m=0.0, cluster_yaw=False):
    pick_list = read_pick_list(os.path.join(ROOT, "config", f"pick_list_{scene}.yaml"), dropboxes)
    box_of = {item.name: f"dropbox_{next(b.name for b in dropboxes if b.group == item.group)}" for item in pick_list}
    started = time.perf_counter()
    with Simulator(seed=seed) as sim:
        sim.load_scene(scene)
        requests, missing = perceived_requests(sim, scene, pick_list, dropboxes, recognizer, cluster_yaw)
        if jitter_m > 0:
            requests = jittered(requests, jitter_m, seed)
        executor = PickPlaceExecutor(sim)
        outcomes = [executor.execute(*r) for r in requests]
        final = sim.object_states()
        correct = [item.name for item in pick_list
                   if in_dropbox(final[item.name].aabb_min, final[item.name].aabb_max,
                                 final[box_of[item.name]].aabb_min, final[box_of[item.name]].aabb_max)]
    wall = time.perf_counter() - started
    dropped = sum(1 for o in outcomes if o.grasped and o.picked_name not in correct)
    knocked = sorted({k for o in outcomes for k in o.knocked})
    times = [o.sim_time_s for o in outcomes]
    failures = [f"{o.object_name}: {o.message}" for o in outcomes if not o.success]
    failures += [f"{m.name}: not detected" for m in missing]
    return dict(scene=scene, seed=seed, items=len(pick_list), correct=len(correct), dropped=dropped,
                knocked=knocked, times=times, wall=wall, failures=failures, success=sum(o.success for o in outcomes))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--model", default=os.path.join(ROOT, "results", "model.npz"))
    parser.add_argument("--min-confidence", type=float, default=0.6)
    parser.add_argument("--truth", action="store_true", help="pick at ground-truth visible-surface centroids "
                        "(isolates manipulation from perception)")
    parser.add_argument("--jitter", type=float, default=0.0, metavar="M",
                        help="add a random x-y error of up to M metres to every pick position (robustness)")
    parser.add_argument("--cluster-yaw", action="store_true", help="pass each request a grasp yaw from its "
                        "perceived cluster (grasp_yaw_from_cluster) instead of letting the executor find it")
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.ERROR, format="%(name)s: %(message)s")
    dropboxes = read_dropboxes(os.path.join(ROOT, "config", "dropbox.yaml"))
    recognizer = None if args.truth else load_recognizer(args.model, args.min_confidence)
    if recognizer is None:
        print("WARNING: " + ("--truth" if args.truth else f"no trained model at {args.model} (make demo creates "
              "one)") + ": pick positions are ground-truth visible-surface centroids, not perception", flush=True)
    else:
        print(f"perception: ObjectRecognizer with {args.model}", flush=True)
    if args.jitter:
        print(f"pick positions shifted at random by up to {args.jitter * 100:.1f} cm", flush=True)

    print(f"\n{'scene':>5} {'seed':>4} {'items':>5} {'in box':>6} {'dropped':>7} {'knocked':>7} "
          f"{'sim s/pick med':>14} {'max':>6} {'wall s':>7}", flush=True)
    rows = []
    for scene in args.scenes:
        for seed in args.seeds:
            r = run(scene, seed, recognizer, dropboxes, args.jitter, args.cluster_yaw)
            rows.append(r)
            med = statistics.median(r["times"]) if r["times"] else float("nan")
            top = max(r["times"]) if r["times"] else float("nan")
            print(f"{scene:>5} {seed:>4} {r['items']:>5} {r['correct']:>6} {r['dropped']:>7} {len(r['knocked']):>7} "
                  f"{med:>14.1f} {top:>6.1f} {r['wall']:>7.1f}", flush=True)
            for line in r["failures"]:
                print(f"{'':>11}- {line}", flush=True)
            if r["knocked"]:
                print(f"{'':>11}- knocked: {', '.join(r['knocked'])}", flush=True)
    items = sum(r["items"] for r in rows)
    correct = sum(r["correct"] for r in rows)
    times = [t for r in rows for t in r["times"]]
    print(f"\ntotal: {correct}/{items} items in the correct dropbox ({100.0 * correct / max(items, 1):.1f}%), "
          f"{sum(r['dropped'] for r in rows)} dropped, {sum(len(r['knocked']) for r in rows)} knocked; "
          f"sim time per pick median {statistics.median(times):.1f} s, max {max(times):.1f} s; "
          f"wall {sum(r['wall'] for r in rows):.0f} s")
    return 0 if correct >= 0.95 * items else 1


if __name__ == "__main__":
    sys.exit(main())
