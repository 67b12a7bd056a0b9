"""`evaluate_scenes`: score the output_<n>.yaml files the ROS run wrote against the simulator's ground truth, draw
each scene's clusters, and write results/summary.json plus a printed table (the end of `make demo`)."""
import argparse
import json
import statistics
import sys
from pathlib import Path

from ..atomic import atomic_write_text
from ..evaluation.scenes import annotate, execution_summary, judge_output, true_surface_centroids
from ..manipulation.pick_list import read_dropboxes, read_pick_list
from ..manipulation.pick_place import output_filename
from ..perception.recognition import ObjectRecognizer
from ..resources import config_path, results_dir
from ..sim.camera_config import CameraConfig
from ..sim.world import SceneSpec, Simulator
from ..validation import InputError


def build_parser():
    parser = argparse.ArgumentParser(
        prog="evaluate_scenes",
        description="Judge results/output_<n>.yaml against the simulator's ground truth (labels, arms, place poses, "
                    "centroid error), measure perception latency in-process, draw each scene's clusters, and "
                    "write summary.json.")
    parser.add_argument("--scenes", nargs="+", type=int, default=None,
                        help="the course's scenes (test<n> with pick_list_<n>.yaml; default 1 2 3 unless --world)")
    parser.add_argument("--world", action="append", default=[], metavar="WORLD:PICK_LIST[:DROPBOX]",
                        help="your own world (a name in config/worlds or a path) with its pick list and dropbox "
                             "YAML (default config/dropbox.yaml); its test_scene_num names output_<n>.yaml")
    parser.add_argument("--results", default=str(results_dir()), help="folder with output_<n>.yaml; PNGs and "
                        "summary.json go here too (default: %(default)s)")
    parser.add_argument("--model", required=True, help="the trained model (.npz) the ROS run used")
    parser.add_argument("--models-dir", action="append", default=[], help="model library used by the run")
    parser.add_argument("--config", default=str(config_path("perception.yaml")))
    parser.add_argument("--min-confidence", type=float, default=0.6)
    parser.add_argument("--latency-runs", type=int, default=5)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        recognizer = ObjectRecognizer.from_files(args.model, args.config, args.min_confidence)
        scenes = args.scenes if args.scenes is not None else ([] if args.world else [1, 2, 3])
        jobs = [_course_scene(n) for n in scenes] + [_own_world(entry) for entry in args.world]
    except InputError as exc:
        print(f"evaluate_scenes: {exc}", file=sys.stderr)
        return 2
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    summary = {"model": str(args.model), "classes": list(recognizer.classifier.classes_), "scenes": []}
    camera = CameraConfig()
    for scene, world, pick_list, dropboxes in jobs:
        with Simulator(models_dirs=args.models_dir, camera=camera, seed=scene) as sim:
            sim.load_scene(world)
            truth = true_surface_centroids(sim, sim.object_names())
            score = judge_output(output_filename(scene, results), scene, pick_list, dropboxes, truth)
            latencies, recognition, frame = [], None, None
            for _ in range(max(1, args.latency_runs)):
                frame = sim.capture()
                recognition = recognizer.recognize(frame.points)
                latencies.append(recognition.timings["total"])
            score.latency_ms = statistics.median(latencies) * 1000
            annotate(frame, recognition, results / f"scene_{scene}_clusters.png", camera.width)
        entry = score.summary()
        entry["execution"] = execution_summary(results / f"execution_{scene}.yaml")
        summary["scenes"].append(entry)
    atomic_write_text(results / "summary.json", json.dumps(summary, indent=2) + "\n")
    print_table(summary)
    ok = all(s["correctly_labelled"] == s["pick_list_items"] and s["wrong_labels"] == 0 for s in summary["scenes"])
    return 0 if ok else 1


def _course_scene(n):
    """(scene number, world, pick list, dropboxes) of the course's scene n."""
    dropboxes = read_dropboxes(config_path("dropbox.yaml"))
    return n, SceneSpec.load(n), read_pick_list(config_path(f"pick_list_{n}.yaml"), dropboxes), dropboxes


def _own_world(entry):
    """(scene number, world, pick list, dropboxes) of a --world WORLD:PICK_LIST[:DROPBOX] entry."""
    parts = entry.split(":")
    if len(parts) not in (2, 3) or not all(parts):
        raise InputError(f"--world {entry!r}: expected WORLD:PICK_LIST or WORLD:PICK_LIST:DROPBOX")
    world = SceneSpec.load(parts[0])
    if world.test_scene_num is None:
        raise InputError(f"{world.path}: test_scene_num: missing (it names the output_<n>.yaml to judge)")
    dropboxes = read_dropboxes(parts[2] if len(parts) == 3 else config_path("dropbox.yaml"))
    return world.test_scene_num, world, read_pick_list(parts[1], dropboxes), dropboxes


def print_table(summary):
    print(f"\n{'scene':>5} {'items':>5} {'correct':>7} {'wrong':>5} {'missing':>7} {'centroid err mean/max (mm)':>27}"
          f" {'latency (ms)':>12}")
    for s in summary["scenes"]:
        mean, worst = s["centroid_error_mean_m"], s["centroid_error_max_m"]
        err = f"{mean * 1000:.1f} / {worst * 1000:.1f}" if mean is not None else "-"
        print(f"{s['scene']:>5} {s['pick_list_items']:>5} {s['correctly_labelled']:>7} {s['wrong_labels']:>5} "
              f"{s['missing']:>7} {err:>27} {s['perception_latency_ms']:>12.0f}")
    executed = [s for s in summary["scenes"] if s.get("execution")]
    if executed:
        print(f"\n{'scene':>5} {'picks':>5} {'placed':>6} {'dropped':>7} {'knocked over':<24} "
              f"{'sim s/pick median/max':>22}")
        for s in executed:
            e = s["execution"]
            knocked = ", ".join(e["knocked_over"]) or "-"
            t = (f"{e['sim_time_per_pick_median_s']:.1f} / {e['sim_time_per_pick_max_s']:.1f}"
                 if e["picks"] else "-")
            print(f"{s['scene']:>5} {e['picks']:>5} {e['placed_in_correct_box']:>6} {e['dropped']:>7} "
                  f"{knocked:<24} {t:>22}")
