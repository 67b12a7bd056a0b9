#!/usr/bin/env python3
"""Feature benchmark: time to compute the classifier's features (HSV + normal histograms + shape) for one cluster
of about 2,000 points as the classifier sees it at run time (the pipeline's 1 cm-downsampled cluster of a large
box on the synthetic tabletop, subsampled to the size). The features are the same numpy code for every backend.
Target: < 5 ms.   OMP_NUM_THREADS=1 python3 bench/features_bench.py [--points 2000] [--runs 50]
"""
import argparse
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

import numpy as np  # noqa: E402

from pr2_perception.perception.features import FeatureConfig, compute_color_histograms, extract_features  # noqa: E402
from pr2_perception.perception.pipeline import PerceptionPipeline  # noqa: E402
from pr2_perception.sim.synthetic import Box, render_tabletop  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--points", type=int, default=2000)
    parser.add_argument("--runs", type=int, default=50)
    args = parser.parse_args(argv)
    big_box = Box("big_box", 0.6, 0.0, (0.32, 0.45, 0.35), 0.4, (200, 60, 40), (240, 230, 200))
    result = PerceptionPipeline().run(render_tabletop(objects=[big_box], seed=0).points)
    source = result.clusters[0]  # downsampled, like every cluster the classifier is given
    rng = np.random.default_rng(0)
    cluster = source[rng.choice(len(source), size=min(args.points, len(source)), replace=False)]
    config = FeatureConfig(include_shape=True)
    print(f"cluster of {len(cluster)} points, {config.n_features} features, median of {args.runs} runs, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}")
    print(f"{'all features (ms)':>17}{'colour hist (ms)':>18}")
    extract_features(cluster, config)  # warm-up
    full, colour = [], []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        extract_features(cluster, config)
        t1 = time.perf_counter()
        compute_color_histograms(cluster, True, config.color_bins)
        t2 = time.perf_counter()
        full.append(t1 - t0), colour.append(t2 - t1)
    print(f"{statistics.median(full) * 1000:>17.2f}{statistics.median(colour) * 1000:>18.2f}")

if __name__ == "__main__":
    main()
