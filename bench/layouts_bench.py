#!/usr/bin/env python3
"""Pick and place on seeded random layouts (pr2_perception.sim.layouts), in-process (no ROS), with the trained model.

Per layout: load the world, look at both side tables (turning in place) for the collision map, then work through
the pick list the way pr2_mover does (manipulation.pick_session): before each request a fresh frame is recognised
(ObjectRecognizer with the trained model), the request goes to the first pending item it shows, and the collision
map (the perceived table and objects, the side tables seen while turned, the target removed) goes with it to
PickPlaceExecutor. Scored from the simulator's final state: pick-list items in their correct dropbox (with the rate's
95% Wilson interval: over ~190 items it is some percent wide), dropped (objects held, then in no box and off the
table at the end: let go outside, lost on the way, or pushed out after they were placed), knocked over (another
object moved > 2 cm or left the table), unreachable, grasp failures (nothing grasped, or lost in the lift straight
up from the grasp, back where it stood), simulated seconds per pick. A dropped object that a link of the arm other
than the gripper's touched (ground truth: contacts) is listed with those links: the arm, not the release, may have
put it out of the box.

    python3 bench/layouts_bench.py [--layouts 30] [--first-seed 0 | --seeds S ...] [--models-dir DIR]
                                   [--course-fixtures] [--model results/model.npz] [--budget 6.0]
                                   [--order tallest_first|pick_list] [-v]

--course-fixtures writes a Gazebo-format fixture library laid out like the course's (a `table` and a `dropbox`
whose link is yawed inside its SDF, with a concave open-box mesh collision) to a temporary folder and uses it
(before any --models-dir). The course's scenes: bench/pick_place_bench.py.
"""
import argparse
import logging
import os
import statistics
import sys
import tempfile
import time
from collections import defaultdict

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.normpath(os.path.join(HERE, ".."))
sys.path.insert(0, os.path.join(ROOT, "src"))

from pr2_perception.manipulation.collision_map import LOOK_AROUND_YAWS, CollisionMap  # noqa: E402
from pr2_perception.manipulation.pick_list import PickItem, read_dropboxes  # noqa: E402
from pr2_perception.manipulation.pick_place import Detection  # noqa: E402
from pr2_perception.manipulation.pick_session import ORDERS, PickSession  # noqa: E402
from pr2_perception.evaluation.outcomes import ended_outside, in_dropbox, wilson_interval  # noqa: E402
from pr2_perception.sim.layouts import layout_scene_num, random_layout  # noqa: E402
from pr2_perception.sim.motion import ArmMover, run_steps  # noqa: E402
from pr2_perception.sim.pick_place_executor import DEFAULT_PLANNING_BUDGET_S, PickPlaceExecutor  # noqa: E402
from pr2_perception.sim.world import Simulator  # noqa: E402


def load_recognizer(model_path, min_confidence):
    from pr2_perception.perception.config import PipelineConfig
    from pr2_perception.perception.model_file import load_model
    from pr2_perception.perception.pipeline import PerceptionPipeline
    from pr2_perception.perception.recognition import ObjectRecognizer
    config = PipelineConfig.from_yaml(os.path.join(ROOT, "config", "perception.yaml"))
    return ObjectRecognizer(PerceptionPipeline(config), load_model(model_path), min_confidence)


def look_around(sim, cmap):
    """Turn to each side table (the world joint, stepped), add what the camera sees there, turn back."""
    mover = ArmMover(sim)
    for yaw in LOOK_AROUND_YAWS:
        run_steps(mover.turn(yaw, max_velocity=0.5, max_s=6.0))
        cmap.add_surroundings(sim.capture().points, yaw)
    run_steps(mover.turn(0.0, max_velocity=0.5, max_s=6.0))


def rejected_note(outcome):
    """' (planning candidates rejected: why n, ...)' for a failed pick's line, or '' (what to look at next)."""
    return f" (planning candidates rejected: {outcome.rejections_text()})" if outcome.rejections else ""


def run_world(scene, pick_list, dropboxes, recognizer, models_dirs, seed, scene_num, max_attempts=2,
              planning_budget_s=2.0, order=ORDERS[0]):
    started = time.perf_counter()
    box_of = {item.name: f"dropbox_{next(b.name for b in dropboxes if b.group == item.group)}" for item in pick_list}
    with Simulator(models_dirs=models_dirs, seed=seed) as sim:
        sim.load_scene(scene)
        arm_touched = defaultdict(set)           # object -> the robot's links other than the grippers' it touched

        def watch():
            for name in sim.object_names():
                arm_touched[name] |= {link for link in sim.robot_links_touching(name)
                                      if link.startswith(("left_", "right_")) and "gripper" not in link}

        sim.step_listeners.append(watch)
        cmap = CollisionMap()
        look_around(sim, cmap)
        session = PickSession(scene_num, pick_list, dropboxes, max_attempts=max_attempts, order=order)
        executor = PickPlaceExecutor(sim, planning_budget_s=planning_budget_s)
        outcomes = []
        try:
            while not session.finished:
                recognition = recognizer.recognize(sim.capture().points)
                detections = [Detection(o.label, o.full_cluster, o.confidence) for o in recognition.objects]
                request = session.next_request(detections)
                if request is None:
                    break
                cmap.set_scene(recognition)
                target = max((d for d in detections if d.label == request.object_name), key=lambda d: d.confidence)
                out = executor.execute(request.object_name, request.arm_name, request.pick_position,
                                       request.place_position, cmap.without(request.object_name)[:, :3],
                                       target_points=target.points)
                session.record(request, out.success, out.message)
                outcomes.append(out)
        finally:
            executor.close()
        final = sim.object_states()
        correct = [item.name for item in pick_list
                   if item.name in final and in_dropbox(final[item.name].aabb_min, final[item.name].aabb_max,
                                                        final[box_of[item.name]].aabb_min,
                                                        final[box_of[item.name]].aabb_max)]
    knocked = sorted({k for o in outcomes for k in o.knocked})
    # dropped: the objects the robot held that ended in no box and off the table, whatever the pick's own outcome
    # said (an item placed, then pushed out of the box by a later one, is one too), and those a pick saw fall
    held = [o.picked_name for o in outcomes if o.grasped and o.picked_name]
    outside = ended_outside(final, held, final.get("table"))
    dropped = sorted(set(outside) | {o.picked_name or o.object_name for o in outcomes if o.dropped})
    return dict(items=len(pick_list), correct=len(correct), outcomes=outcomes, knocked=knocked,
                dropped=len(dropped), swept={n: sorted(arm_touched[n]) for n in dropped if arm_touched[n]},
                moved_out=[n for n in outside if not any(
                    o.dropped and (o.picked_name or o.object_name) == n for o in outcomes)],
                unreachable=sum(1 for o in outcomes if o.failure == "unreachable"),
                grasp=sum(1 for o in outcomes if o.failure == "grasp"),
                missing=session.summary()["never_seen"], wall=time.perf_counter() - started,
                times=[o.sim_time_s for o in outcomes if o.grasped],
                plan=[o.planning_wall_s for o in outcomes])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--layouts", type=int, default=30, help="how many seeded layouts (default 30)")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--seeds", type=int, nargs="+", help="these layout seeds instead")
    parser.add_argument("--models-dir", help="a model library searched before the built-in one")
    parser.add_argument("--course-fixtures", action="store_true",
                        help="use a generated Gazebo-format fixture library laid out like the course's")
    parser.add_argument("--model", default=os.path.join(ROOT, "results", "model.npz"))
    parser.add_argument("--min-confidence", type=float, default=0.6)
    parser.add_argument("--budget", type=float, default=DEFAULT_PLANNING_BUDGET_S,
                        help="planning wall-time budget per request, s (0: unlimited; default %(default)s)")
    parser.add_argument("--order", choices=ORDERS, default=ORDERS[0],
                        help="the order picks are made in (manipulation.pick_session; default %(default)s)")
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.ERROR, format="%(name)s: %(message)s")
    if not os.path.isfile(args.model):
        print(f"no trained model at {args.model} (make demo creates one)")
        return 2
    recognizer = load_recognizer(args.model, args.min_confidence)
    dropboxes = read_dropboxes(os.path.join(ROOT, "config", "dropbox.yaml"))
    tmp = None
    models_dirs = [args.models_dir] if args.models_dir else []
    if args.course_fixtures:
        from pr2_perception.sim.gazebo_fixtures import write_course_fixtures
        tmp = tempfile.TemporaryDirectory(prefix="course-fixtures-")
        models_dirs = [write_course_fixtures(tmp.name)] + models_dirs
    print(f"perception: ObjectRecognizer with {args.model}; models: {', '.join(models_dirs) or 'built-in'}",
          flush=True)

    library = Simulator(models_dirs=models_dirs, floor=False).library if models_dirs else None
    worlds = []
    for seed in args.seeds or range(args.first_seed, args.first_seed + args.layouts):
        layout = random_layout(seed, library, test_scene_num=layout_scene_num(seed))
        worlds.append((f"layout {seed}", layout.scene, [PickItem(n, g) for n, g in layout.pick_list], seed,
                       layout.scene.test_scene_num))

    print(f"\n{'world':>12} {'items':>5} {'in box':>6} {'dropped':>7} {'knocked':>7} {'unreach':>7} {'grasp':>5} "
          f"{'unseen':>6} {'sim s/pick med':>14} {'plan s max':>10} {'wall s':>7}", flush=True)
    rows = []
    for name, scene, items, seed, num in worlds:
        r = run_world(scene, items, dropboxes, recognizer, models_dirs, seed, num,
                      planning_budget_s=args.budget or None, order=args.order)
        rows.append(r)
        med = statistics.median(r["times"]) if r["times"] else float("nan")
        print(f"{name:>12} {r['items']:>5} {r['correct']:>6} {r['dropped']:>7} {len(r['knocked']):>7} "
              f"{r['unreachable']:>7} {r['grasp']:>5} {len(r['missing']):>6} {med:>14.1f} "
              f"{max(r['plan'], default=0):>10.2f} {r['wall']:>7.1f}", flush=True)
        for o in r["outcomes"]:
            if not o.success:
                print(f"{'':>14}- {o.object_name} ({o.arm}): {o.message}{rejected_note(o)}", flush=True)
        for m, links in r["swept"].items():
            print(f"{'':>14}- {m}: out of its box, touched by the arm ({', '.join(links)})", flush=True)
        for m in r["moved_out"]:
            print(f"{'':>14}- {m}: placed, then out of the box at the end (moved after it was let go)", flush=True)
        for m in r["missing"]:
            print(f"{'':>14}- {m}: never detected", flush=True)
        if r["knocked"]:
            print(f"{'':>14}- knocked: {', '.join(r['knocked'])}", flush=True)
    items = sum(r["items"] for r in rows)
    correct = sum(r["correct"] for r in rows)
    times = [t for r in rows for t in r["times"]]
    plans = [t for r in rows for t in r["plan"]]
    low, high = wilson_interval(correct, items)
    print(f"\ntotal: {correct}/{items} pick-list items in the correct dropbox ({100.0 * correct / max(items, 1):.1f}%"
          f", 95% interval {100 * low:.1f}-{100 * high:.1f}%)"
          f", {sum(r['dropped'] for r in rows)} dropped ({sum(len(r['swept']) for r in rows)} of them touched by the "
          f"arm, not only the fingers), {sum(len(r['knocked']) for r in rows)} knocked, "
          f"{sum(r['unreachable'] for r in rows)} unreachable, {sum(r['grasp'] for r in rows)} grasp failures, "
          f"{sum(len(r['missing']) for r in rows)} never detected; sim time per pick median "
          f"{statistics.median(times) if times else float('nan'):.1f} s, max {max(times, default=float('nan')):.1f} s; "
          f"planning wall time median {statistics.median(plans) if plans else float('nan'):.2f} s, "
          f"max {max(plans, default=float('nan')):.2f} s; wall {sum(r['wall'] for r in rows):.0f} s")
    if tmp is not None:
        tmp.cleanup()
    return 0 if correct >= 0.97 * items else 1


if __name__ == "__main__":
    sys.exit(main())
