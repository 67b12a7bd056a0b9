#!/usr/bin/env python3
"""Pick-and-place benchmark on the course's scenes: scenes 1-3 x seeds, in-process (no ROS), the trained model.

Each run goes the way the ROS flow does (bench/layouts_bench.run_world): look at both side tables for the
collision map, then before each request recognise a fresh frame, pick the first pending pick-list item it shows,
and execute it with PickPlaceExecutor planning in that map. The seed changes the sensor noise and so the perceived
pick positions. Scored from the simulator's final state: items in their correct dropbox, dropped (held, then in no
box and off the table at the end: layouts_bench.run_world), knocked over,
simulated seconds per pick.

    python3 bench/pick_place_bench.py [--scenes 1 2 3] [--seeds 0 1 2] [--model results/model.npz] [--reverse]
                                      [--order tallest_first|pick_list]
"""
import argparse
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(HERE, "..", "src"))

from layouts_bench import ROOT, rejected_note, load_recognizer, run_world  # noqa: E402

from pr2_perception.manipulation.pick_session import ORDERS  # noqa: E402
from pr2_perception.manipulation.pick_list import read_dropboxes, read_pick_list  # noqa: E402
from pr2_perception.sim.pick_place_executor import DEFAULT_PLANNING_BUDGET_S  # noqa: E402
from pr2_perception.sim.world import SceneSpec  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", type=int, default=[1, 2, 3])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--model", default=os.path.join(ROOT, "results", "model.npz"))
    parser.add_argument("--min-confidence", type=float, default=0.6)
    parser.add_argument("--reverse", action="store_true", help="each pick list in reverse order")
    parser.add_argument("--order", choices=ORDERS, default=ORDERS[0],
                        help="the order picks are made in (manipulation.pick_session; default %(default)s: "
                             "pick_list makes --reverse pick in reverse)")
    parser.add_argument("--budget", type=float, default=DEFAULT_PLANNING_BUDGET_S,
                        help="planning wall-time budget per request, s (0: unlimited; default %(default)s)")
    args = parser.parse_args(argv)
    if not os.path.isfile(args.model):
        print(f"no trained model at {args.model} (make demo creates one)")
        return 2
    recognizer = load_recognizer(args.model, args.min_confidence)
    dropboxes = read_dropboxes(os.path.join(ROOT, "config", "dropbox.yaml"))
    print(f"perception: ObjectRecognizer with {args.model}" + ("; pick lists reversed" if args.reverse else "")
          + f"; picks {args.order.replace('_', ' ')}")
    print(f"\n{'scene':>5} {'seed':>4} {'items':>5} {'in box':>6} {'dropped':>7} {'knocked':>7} "
          f"{'sim s/pick med':>14} {'max':>6} {'wall s':>7}", flush=True)
    rows = []
    for scene in args.scenes:
        items = read_pick_list(os.path.join(ROOT, "config", f"pick_list_{scene}.yaml"), dropboxes)
        items = items[::-1] if args.reverse else items
        for seed in args.seeds:
            r = run_world(SceneSpec.load(scene), items, dropboxes, recognizer, [], seed, scene,
                          planning_budget_s=args.budget or None, order=args.order)
            rows.append(r)
            med = statistics.median(r["times"]) if r["times"] else float("nan")
            top = max(r["times"]) if r["times"] else float("nan")
            print(f"{scene:>5} {seed:>4} {r['items']:>5} {r['correct']:>6} {r['dropped']:>7} {len(r['knocked']):>7} "
                  f"{med:>14.1f} {top:>6.1f} {r['wall']:>7.1f}", flush=True)
            for o in r["outcomes"]:
                if not o.success:
                    print(f"{'':>11}- {o.object_name}: {o.message}{rejected_note(o)}", flush=True)
            for m in r["moved_out"]:
                print(f"{'':>11}- {m}: placed, then out of the box at the end (moved after it was let go)", flush=True)
            if r["knocked"]:
                print(f"{'':>11}- knocked: {', '.join(r['knocked'])}", flush=True)
    items = sum(r["items"] for r in rows)
    correct = sum(r["correct"] for r in rows)
    times = [t for r in rows for t in r["times"]]
    print(f"\ntotal: {correct}/{items} items in the correct dropbox ({100.0 * correct / max(items, 1):.1f}%), "
          f"{sum(r['dropped'] for r in rows)} dropped, {sum(len(r['knocked']) for r in rows)} knocked; "
          f"sim time per pick median {statistics.median(times) if times else float('nan'):.1f} s, "
          f"max {max(times, default=float('nan')):.1f} s; wall {sum(r['wall'] for r in rows):.0f} s")
    return 0 if correct == items else 1


if __name__ == "__main__":
    sys.exit(main())
