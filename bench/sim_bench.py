#!/usr/bin/env python3
"""Simulator benchmark: per-frame time of TinyRenderer rendering + back-projection, the noise model, and the
conversion to a PointCloud2 message, for each test scene (the target is well under 0.5 s per 640x480 frame).

    python3 bench/sim_bench.py [--runs 7] [--width 640 --height 480]
"""
import argparse
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "src"))

import numpy as np  # noqa: E402

from pr2_perception.sim.camera import CameraConfig, add_noise  # noqa: E402
from pr2_perception.sim.world import Simulator  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    args = parser.parse_args(argv)
    try:
        from pr2_perception.perception.cloud import array_to_cloud_msg
        array_to_cloud_msg(np.zeros((1, 4), np.float32))
    except ImportError:
        array_to_cloud_msg = None  # no sensor_msgs here: the message column is skipped

    camera = CameraConfig(width=args.width, height=args.height, noise=False)
    print(f"{args.width}x{args.height}, median of {args.runs} frames (ms)")
    print(f"{'scene':<7}{'load+settle':>12}{'render':>9}{'noise':>8}{'to msg':>8}{'total':>8}{'points':>9}")
    for scene in (1, 2, 3):
        tick = time.perf_counter()
        with Simulator(camera=camera, seed=scene) as sim:
            sim.load_scene(scene)
            load = time.perf_counter() - tick
            rng = np.random.default_rng(0)
            render, noise, to_msg = [], [], []
            for _ in range(args.runs):
                t0 = time.perf_counter()
                clean = sim.capture()
                t1 = time.perf_counter()
                noisy = add_noise(clean, 0.02, 0.025, rng)
                t2 = time.perf_counter()
                if array_to_cloud_msg is not None:
                    array_to_cloud_msg(noisy.points)
                t3 = time.perf_counter()
                render.append(t1 - t0), noise.append(t2 - t1), to_msg.append(t3 - t2)
        med = [statistics.median(x) * 1000 for x in (render, noise, to_msg)]
        print(f"{scene:<7}{load * 1000:>12.0f}{med[0]:>9.0f}{med[1]:>8.0f}{med[2]:>8.0f}{sum(med):>8.0f}"
              f"{len(noisy.points):>9}")


if __name__ == "__main__":
    main()
