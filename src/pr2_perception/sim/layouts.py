"""Seeded random layouts of the RoboND objects on the main table, for everyone's own variety (ROS-free).

A layout is a world (the course's fixtures, as in config/worlds/test1.yaml) with 3..8 of the eight objects at random
positions and yaws on the table top, upright, footprints at least `min_gap_m` apart and inside the top, and a pick
list of those objects in a random order with random red/green groups. The same seed gives the same layout whatever
the machine: everything is drawn from numpy's default_rng(seed).

Footprints come from the model library (ModelInfo.bounds in the model frame), so a user library with other object
sizes gets layouts that fit its models.
"""
import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np
import yaml

from ..atomic import atomic_write_text
from .procedural import MAIN_TABLE_TOP, MAIN_TABLE_TOP_Z, OBJECTS
from .world import Placement, SceneError, SceneSpec

GROUPS = ("red", "green")
LAYOUT_SCENE_BASE = 100               # a layout's test_scene_num is this + its seed (its output: output_<n>.yaml)
TABLE_CENTRE_XY = (0.6, 0.0)          # the main table of the course's worlds (config/worlds/test1.yaml)


@dataclass(frozen=True)
class Layout:
    seed: int
    scene: SceneSpec
    pick_list: Tuple[Tuple[str, str], ...]        # (name, group) in pick order

    def world_dict(self):
        """The world as a config/worlds-style mapping (yaml.safe_dump-able)."""
        def entry(pl):
            out = {"name": pl.name, "model": pl.model, "position": [round(float(v), 4) for v in pl.position]}
            for key in ("roll", "pitch", "yaw"):
                if getattr(pl, key):
                    out[key] = round(float(getattr(pl, key)), 4)
            if pl.on_top_of:
                out["on_top_of"] = pl.on_top_of
            return out
        data = {"name": self.scene.name}
        if self.scene.test_scene_num is not None:
            data["test_scene_num"] = self.scene.test_scene_num
        data["fixtures"] = [entry(f) for f in self.scene.fixtures]
        data["objects"] = [entry(o) for o in self.scene.objects]
        return data

    def pick_list_dict(self):
        """The pick list in the course's rosparam format ({object_list: [{name, group}, ...]})."""
        return {"object_list": [{"name": n, "group": g} for n, g in self.pick_list]}

    def write(self, folder):
        """<folder>/<name>.yaml (world) and <folder>/pick_list_<name>.yaml, atomically; returns both paths."""
        import os
        world = os.path.join(folder, f"{self.scene.name}.yaml")
        picks = os.path.join(folder, f"pick_list_{self.scene.name}.yaml")
        atomic_write_text(world, f"# random layout, seed {self.seed} (pr2_perception.sim.layouts)\n"
                          + yaml.safe_dump(self.world_dict(), sort_keys=False))
        atomic_write_text(picks, yaml.safe_dump(self.pick_list_dict(), sort_keys=False))
        return world, picks


def footprint(bounds, x, y, yaw):
    """(4, 2) corners of a model's x-y bounds turned by yaw and moved to (x, y)."""
    (x0, y0, _), (x1, y1, _) = bounds
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    return corners @ np.array([[c, s], [-s, c]]) + (x, y)


def _separated(a, b, gap):
    """True when convex polygons a and b (corners in order) are at least `gap` apart (separating-axis test with
    every edge normal, each polygon pushed out by the gap)."""
    for poly in (a, b):
        for i in range(len(poly)):
            edge = poly[(i + 1) % len(poly)] - poly[i]
            normal = np.array([-edge[1], edge[0]]) / max(np.hypot(*edge), 1e-12)
            pa, pb = a @ normal, b @ normal
            if pa.max() + gap <= pb.min() or pb.max() + gap <= pa.min():
                return True
    return False


def random_layout(seed, library=None, names=None, min_objects=3, max_objects=8, min_gap_m=0.02,
                  edge_margin_m=0.02, fixtures=None, test_scene_num=None, attempts=200) -> Layout:
    """The layout of a seed. library: a ModelLibrary for the objects' footprints (default: the built-in sizes);
    names: the objects to draw from (default the eight RoboND objects); fixtures: the world's fixtures (default
    those of config/worlds/test1.yaml). Raises SceneError when the objects cannot be fitted."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise SceneError(f"layout seed = {seed!r}: must be a whole number >= 0")
    names = list(names or OBJECTS)
    if not 1 <= min_objects <= max_objects <= len(names):
        raise SceneError(f"layout: need 1 <= min_objects ({min_objects}) <= max_objects ({max_objects}) <= "
                         f"{len(names)} objects")
    rng = np.random.default_rng(int(seed))
    count = int(rng.integers(min_objects, max_objects + 1))
    chosen = [names[i] for i in rng.permutation(len(names))[:count]]
    bounds = {n: _bounds(library, n) for n in chosen}
    half_x, half_y = MAIN_TABLE_TOP[0] / 2 - edge_margin_m, MAIN_TABLE_TOP[1] / 2 - edge_margin_m
    cx, cy = TABLE_CENTRE_XY
    placed: List[Tuple[str, float, float, float, np.ndarray]] = []
    for name in chosen:
        for _ in range(attempts):
            yaw = float(rng.uniform(-math.pi, math.pi))
            x, y = float(rng.uniform(cx - half_x, cx + half_x)), float(rng.uniform(cy - half_y, cy + half_y))
            poly = footprint(bounds[name], x, y, yaw)
            inside = (poly[:, 0].min() >= cx - half_x and poly[:, 0].max() <= cx + half_x
                      and poly[:, 1].min() >= cy - half_y and poly[:, 1].max() <= cy + half_y)
            if inside and all(_separated(poly, other[4], min_gap_m) for other in placed):
                placed.append((name, x, y, yaw, poly))
                break
        else:
            raise SceneError(f"layout seed {seed}: no room for {name} after {attempts} tries")
    groups = [GROUPS[int(g)] for g in rng.integers(0, 2, size=count)]
    order = rng.permutation(count)
    if fixtures is None:
        fixtures = SceneSpec.load("test1").fixtures
    objects = tuple(Placement(name=n, model=n, position=(x, y, MAIN_TABLE_TOP_Z), yaw=yaw)
                    for n, x, y, yaw, _ in placed)
    scene = SceneSpec(name=f"layout_{int(seed)}", test_scene_num=test_scene_num, fixtures=tuple(fixtures),
                      objects=objects)
    return Layout(int(seed), scene, tuple((placed[i][0], groups[i]) for i in order))


def _bounds(library, name) -> tuple:
    if library is None:
        sx, sy, sz = OBJECTS[name].size
        return (-sx / 2, -sy / 2, 0.0), (sx / 2, sy / 2, sz)
    return library.info(name).bounds


def layout_scene_num(seed):
    return LAYOUT_SCENE_BASE + int(seed)


def layout_from_name(name, library=None) -> Optional[Layout]:
    """`layout_<seed>` (or `layout:<seed>`) -> that seed's layout (test_scene_num 100 + seed); else None."""
    for prefix in ("layout_", "layout:"):
        if str(name).startswith(prefix) and str(name)[len(prefix):].isdigit():
            seed = int(str(name)[len(prefix):])
            return random_layout(seed, library, test_scene_num=layout_scene_num(seed))
    return None


__all__ = ["Layout", "random_layout", "layout_from_name", "layout_scene_num", "footprint", "GROUPS",
           "LAYOUT_SCENE_BASE"]
