"""`render_scene`: write a PNG of each scene as the robot's head camera sees it (results/scene_<n>.png)."""
import argparse
import os
import sys
import time

from ..atomic import atomic_write_png
from ..resources import results_dir
from ..sim.camera_config import CameraConfig
from ..sim.world import Simulator
from ..validation import InputError


def build_parser():
    parser = argparse.ArgumentParser(
        prog="render_scene",
        description="Render each scene from the PR2's head camera (pybullet TinyRenderer, no display) to PNG files.")
    parser.add_argument("scenes", nargs="*", default=["1", "2", "3"],
                        help="scene names or paths (default: 1 2 3 = config/worlds/test1..3.yaml)")
    parser.add_argument("--out", default=str(results_dir()), help="output folder (default: %(default)s)")
    parser.add_argument("--models-dir", action="append", default=[],
                        help="a model library searched before the built-in models (repeatable)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    camera = CameraConfig(width=args.width, height=args.height, noise=False)
    for scene in args.scenes:
        try:
            with Simulator(models_dirs=args.models_dir, camera=camera) as sim:
                sim.load_scene(scene)
                tick = time.perf_counter()
                frame = sim.capture()
                elapsed = time.perf_counter() - tick
                stem = sim.scene.name if sim.scene.test_scene_num is None else f"scene_{sim.scene.test_scene_num}"
                path = os.path.join(args.out, f"{stem}.png")
                atomic_write_png(path, frame.rgb)
        except InputError as exc:
            print(f"render_scene: {exc}", file=sys.stderr)
            return 2
        print(f"{path}: {len(frame.points)} points, render + back-projection {elapsed * 1000:.0f} ms")
    return 0
