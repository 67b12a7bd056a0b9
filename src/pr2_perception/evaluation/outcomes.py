"""The outcome of a pick, from the simulator's state (evaluation only, never the manipulation path): whether an
object is inside a dropbox, and which objects were knocked."""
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
