"""Dropbox placement (ROS-free): where in a dropbox to release the next item."""
import numpy as np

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
