"""Seeded cluttered layouts for perception benchmarks and tests (ROS-free): objects placed next to each other at a
controlled gap (0: touching), distractor models among them, and occluders between the camera and an object.

Where sim.layouts spreads the objects out for pick and place (at least ~2 cm apart), a clutter layout chains them:
each new object is put beside one already placed, in a random direction and yaw, so that its footprint lies exactly
`gap_m` from that neighbour's (and no closer to any other). Same seed, same layout, on any machine.

Touching (gap 0) is placed CONTACT_CLEARANCE_M apart: boxes set down exactly face to face interpenetrate by the
collision margin, and the physics pushes them apart hard enough to throw one off the table (measured: in 10 of 12
layouts). The clearance is below the camera's point spacing on the table (about 2 mm), so they look touching.
"""
import math
from dataclasses import dataclass
from typing import Sequence, Tuple

import numpy as np

from .layouts import TABLE_CENTRE_XY, footprint
from .procedural import DESIGNS, MAIN_TABLE_TOP, MAIN_TABLE_TOP_Z
from .world import Placement, SceneError, SceneSpec

CONTACT_CLEARANCE_M = 0.001


@dataclass(frozen=True)
class ClutterLayout:
    seed: int
    gap_m: float
    scene: SceneSpec
    objects: Tuple[str, ...]        # the scene's object names (trained objects and distractors)
    distractors: Tuple[str, ...]    # which of them the classifier was never trained on
    occluders: Tuple[str, ...]      # which are only there to hide part of another object


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def _inside(point, poly):
    sign = None
    for i in range(len(poly)):
        edge, rel = poly[(i + 1) % len(poly)] - poly[i], point - poly[i]
        cross = edge[0] * rel[1] - edge[1] * rel[0]
        if abs(cross) < 1e-15:
            continue
        if sign is None:
            sign = cross > 0
        elif (cross > 0) != sign:
            return False
    return True


def polygon_distance(a, b):
    """Euclidean distance between two convex polygons (corners in order); 0 when they overlap or touch."""
    if any(_inside(p, b) for p in a) or any(_inside(p, a) for p in b):
        return 0.0
    best = math.inf
    for poly, other in ((a, b), (b, a)):
        for p in poly:
            for i in range(len(other)):
                best = min(best, _segment_distance(p, other[i], other[(i + 1) % len(other)]))
    return best


def _bounds(library, name):
    if library is None:
        sx, sy, sz = DESIGNS[name].size
        return (-sx / 2, -sy / 2, 0.0), (sx / 2, sy / 2, sz)
    return library.info(name).bounds


def _beside(anchor_poly, anchor_xy, bounds, direction, yaw, gap_m):
    """Centre (x, y) along `direction` from the anchor's centre where the new footprint is gap_m from the anchor."""
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = (lo + hi) / 2
        xy = anchor_xy + mid * direction
        if polygon_distance(anchor_poly, footprint(bounds, *xy, yaw)) < gap_m:
            lo = mid
        else:
            hi = mid
    return anchor_xy + hi * direction


def clutter_layout(seed, gap_m, names: Sequence[str], n_objects=5, distractors: Sequence[str] = (), occluders=0,
                   library=None, fixtures=None, edge_margin_m=0.02, attempts=300) -> ClutterLayout:
    """A seed's cluttered layout: n_objects drawn from `names`, plus each of `distractors`, chained at gap_m;
    `occluders` of the objects (the tallest ones) are moved in front of another object, towards the camera, so
    that it is partly hidden. Raises SceneError when the objects cannot be fitted on the table."""
    if not (isinstance(gap_m, (int, float)) and gap_m >= 0):
        raise SceneError(f"gap_m = {gap_m!r}: must be >= 0")
    rng = np.random.default_rng([int(seed), int(round(gap_m * 1e4))])
    placed_gap_m = max(float(gap_m), CONTACT_CLEARANCE_M)
    chosen = [names[i] for i in rng.permutation(len(names))[:n_objects]] + list(distractors)
    order = [chosen[i] for i in rng.permutation(len(chosen))]
    half_x, half_y = MAIN_TABLE_TOP[0] / 2 - edge_margin_m, MAIN_TABLE_TOP[1] / 2 - edge_margin_m
    cx, cy = TABLE_CENTRE_XY

    def on_table(poly):
        return (poly[:, 0].min() >= cx - half_x and poly[:, 0].max() <= cx + half_x
                and poly[:, 1].min() >= cy - half_y and poly[:, 1].max() <= cy + half_y)

    for _ in range(attempts):   # whole layouts: a chain that runs off the table starts again
        placed = []
        for k, name in enumerate(order):
            bounds, yaw = _bounds(library, name), float(rng.uniform(-math.pi, math.pi))
            if k == 0:
                xy = np.array([cx + rng.uniform(-0.08, 0.08), cy + rng.uniform(-0.15, 0.15)])
            else:
                anchor = placed[int(rng.integers(len(placed)))]
                theta = float(rng.uniform(-math.pi, math.pi))
                xy = _beside(anchor[4], np.array(anchor[1:3]), bounds, np.array([math.cos(theta), math.sin(theta)]),
                             yaw, placed_gap_m)
            poly = footprint(bounds, *xy, yaw)
            if not on_table(poly) or any(polygon_distance(poly, other[4]) < placed_gap_m - 1e-4 for other in placed):
                break
            placed.append((name, float(xy[0]), float(xy[1]), yaw, poly))
        if len(placed) == len(order):
            break
    else:
        raise SceneError(f"clutter layout seed {seed}, gap {gap_m} m: {len(order)} objects do not fit the table")
    hidden = []
    for _ in range(occluders):
        placed, moved = _occlude(placed, library, rng, on_table, placed_gap_m)
        if moved:
            hidden.append(moved)
    fixtures = SceneSpec.load("test1").fixtures if fixtures is None else fixtures
    objects = tuple(Placement(name=n, model=n, position=(x, y, MAIN_TABLE_TOP_Z), yaw=yaw)
                    for n, x, y, yaw, _ in placed)
    scene = SceneSpec(name=f"clutter_{int(seed)}_{gap_m * 100:g}cm", test_scene_num=None, fixtures=tuple(fixtures),
                      objects=objects)
    return ClutterLayout(int(seed), float(gap_m), scene, tuple(order), tuple(distractors), tuple(hidden))


def _occlude(placed, library, rng, on_table, gap_m):
    """Move the tallest object (not yet moved) in front of a shorter one, towards the camera (-x), so it hides
    the lower part of that object's front. Returns the new placements and the name moved (None if none fit)."""
    heights = {p[0]: _bounds(library, p[0])[1][2] for p in placed}
    by_height = sorted(placed, key=lambda p: -heights[p[0]])
    for tall in by_height:
        for target in sorted(placed, key=lambda p: heights[p[0]]):
            if target is tall or heights[target[0]] >= heights[tall[0]]:
                continue
            rest = [p for p in placed if p is not tall]
            bounds, yaw = _bounds(library, tall[0]), tall[3]
            xy = _beside(target[4], np.array(target[1:3]), bounds, np.array([-1.0, rng.uniform(-0.2, 0.2)]), yaw,
                         max(gap_m, 0.01))
            poly = footprint(bounds, *xy, yaw)
            if on_table(poly) and all(polygon_distance(poly, o[4]) >= max(gap_m, 0.01) - 1e-4 for o in rest):
                return rest + [(tall[0], float(xy[0]), float(xy[1]), yaw, poly)], tall[0]
    return placed, None


__all__ = ["ClutterLayout", "clutter_layout", "polygon_distance"]
