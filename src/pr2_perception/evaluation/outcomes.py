"""The outcome of a pick, from the simulator's state (evaluation only, never the manipulation path): whether an
object is inside a dropbox, which objects were knocked, which of those the robot held ended outside every box; and
how far a measured rate can be trusted."""
import math

import numpy as np

KNOCK_DISTANCE_M = 0.02


def in_dropbox(obj_min, obj_max, box_min, box_max, tolerance_m=0.02):
    """The object is in the dropbox: the centre of its AABB over the box, its AABB footprint within the box's (x-y,
    with tolerance: a bottle leaning on a wall pokes its bounding box, with pybullet's collision margin, a little
    beyond the wall) and its bottom below the rim. One resting on the rim, or hanging over a wall, is not."""
    obj_min, obj_max = np.asarray(obj_min), np.asarray(obj_max)
    box_min, box_max = np.asarray(box_min), np.asarray(box_max)
    centre = (obj_min[:2] + obj_max[:2]) / 2
    return bool(np.all(centre > box_min[:2]) and np.all(centre < box_max[:2])
                and np.all(obj_min[:2] >= box_min[:2] - tolerance_m)
                and np.all(obj_max[:2] <= box_max[:2] + tolerance_m) and obj_min[2] < box_max[2])


def knocked_objects(before, after, names, table, exclude=()):
    """Objects that stood on the table before and moved > KNOCK_DISTANCE_M or fell off it."""
    knocked = []
    for name in names:
        if name in exclude or name not in before or name not in after:
            continue
        b, a = before[name], after[name]
        if table is not None and not _on_table(b, table):
            continue                                  # already in a dropbox (or on the floor)
        moved = float(np.linalg.norm(np.subtract(a.position, b.position)))
        if moved > KNOCK_DISTANCE_M or (table is not None and not _on_table(a, table)):
            knocked.append(name)
    return knocked


def _on_table(state, table, tol=0.02):
    cx, cy = (state.aabb_min[0] + state.aabb_max[0]) / 2, (state.aabb_min[1] + state.aabb_max[1]) / 2
    return (table.aabb_min[0] - tol <= cx <= table.aabb_max[0] + tol and table.aabb_min[1] - tol <= cy
            <= table.aabb_max[1] + tol and state.aabb_min[2] > table.aabb_max[2] - tol)


def ended_outside(final, held, table=None):
    """Of the objects the robot held (names in `held`), those whose final state (`final`: name -> state with
    aabb_min, aabb_max and model) is neither inside a dropbox (any state whose model is "dropbox") nor on the
    `table` (a put-back, a grasp that did not hold): let go outside a box, lost on the way, or pushed out of a box
    after they were placed there. Sorted names."""
    boxes = [s for s in final.values() if s.model == "dropbox"]
    return sorted(name for name in set(held) if name in final and not (
        any(in_dropbox(final[name].aabb_min, final[name].aabb_max, b.aabb_min, b.aabb_max) for b in boxes)
        or (table is not None and _on_table(final[name], table))))


def wilson_interval(successes, trials, z=1.96):
    """The Wilson score interval (95 % with the default z) of a success rate: (low, high), (0, 1) for no trials.
    Thirty layouts hold ~190 items, so a rate's interval is some percent wide: which of two runs placed more may
    be chance."""
    if trials <= 0:
        return 0.0, 1.0
    p_hat = successes / trials
    centre = (p_hat + z * z / (2 * trials)) / (1 + z * z / trials)
    half = z * math.sqrt(p_hat * (1 - p_hat) / trials + z * z / (4 * trials * trials)) / (1 + z * z / trials)
    return max(0.0, centre - half), min(1.0, centre + half)
