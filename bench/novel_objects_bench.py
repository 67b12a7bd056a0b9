#!/usr/bin/env python3
"""Look-alikes and objects never trained on, one object at a time in front of the camera (as feature_capture sees
them): a classifier is trained on the course's eight objects plus the look-alike pair (oats, oats_honey: the same
box and colours, only a label band differs), then tested on captures of another seed: the pair told apart, the
trained objects' accuracy, and how often a distractor (soda_can, mug, tea_box: never trained) is accepted as a
trained object instead of coming out unknown.

    source tools/env.sh
    OMP_NUM_THREADS=1 python3 bench/novel_objects_bench.py [--captures 100] [--test-captures 30] [--jobs 2]

Every view is a run-time cluster (the training filters, then features); a share of the test views are partly
hidden (--partial-fraction, as feature_capture). Labels come from predict_with_confidence with the node's default
minimum confidence and the novelty check, exactly as perception_node labels a cluster.
"""
import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pr2_perception.labels import UNKNOWN_LABEL  # noqa: E402
from pr2_perception.manipulation.pick_list import read_pick_list  # noqa: E402
from pr2_perception.perception.classifier import ObjectClassifier  # noqa: E402
from pr2_perception.perception.cloud import rgb_to_hsv, unpack_rgb  # noqa: E402
from pr2_perception.perception.config import PipelineConfig  # noqa: E402
from pr2_perception.resources import config_path  # noqa: E402
from pr2_perception.sim.procedural import DISTRACTORS, LOOKALIKES  # noqa: E402
from pr2_perception.training.capture import DEFAULT_FEATURES, CaptureSettings, capture_training_set  # noqa: E402


def capture(models, captures, seed, args):
    settings = CaptureSettings(models=tuple(models), captures=captures, seed=seed,
                               partial_fraction=args.partial_fraction,
                               pipeline_config=PipelineConfig.from_yaml(config_path("perception.yaml")),
                               feature_config=DEFAULT_FEATURES)
    return capture_training_set(settings, jobs=args.jobs, progress=False, log=lambda m: None)


def share(mask):
    mask = np.asarray(mask, dtype=bool)
    return f"{100 * mask.mean():.1f}% ({int(mask.sum())}/{len(mask)})" if len(mask) else "-"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--captures", type=int, default=CaptureSettings.captures,
                        help="training captures per object (default %(default)s, as feature_capture)")
    parser.add_argument("--test-captures", type=int, default=30, help="test captures per object (default 30)")
    parser.add_argument("--train-seed", type=int, default=0, help="captures' seed for training (default 0)")
    parser.add_argument("--test-seed", type=int, default=1, help="captures' seed for testing (default 1)")
    parser.add_argument("--partial-fraction", type=float, default=0.3, help="share of partly hidden views")
    parser.add_argument("--min-confidence", type=float, default=0.6, help="as perception_node's default")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--histogram-maps", default="sqrt,none", help="classifiers to compare (ObjectClassifier "
                        "histogram_map), comma-separated (default %(default)s)")
    args = parser.parse_args(argv)
    course = [item.name for item in read_pick_list(config_path("pick_list_3.yaml"))]
    trained, pair, distractors = course + list(LOOKALIKES), list(LOOKALIKES), list(DISTRACTORS)
    started = time.perf_counter()
    train = capture(trained, args.captures, args.train_seed, args)
    test = capture(trained + distractors, args.test_captures, args.test_seed, args)
    print(f"captured {len(train)} training and {len(test)} test views in {time.perf_counter() - started:.0f} s",
          file=sys.stderr)
    print(f"trained on {len(trained)} objects x {args.captures} captures (seed {args.train_seed}), tested on "
          f"{args.test_captures} captures each (seed {args.test_seed}), min confidence {args.min_confidence}, "
          f"{100 * args.partial_fraction:g}% partly hidden views")
    for histogram_map in args.histogram_maps.split(","):
        classifier = ObjectClassifier(DEFAULT_FEATURES, histogram_map=histogram_map)
        report(classifier.fit(train.features, train.labels), test, course, pair, distractors, args.min_confidence)
    return 0


def shows_band(cluster, band_hsv, min_points=3):
    """Whether a cluster shows the look-alike's label band: min_points of its colours within 8 degrees of the band's
    hue, with at least 0.75 of its saturation and value (shading darkens; ground truth for this report only)."""
    hsv = rgb_to_hsv(unpack_rgb(cluster[:, 3]))
    hue, sat, val = band_hsv
    off_hue = np.abs((hsv[:, 0] * 360 - hue + 180) % 360 - 180)
    near = (off_hue < 8) & (hsv[:, 1] >= 0.75 * sat) & (hsv[:, 2] >= 0.75 * val)
    return int(near.sum()) >= min_points


def report(classifier, test, course, pair, distractors, min_confidence):
    labels, _ = classifier.predict_with_confidence(test.features, min_confidence, reject_novel=True)
    truth, partial = test.labels, test.partial
    is_pair, is_distractor = np.isin(truth, pair), np.isin(truth, distractors)
    is_course = np.isin(truth, course)
    swapped = is_pair & np.isin(labels, pair) & (labels != truth)
    # a view of the banded one that shows none of its band is the plain one's twin: nothing can tell them apart
    bandless = is_pair & np.array([LOOKALIKES[t].patch is not None and not shows_band(c, LOOKALIKES[t].patch)
                                   if t in LOOKALIKES else False for t, c in zip(truth, test.clusters)])
    wrong = (labels != truth) & (labels != UNKNOWN_LABEL)
    rows = [
        ("look-alike pair told apart", is_pair, labels == truth),
        ("look-alike pair swapped", is_pair, swapped),
        ("  of them showing none of the band", is_pair, swapped & bandless),
        ("course objects labelled", is_course, labels == truth),
        ("course objects wrong", is_course, wrong),
        ("distractors accepted", is_distractor, labels != UNKNOWN_LABEL),
    ]
    width = max(len(r[0]) for r in rows)
    print(f"\nhistogram map {classifier.histogram_map}\n{'':<{width}}  {'full views':>18}  {'partial views':>18}"
          f"  {'all views':>18}")
    for name, views, hit in rows:
        print(f"{name:<{width}}  {share(hit[views & ~partial]):>18}  {share(hit[views & partial]):>18}"
              f"  {share(hit[views]):>18}")
    print("accepted distractors by the label given:")
    for name in distractors:
        given = labels[truth == name]
        accepted = given[given != UNKNOWN_LABEL]
        names, counts = np.unique(accepted, return_counts=True)
        print(f"  {name:<10} {len(accepted)}/{len(given)}  " + ", ".join(f"{n} {c}" for n, c in zip(names, counts)))


if __name__ == "__main__":
    sys.exit(main())
