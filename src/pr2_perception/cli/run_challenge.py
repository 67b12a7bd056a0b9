"""`run_challenge`: the course's optional challenge world in-process. The robot turns (under physics, the world
joint driven as /pr2/world_joint_controller would) to each heading, recognises what is ahead with several planes
removed, merges the views into one world-frame list, and writes output_challenge.yaml for the challenge pick list.
Then it picks: the collision map holds the dropboxes seen ahead at the start and, per heading, what it recognises
there; facing each side in turn, it picks the pending items it sees, one fresh recognition per request, into the
boxes in front (executed_requests_challenge.yaml). Apart from all that, the result is judged against the simulator's
truth and printed."""
import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..atomic import atomic_write_text
from ..evaluation.scenes import annotate, judge_output
from ..evaluation.outcomes import in_dropbox
from ..manipulation.collision_map import CollisionMap
from ..manipulation.pick_list import read_dropboxes, read_pick_list
from ..manipulation.pick_place import Detection, plan_pick_place, send_to_yaml, write_output_yaml
from ..manipulation.pick_session import ORDERS, PickSession
from ..perception.recognition import ObjectRecognizer
from ..perception.views import merge_views, seen_in_world, to_heading_frame, to_world_frame
from ..resources import config_path, results_dir
from ..sim.camera_config import CameraConfig
from ..sim.pick_place_executor import PickPlaceExecutor
from ..sim.world import Simulator
from ..validation import InputError

OUTPUT_NAME = "output_challenge.yaml"
EXECUTED_NAME = "executed_requests_challenge.yaml"
CHALLENGE_PLANNING_BUDGET_S = 40.0
TURN_TOLERANCE_RAD = 0.01


def build_parser():
    parser = argparse.ArgumentParser(
        prog="run_challenge",
        description="Run the challenge world (a two-tier table round the robot, objects on both sides): turn to "
                    "each heading, recognise, merge the views, write output_challenge.yaml, then judge it against "
                    "the simulator's truth.")
    parser.add_argument("--model", default=str(results_dir() / "model.npz"), help="trained model (.npz)")
    parser.add_argument("--world", default="challenge", help="world name or file (default: %(default)s)")
    parser.add_argument("--config", default=str(config_path("perception_challenge.yaml")),
                        help="pipeline YAML, crop in the heading's frame (default: %(default)s)")
    parser.add_argument("--pick-list", default=str(config_path("pick_list_challenge.yaml")))
    parser.add_argument("--dropbox", default=str(config_path("dropbox_challenge.yaml")))
    parser.add_argument("--headings-deg", type=float, nargs="+", default=[90.0, -90.0],
                        help="headings the robot turns to, degrees, 0 = facing +x (default: %(default)s)")
    parser.add_argument("--results", default=str(results_dir()), help="where output_challenge.yaml, the PNGs and "
                        "challenge_summary.json go (default: %(default)s)")
    parser.add_argument("--models-dir", action="append", default=[], help="another model library")
    parser.add_argument("--min-confidence", type=float, default=0.6)
    parser.add_argument("--seed", type=int, default=0, help="sensor-noise seed")
    parser.add_argument("--no-pick", action="store_true", help="recognise and write the YAML only")
    # measured here: 1.4-23.6 s per pick (the carry round the shoulder to a box 0.3 m ahead is the slow part);
    # pr2_sim's service keeps its tighter bound, this run has no caller waiting on it
    parser.add_argument("--planning-budget-s", type=float, default=CHALLENGE_PLANNING_BUDGET_S,
                        help="planning wall time per request, s (0: unlimited; default %(default)s)")
    parser.add_argument("--max-attempts", type=int, default=2, help="picks tried per item (default %(default)s)")
    parser.add_argument("--order", choices=ORDERS, default=ORDERS[0],
                        help="the order picks are made in (manipulation.pick_session; default %(default)s)")
    return parser


def turn_to(sim, yaw_rad, timeout_s=15.0):
    """Drive the world joint to yaw_rad under stepSimulation; the heading reached (the caller checks it)."""
    sim.robot.command_world_yaw(yaw_rad)
    waited = 0.0
    while abs(sim.robot.world_yaw() - yaw_rad) > TURN_TOLERANCE_RAD and waited < timeout_s:
        sim.step(0.1)
        waited += 0.1
    sim.step(0.3)   # let the arms and anything they brushed settle
    return sim.robot.world_yaw()


def main(argv=None):
    args = build_parser().parse_args(argv)
    try:
        recognizer = ObjectRecognizer.from_files(args.model, args.config, args.min_confidence)
        dropboxes = read_dropboxes(args.dropbox)
        pick_list = read_pick_list(args.pick_list, dropboxes)
    except InputError as exc:
        print(f"run_challenge: {exc}", file=sys.stderr)
        return 2
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    camera = CameraConfig()
    with Simulator(models_dirs=args.models_dir, camera=camera, seed=args.seed) as sim:
        try:
            before = sim.load_scene(args.world)
        except InputError as exc:
            print(f"run_challenge: {exc}", file=sys.stderr)
            return 2
        scene_num = sim.scene.test_scene_num or 4
        cmap = CollisionMap()
        cmap.add_surroundings(sim.capture().points, sim.robot.world_yaw())   # ahead at the start: the dropboxes
        views, truth_views = [], []
        for heading in args.headings_deg:
            target = math.radians(heading)
            reached = turn_to(sim, target)
            if abs(reached - target) > 5 * TURN_TOLERANCE_RAD:
                print(f"run_challenge: the robot stopped at {math.degrees(reached):.1f} deg on its way to "
                      f"{heading:.1f} deg (blocked?)", file=sys.stderr)
                return 1
            frame = sim.capture()
            recognition = recognizer.recognize(to_heading_frame(frame.points, reached))
            views.append(seen_in_world(recognition, reached))
            if recognition.pipeline is not None:   # the wing seen here stays in the map while facing the other
                cmap.set_seen(to_world_frame(recognition.pipeline.table, reached),
                              [(o.label, o.confidence, o.points) for o in views[-1]], area=heading)
            annotate(frame, recognition, results / f"challenge_{heading:+.0f}deg.png", camera.width)
            print(f"heading {heading:+.0f} deg: " + (", ".join(f"{o.label} {o.confidence:.2f}"
                                                             for o in recognition.objects) or "nothing")
                  + f" ({recognition.timings['total'] * 1000:.0f} ms)")
            truth_views.append(_clean_view_points(sim))   # evaluation only, after perception has run
        merged = merge_views(views)
        detections = [Detection(o.label, o.points, o.confidence) for o in merged]
        plan = plan_pick_place(scene_num, pick_list, dropboxes, detections)
        try:
            path = write_output_yaml(scene_num, results, plan.yaml_dicts(), filename=OUTPUT_NAME)
        except InputError as exc:
            print(f"run_challenge: {exc}", file=sys.stderr)
            return 1
        print(f"wrote {path}: {len(plan.requests)} of {len(pick_list)} pick-list items")
        moved = _moved_objects(before, sim.object_states())
        picks = None
        if not args.no_pick:
            session, outcomes, in_box = pick_everything(sim, recognizer, scene_num, pick_list, dropboxes, args, cmap)
            send_to_yaml(results / EXECUTED_NAME, session.executed)
            picks = dict(session.summary(), in_correct_box=in_box,
                         knocked_by_picking=sorted({k for o in outcomes for k in o.knocked}))

    truth = _best_view_centroids(truth_views)
    score = judge_output(path, scene_num, pick_list, dropboxes, truth)
    summary = dict(score.summary(), world=str(args.world), headings_deg=list(args.headings_deg),
                   knocked_by_turning=moved, picks=picks)
    atomic_write_text(results / "challenge_summary.json", json.dumps(summary, indent=2) + "\n")
    print_table(summary)
    if picks is not None:
        print(f"\npicked into the correct box: {len(picks['in_correct_box'])} of {len(pick_list)} "
              f"({', '.join(picks['in_correct_box']) or 'none'}); failed: {', '.join(picks['failed']) or 'none'}; "
              f"never requested: {', '.join(picks['never_seen']) or 'none'}; "
              f"knocked over: {', '.join(picks['knocked_by_picking']) or 'none'}")
    # a confident wrong answer fails the run; an item left unknown is reported, as in the other scenes' tables
    return 0 if summary["wrong_labels"] == 0 and not moved else 1


def pick_everything(sim, recognizer, scene_num, pick_list, dropboxes, args, cmap):
    """Facing each heading in turn: recognise afresh, ask the session for the first pending item seen, pick it
    with the robot's home at that heading, until nothing pending is seen there. The map: the surroundings seen at
    the start plus each heading's latest look (its table, all planes, and objects), the target left out. Returns
    the session and the outcomes and the items in their correct box at the end."""
    session = PickSession(scene_num, pick_list, dropboxes, max_attempts=args.max_attempts, order=args.order)
    outcomes = []
    executor = PickPlaceExecutor(sim, planning_budget_s=args.planning_budget_s or None)
    try:
        for heading in args.headings_deg:
            yaw = turn_to(sim, math.radians(heading))
            while not session.finished:
                recognition = recognizer.recognize(to_heading_frame(sim.capture().points, yaw))
                if recognition.pipeline is None or not len(recognition.pipeline.table):
                    break
                seen = seen_in_world(recognition, yaw)
                # this heading's latest look replaces its last one; the other headings' stay (the wing behind)
                cmap.set_seen(to_world_frame(recognition.pipeline.table, yaw),
                              [(o.label, o.confidence, o.points) for o in seen], area=heading)
                detections = [Detection(o.label, o.points, o.confidence) for o in seen]
                request = session.next_request(detections)
                if request is None:
                    break
                target = max((d for d in detections if d.label == request.object_name), key=lambda d: d.confidence)
                out = executor.execute(request.object_name, request.arm_name, request.pick_position,
                                       request.place_position, cmap.without(request.object_name)[:, :3],
                                       target_points=target.points, home_yaw=yaw)
                session.record(request, out.success, out.message)
                outcomes.append(out)
                rejected = "" if out.success or not out.rejections else \
                    f"; planning candidates rejected: {out.rejections_text()}"
                print(f"heading {heading:+.0f} deg: pick {request.object_name} ({request.arm_name} arm): "
                      f"{out.message} ({out.sim_time_s:.0f} s simulated, {out.planning_wall_s:.1f} s planning"
                      f"{rejected})", flush=True)
        in_box = _in_correct_box(executor, sim, pick_list, dropboxes)
    finally:
        executor.close()
    return session, outcomes, in_box


def _in_correct_box(executor, sim, pick_list, dropboxes):
    """Pick-list items resting in their group's dropbox (simulator truth: the run is judged by it, not steered)."""
    states = sim.object_states()
    placed = []
    for item in pick_list:
        box = next((b for b in dropboxes if b.group == item.group), None)
        fixture = None if box is None else executor.dropbox_at(box.position)
        state = states.get(item.name)
        if fixture is not None and state is not None and in_dropbox(state.aabb_min, state.aabb_max, *fixture[1:]):
            placed.append(item.name)
    return placed


def _clean_view_points(sim):
    """(object name -> its clean camera points) for the current view: ground truth, for judging only."""
    frame = sim.capture(noise=False)
    return {name: frame.points[frame.body == state.body, :3].astype(np.float64)
            for name, state in sim.object_states().items()}


def _best_view_centroids(truth_views):
    """Each object's true surface centroid from the view that saw most of it."""
    names = {n for view in truth_views for n in view}
    best = {}
    for name in names:
        points = max((view.get(name, np.empty((0, 3))) for view in truth_views), key=len)
        if len(points):
            best[name] = points.mean(axis=0)
    return best


def _moved_objects(before, after, tolerance_m=0.02):
    """Objects the turns moved (ground truth: the run is judged, not steered, by it)."""
    return sorted(name for name, state in after.items() if name in before
                  and np.linalg.norm(np.subtract(state.position, before[name].position)) > tolerance_m)


def print_table(s):
    mean, worst = s["centroid_error_mean_m"], s["centroid_error_max_m"]
    err = f"{mean * 1000:.1f} / {worst * 1000:.1f}" if mean is not None else "-"
    print(f"\n{'world':>9} {'items':>5} {'correct':>7} {'wrong':>5} {'missing':>7} {'centroid err mean/max (mm)':>27}"
          f"  knocked over while turning")
    print(f"{'challenge':>9} {s['pick_list_items']:>5} {s['correctly_labelled']:>7} {s['wrong_labels']:>5} "
          f"{s['missing']:>7} {err:>27}  {', '.join(s['knocked_by_turning']) or '-'}")
