"""tune_pipeline.py: search the pipeline's parameters (voxel leaf and per-voxel minimum, crop limits, RANSAC
distance, cluster tolerance and sizes) on seeded simulated clutter scenes, scored with the simulator's per-point
truth (pr2_perception.evaluation.tuning), then compare default and tuned on held-out scenes the search never saw.

Frames are rendered once up front (rendering is the slow part); each trial re-runs only the pipeline. The scenes
are clutter layouts (sim.clutter) of the pick list's objects at a mix of gaps, never the reference scenes test1-3.
The best trial's changes that make no difference on the search scenes are undone (evaluation.tuning.simplify),
so the tuned YAML differs from the base only where the search found a reason.
"""
import argparse
import os
import sys
import textwrap
import time
from pathlib import Path
from typing import Optional, Sequence

from ..evaluation.tuning import (CENTROID_COST_PER_MM, CROP_SPAN_M, EXTRA_COST, MIN_COVERAGE, MIN_PURITY, TuningError,
                                 best_trial, evaluate, load_optuna, plot_tradeoff, run_search, scene_truth,
                                 search_space, simplify, value_at, write_config)
from ..manipulation.pick_list import read_pick_list
from ..perception.backends import BackendUnavailable, get_backend
from ..perception.config import BACKENDS, PipelineConfig
from ..resources import config_path, results_dir
from ..validation import InputError

DEFAULT_OUT_NAME = "perception_tuned.yaml"
TABLE_REPEATS = 3   # the held-out table times each cloud 3 times, keeps the fastest (measured: single runs vary 2x)


def build_parser():
    parser = argparse.ArgumentParser(
        prog="tune_pipeline",
        description="Tune the perception pipeline's parameters on seeded simulated clutter scenes (optuna TPE, "
                    "scored with the simulator's per-point truth), print default vs tuned on held-out scenes, and "
                    "write the tuned pipeline YAML and a trade-off plot.")
    parser.add_argument("--trials", type=int, default=80, help="candidates tried (default %(default)s)")
    parser.add_argument("--scenes", type=int, default=12, help="scenes the search scores on (default %(default)s)")
    parser.add_argument("--held-out", type=int, default=12,
                        help="further scenes (other seeds) for the before/after table only (default %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="the sampler's seed (default %(default)s)")
    parser.add_argument("--scene-seed", type=int, default=1000,
                        help="layout seed of the first scene; the next seeds follow, search scenes first "
                             "(default %(default)s)")
    parser.add_argument("--gaps", default="0.02,0.03,0.04,0.05",
                        help="gaps between neighbours (m, comma-separated), one per scene in turn "
                             "(default %(default)s)")
    parser.add_argument("--objects", type=int, default=5, help="objects per scene (default %(default)s)")
    parser.add_argument("--occluders", type=int, default=1,
                        help="objects moved in front of another to hide part of it (default %(default)s)")
    parser.add_argument("--pick-list", default=str(config_path("pick_list_3.yaml")),
                        help="the objects scenes are drawn from (default %(default)s)")
    parser.add_argument("--base-config", default=str(config_path("perception.yaml")),
                        help="the default config: the search starts from it, keeps its other settings and is "
                             "compared with it (default %(default)s)")
    parser.add_argument("--backend", choices=BACKENDS, default=None, help="default: the base config's")
    parser.add_argument("--width", type=int, default=640, help="camera width (px, default %(default)s)")
    parser.add_argument("--height", type=int, default=480, help="camera height (px, default %(default)s)")
    parser.add_argument("--crop-span", type=float, default=CROP_SPAN_M, metavar="M",
                        help="each crop limit is searched this far either side of the base's (m, default "
                             "%(default)s)")
    parser.add_argument("--time-weight", type=float, default=0.0, metavar="POINTS_PER_MS",
                        help="quality points a trial loses per ms per cloud (default 0: time is shown, not "
                             "optimised; above 0 the search depends on measured times and no longer repeats)")
    parser.add_argument("--timeout", type=float, default=None, metavar="S",
                        help="stop the search after this many seconds (fewer trials: no longer repeatable)")
    parser.add_argument("--out", default=str(results_dir() / DEFAULT_OUT_NAME),
                        help="tuned pipeline YAML to write (default %(default)s)")
    parser.add_argument("--png", default=None,
                        help="trade-off plot to write (default: next to --out, <name>_tradeoff.png)")
    parser.add_argument("--no-png", action="store_true", help="do not write the plot")
    parser.add_argument("-v", "--verbose", action="store_true", help="print every trial (on stderr)")
    return parser


def main(argv: Optional[Sequence[str]] = None):
    os.environ.setdefault("OMP_NUM_THREADS", "1")   # Open3D/PCL loops repeat only single-threaded
    args = build_parser().parse_args(argv)
    try:
        return _tune(args)
    except (InputError, OSError, BackendUnavailable) as exc:
        print(f"tune_pipeline: {exc}", file=sys.stderr)
        return 2


def _check(args):
    for name in ("trials", "scenes", "held_out", "objects", "width", "height"):
        if getattr(args, name) < (0 if name == "held_out" else 1):
            raise TuningError(f"--{name.replace('_', '-')} = {getattr(args, name)}: too small")
    try:
        gaps = [float(g) for g in args.gaps.split(",") if g.strip()]
    except ValueError:
        raise TuningError(f"--gaps {args.gaps!r}: expected metres, comma-separated") from None
    if not gaps or min(gaps) < 0:
        raise TuningError(f"--gaps {args.gaps!r}: expected metres >= 0, comma-separated")
    return gaps


def _tune(args):
    started = time.perf_counter()
    gaps = _check(args)
    load_optuna()   # before the rendering: a missing optuna should not cost a minute first
    base = PipelineConfig.from_yaml(args.base_config)
    backend = get_backend(args.backend or base.backend)
    names = [item.name for item in read_pick_list(args.pick_list)]
    scenes = render_scenes(args, base, names, gaps)
    search, held_out = scenes[:args.scenes], scenes[args.scenes:]
    print(f"rendered {len(scenes)} scenes ({args.width}x{args.height}) in {time.perf_counter() - started:.0f} s; "
          f"searching {args.trials} trials on {len(search)} of them, backend {backend.name}", file=sys.stderr)

    def progress(trial):
        if args.verbose:
            text = "pruned" if trial.quality is None else (
                f"quality {trial.quality:6.1f}, found {trial.score.found_pct:5.1f}%, extra {trial.score.extra}, "
                f"{trial.score.ms_per_cloud:.0f} ms")
            print(f"  trial {trial.number:>3}: {text}", file=sys.stderr)

    results = run_search(base, search, args.trials, args.seed, backend, args.timeout, args.time_weight,
                         args.crop_span, progress)
    default = results[0]
    tuned, reverted = simplify(base, best_trial(results), search, backend, args.time_weight, args.crop_span)
    tuned_config = tuned.config
    # both tables timed afresh, the same way (the trials' times are single runs, spread over the search)
    searched, held = ({label: evaluate(config, scenes, backend, repeats=TABLE_REPEATS)
                       for label, config in (("default", base), ("tuned", tuned_config))}
                      for scenes in (search, held_out))
    _report(args, search, held_out, searched, tuned, held, base, tuned_config, reverted)
    write_config(args.out, tuned_config, _header(args, backend.name, search, held_out, tuned, held))
    print(f"\ntuned config -> {args.out}")
    if not args.no_png:
        png = args.png or str(Path(args.out).with_name(Path(args.out).stem + "_tradeoff.png"))
        title = (f"{len(results)} trials on {len(search)} scenes (seed {args.seed}); held-out quality "
                 + (f"{held['default'].quality():.1f} -> {held['tuned'].quality():.1f}" if held_out else "n/a"))
        print(f"plot         -> {plot_tradeoff(png, results, default, tuned, title)}")
    print(f"{len(results)} trials in {time.perf_counter() - started:.0f} s")
    return 0


def render_scenes(args, reference, names, gaps):
    """SceneTruth of args.scenes + args.held_out clutter layouts, from --scene-seed on; a seed whose objects do not
    fit the table is skipped (and said), so the held-out seeds stay after the search ones."""
    from ..sim.camera_config import CameraConfig    # the simulator (pybullet) only once the options are good
    from ..sim.clutter import clutter_layout
    from ..sim.world import SceneError, Simulator

    wanted, scenes, seed = args.scenes + args.held_out, [], args.scene_seed
    camera = CameraConfig(width=args.width, height=args.height)
    while len(scenes) < wanted:
        if seed - args.scene_seed >= 10 * wanted:
            raise TuningError(f"only {len(scenes)} of {wanted} layouts fit the table (seeds {args.scene_seed} to "
                              f"{seed - 1}): fewer --objects?")
        gap = gaps[(seed - args.scene_seed) % len(gaps)]
        try:
            layout = clutter_layout(seed, gap, names, n_objects=args.objects, occluders=args.occluders)
        except SceneError as exc:
            print(f"tune_pipeline: seed {seed} skipped: {exc}", file=sys.stderr)
            seed += 1
            continue
        with Simulator(camera=camera, seed=seed) as sim:
            sim.load_scene(layout.scene)
            body_names = sim.body_names()
            clean, noisy = sim.capture(noise=False), sim.capture()
        scenes.append(scene_truth(f"seed {seed} at {gap * 100:g} cm", noisy, clean, body_names, layout.objects,
                                  reference))
        seed += 1
    return scenes


# --- output ---

_COLUMNS = f"{'config':<8}{'visible':>8}{'found':>14}{'split':>6}{'merged':>7}{'partial':>8}{'missing':>8}" \
           f"{'extra':>6}{'centroid mm':>12}{'ms/cloud':>9}{'quality':>8}"


def _row(label, s):
    found = f"{len(s.found)} ({s.found_pct:.1f}%)"
    return (f"{label:<8}{s.visible:>8}{found:>14}{len(s.split):>6}{len(s.merged):>7}{len(s.partial):>8}"
            f"{len(s.missing):>8}{s.extra:>6}{s.centroid_mm:>12.1f}{s.ms_per_cloud:>9.1f}{s.quality():>8.1f}")


def _span(scenes):
    """'3 scenes: seed 1000 at 2 cm ... seed 1002 at 4 cm'"""
    return (f"{len(scenes)} scene{'s' if len(scenes) > 1 else ''}: {scenes[0].name}"
            + (f" ... {scenes[-1].name}" if len(scenes) > 1 else ""))


def _report(args, search, held_out, searched, tuned, held, base, tuned_config, reverted):
    print(f"search ({_span(search)}): default = trial 0, tuned = trial {tuned.number}"
          + (f" with {len(reverted)} of its changes undone (no loss without them)" if reverted else ""))
    print(_COLUMNS)
    for label, score in searched.items():
        print(_row(label, score))
    if held_out:
        print(f"\nheld out ({_span(held_out)}; never searched on)")
        print(_COLUMNS)
        for label, score in held.items():
            print(_row(label, score))
    print(textwrap.fill(
        f"found: the majority of exactly one cluster that is >= {MIN_PURITY:.0%} that object and holds >= "
        f"{MIN_COVERAGE:.0%} of its points. quality: found % less {EXTRA_COST:g} object per extra cluster, less "
        f"{CENTROID_COST_PER_MM:g} point per mm of mean centroid error. ms/cloud: the median cloud's fastest of "
        f"{TABLE_REPEATS} runs.", 116))
    space = search_space(base, args.crop_span)
    print(f"\n{'parameter':<34}{'default':>10}{'tuned':>10}")
    for name in space:
        before, after = (value_at(c, space[name]["path"]) for c in (base, tuned_config))
        print(f"{name:<34}{before:>10g}{after:>10g}" + ("" if before == after else "   *"))


def _header(args, backend, search, held_out, tuned, held):
    text = (f"Tuned by tune_pipeline.py from {args.base_config}: {args.trials} trials (sampler seed {args.seed}), "
            f"backend {backend}, camera {args.width}x{args.height}, on clutter layouts of {args.objects} objects "
            f"({args.occluders} moved to occlude), gaps {args.gaps} m, {_span(search)}. Best: trial "
            f"{tuned.number}, search quality {tuned.quality:.1f}.")
    if held_out:
        text += (f" Held out ({_span(held_out)}): quality {held['default'].quality():.1f} (default) -> "
                 f"{held['tuned'].quality():.1f} (tuned), found {held['default'].found_pct:.1f}% -> "
                 f"{held['tuned'].found_pct:.1f}%.")
    text += (" Units are in the key names. Loads with PipelineConfig.from_yaml; launch with "
             "perception_config:=<this file>.")
    return "\n".join(textwrap.wrap(text, 116))
