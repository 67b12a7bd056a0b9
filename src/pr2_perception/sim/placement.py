"""Dropbox placement and the outcome checks of a pick (ROS-free): where in a dropbox to release the next item, and,
from the simulator's state (evaluation only), whether an object is inside a dropbox and which objects were knocked.
"""
import numpy as np

KNOCK_DISTANCE_M = 0.02
# Where along a dropbox's long axis (offset from its centre) the gripper can release, gripper down: measured for the
# RoboND boxes at y = +-0.71 with the PR2 stand-in (x in [-0.10, 0.20] reachable); drop_slots() ranks offsets per item.
SLOT_RANGE = (-0.10, 0.20)


def drop_slots(placed, half_length, slot_range, half_interior, depth_m=0.19, step_m=0.01):
    """Release offsets along a dropbox's long axis, best first, for an item half_length long (along the axis)
    given the items already dropped there [(offset, half length, height)]: an offset costs the overlap with each
    earlier item weighted by its height, heavily when it stands out of the box (an item dropped on it would rest
    above the rim); ties go to offsets far from the middle (pack from the ends). Returns [(offset, top of what is
    under it, above the box floor)]."""
    lo = max(slot_range[0], -half_interior + half_length)
    hi = min(slot_range[1], half_interior - half_length)
    if lo > hi:                                   # longer than the box allows: its middle
        lo = hi = (slot_range[0] + slot_range[1]) / 2
    ranked = []
    for x in np.arange(lo, hi + 1e-9, step_m):
        cost, under = 0.0, 0.0
        for offset, half, height in placed:
            overlap = min(x + half_length, offset + half) - max(x - half_length, offset - half)
            if overlap > 0:
                cost += overlap * (height + (10.0 if height > depth_m - 0.02 else 0.0))
                under = max(under, height)
        ranked.append((round(cost, 6), -abs(float(x)), float(x), under))
    ranked.sort()
    return [(x, under) for _, _, x, under in ranked]


def in_dropbox(obj_min, obj_max, box_min, box_max, tolerance_m=0.01):
    """The object's AABB footprint lies within the dropbox's (x-y, with tolerance) and its bottom is below the rim."""
    obj_min, obj_max = np.asarray(obj_min), np.asarray(obj_max)
    box_min, box_max = np.asarray(box_min), np.asarray(box_max)
    return bool(np.all(obj_min[:2] >= box_min[:2] - tolerance_m) and np.all(obj_max[:2] <= box_max[:2] + tolerance_m)
                and obj_min[2] < box_max[2])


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
