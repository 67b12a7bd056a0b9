"""Dropbox placement (ROS-free): the dropbox as the collision map shows it, and where in it to release the next
item."""
import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

# Where along a dropbox's long axis (offset from its centre) the gripper can release, gripper down, with the robot
# standing square to the table: measured for the course's boxes at y = +-0.71 with the PR2 stand-in (x in
# [-0.10, 0.22] reachable at the carry heights). Beyond it the executor turns the base towards the box; drop_slots()
# ranks offsets per item, these first.
SLOT_RANGE = (-0.10, 0.22)
# A slender item (drop_slots: at least SLENDER_RATIO times as tall as its narrow side, a glue bottle) tips as it lands
# on the floor or on what is under it; it keeps TIP_ROOM_FRACTION of its height over its narrow side from earlier
# items. Giving the same room to every item taller than its narrow side (snack boxes, books) had lost an item in 3
# of the first 9 built-in layouts, 2 of them dropped (layouts_bench layouts 0, 2 and 18).
SLENDER_RATIO = 2.5
TIP_ROOM_FRACTION = 0.5
# What drop_slots adds to a slot where the item would rest with its middle above the box's rim (on what is there):
# more than any overlap costs, so every slot where it ends lower comes first (a standing book let go on a biscuit
# box fell out over the far wall: layouts_bench --course-fixtures layout 6)
OUT_OF_BOX_COST = 100.0
# drop_slots never offers a slot on what reaches this close to the rim (depth_m): the item would rest with its
# bottom at the rim or above it, out of the box however it lands (a soap let go on a standing snack box, 0.23 m over
# the floor, stayed on it: layouts_bench layout 19)
RIM_MARGIN_M = 0.01


def is_slender(half_along, half_across, height_m):
    """Whether an item of this footprint (half sides) and height tips as it lands (SLENDER_RATIO)."""
    return height_m >= SLENDER_RATIO * 2 * min(half_along, half_across)


def drop_slots(placed, half_along, half_across, slot_range, half_interior, half_interior_across, depth_m=0.19,
               step_m=0.01, clearance_m=0.03, wall_margin_m=0.02, min_apart_m=0.0, turnable=False, reach_first=None,
               height_m=0.0, in_box_only=False):
    """Where to release the next item in a dropbox, best first: (along, across) offsets from the box's centre (along
    its long side and across it) for an item whose footprint there is half_along x half_across, given the items
    already dropped [(along, across, half along, half across, height)].

    An offset costs its footprint's overlap with each earlier one (grown by clearance_m: a dropped item lands some
    cm from where it was let go, 5 cm once in layouts_bench's layout 26) weighted by that item's height, heavily
    when it stands out of the box (an item dropped on it would rest above the rim). Ties go to offsets within
    reach_first (along; the gripper gets there without the base turning), then far from the middle along the box,
    then to its centre line: items pack from the ends, side by side where they fit, before any lands on another
    (layouts_bench --budget 0: 160 of 187 placed this way, 157 with the centre line first).
    height_m, the item's own height: a slender one (SLENDER_RATIO) keeps TIP_ROOM_FRACTION of its height over its
    narrow side from earlier items when that is more than clearance_m (a glue bottle let go 3 cm beside a standing
    book had tipped onto it and come to rest across the rim: pick_place_bench scene 2, seed 1); a slot where it
    would rest with its middle above the rim (depth_m over the floor), on what is there, costs OUT_OF_BOX_COST more,
    or is left out with in_box_only (a new slot after the item touched down standing out of the box: one standing
    out again had been let go on what it touched, above the rim); one on what reaches the rim (RIM_MARGIN_M) is
    always left out: a box with none other is full for the item (returns []).
    Across, a footprint keeps wall_margin_m more from the walls than half_interior_across
    says (a box estimated from its points comes out ~2 cm wider than it is). turnable: the item may also go in a
    quarter turn round (its footprint half_across x half_along). min_apart_m > 0 keeps only offsets that far from
    every better one the same way round (distinct places to try). Returns [(along, across, top of what is under it,
    above the box's floor, turned a quarter turn)]."""
    if is_slender(half_along, half_across, height_m):
        clearance_m = max(clearance_m, TIP_ROOM_FRACTION * (height_m - 2 * min(half_along, half_across)))
    grids = [_slot_grid(placed, half_along, half_across, slot_range, half_interior, half_interior_across, depth_m,
                        step_m, clearance_m, wall_margin_m, height_m)]
    if turnable:
        grids.append(_slot_grid(placed, half_across, half_along, slot_range, half_interior, half_interior_across,
                                depth_m, step_m, clearance_m, wall_margin_m, height_m))
    x, y, cost, under = (np.concatenate([g[k] for g in grids]) for k in range(4))
    turned = np.concatenate([np.full(len(g[0]), k == 1) for k, g in enumerate(grids)])
    keep = under < depth_m - RIM_MARGIN_M
    if in_box_only:
        keep &= ~_stands_out(under, height_m, depth_m)
    x, y, cost, under, turned = x[keep], y[keep], cost[keep], under[keep], turned[keep]
    far = np.zeros(len(x)) if reach_first is None else ((x < reach_first[0] - 1e-9) | (x > reach_first[1] + 1e-9))
    order = np.lexsort((np.round(np.abs(y), 8), -np.round(np.abs(x), 8), far, np.round(cost, 8)))
    slots = []
    for i in order:
        if min_apart_m > 0 and any(t == turned[i] and math.hypot(x[i] - a, y[i] - b) < min_apart_m
                                   for a, b, _, t in slots):
            continue
        slots.append((float(x[i]), float(y[i]), float(under[i]), bool(turned[i])))
    return slots


def placed_tops(box, placed, step_m=0.02):
    """Points over the footprints of items already dropped in `box` (a DropboxEstimate; placed as drop_slots takes
    it), at their tops: (N,3), world frame. What the collision map, made before they were dropped, does not show."""
    pts = []
    for along, across, half_along, half_across, height in placed:
        a, c = (np.append(np.arange(m - h, m + h, step_m), m + h) for m, h in ((along, half_along),
                                                                            (across, half_across)))
        a, c = (g.ravel() for g in np.meshgrid(a, c, indexing="ij"))
        x, y = box.point_at(a, c)
        pts.append(np.column_stack([x, y, np.full(len(a), box.inner_floor_z + height)]))
    return np.vstack(pts) if pts else np.zeros((0, 3))


def _slot_grid(placed, half_along, half_across, slot_range, half_interior, half_interior_across, depth_m, step_m,
               clearance_m, wall_margin_m, height_m):
    """drop_slots' candidate offsets for one footprint: along, across, cost, top of what is under each."""
    lo = max(slot_range[0], -half_interior + half_along)
    hi = min(slot_range[1], half_interior - half_along)
    if lo > hi:                                   # longer than the box allows: its middle
        lo = hi = (slot_range[0] + slot_range[1]) / 2
    reach_across = max(half_interior_across - half_across - wall_margin_m, 0.0)
    alongs = np.arange(lo, hi + 1e-9, step_m)
    out = np.append(np.arange(0.0, reach_across, step_m), reach_across)    # from the centre line to the walls
    acrosses = np.unique(np.concatenate([-out, out]))
    x, y = (a.ravel() for a in np.meshgrid(alongs, acrosses, indexing="ij"))
    cost, under = np.zeros(len(x)), np.zeros(len(x))
    for offset, side, half, half_side, height in placed:
        along = np.minimum(x + half_along, offset + half) - np.maximum(x - half_along, offset - half)
        across = np.minimum(y + half_across, side + half_side) - np.maximum(y - half_across, side - half_side)
        near = np.clip(along + clearance_m, 0.0, None) * np.clip(across + clearance_m, 0.0, None)
        cost += near * (height + (10.0 if height > depth_m - 0.02 else 0.0))
        under = np.where((along > 0) & (across > 0), np.maximum(under, height), under)
    cost += np.where(_stands_out(under, height_m, depth_m), OUT_OF_BOX_COST, 0.0)
    return x, y, cost, under


def _stands_out(under, height_m, depth_m):
    """An item height_m tall resting on `under` (over the floor) has its middle above a box depth_m deep."""
    return under + 0.5 * height_m > depth_m


@dataclass(frozen=True)
class DropboxEstimate:
    """An open box as the collision map shows it around a place pose (world frame)."""
    centre: tuple            # (x, y): the place pose's (the course's place pose is the box's origin)
    long_yaw: float          # direction of the box's long side, in (-pi/2, pi/2] (facing +x)
    half_long: float         # outer half extents along and across the long side
    half_short: float
    rim_z: float             # top of the walls
    floor_z: float           # what the box stands on (its bottom)
    points: int              # map points the estimate stands on
    inner_floor_z: float = None   # its floor inside, as seen (default: 1 cm over floor_z)

    def __post_init__(self):
        if self.inner_floor_z is None:
            object.__setattr__(self, "inner_floor_z", self.floor_z + 0.01)

    def inner_half_long(self, wall_m=0.015):
        return self.half_long - wall_m

    def inner_half_short(self, wall_m=0.015):
        return self.half_short - wall_m

    def point_at(self, offset_m, across_m=0.0):
        """(x, y) `offset_m` from the centre along the long side and `across_m` across it (to its left, facing
        along the long side)."""
        c, s = math.cos(self.long_yaw), math.sin(self.long_yaw)
        return (self.centre[0] + offset_m * c - across_m * s, self.centre[1] + offset_m * s + across_m * c)

    def to_box_frame(self, xy):
        """(along, across) offsets from the centre of (N,2) world points (point_at's inverse)."""
        d = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - self.centre
        u = np.array([math.cos(self.long_yaw), math.sin(self.long_yaw)])
        return d @ u, d @ np.array([-u[1], u[0]])

    def contains_xy(self, xy, margin_m=0.0):
        """True where (N,2) points lie inside the box's inner footprint shrunk by margin_m."""
        along, across = self.to_box_frame(xy)
        return ((np.abs(along) <= self.inner_half_long() - margin_m)
                & (np.abs(across) <= self.inner_half_short() - margin_m))


def _largest_connected(points, link_m):
    """The points of the biggest group connected in x-y (cells link_m wide, touching at an edge or a corner)."""
    if not len(points):
        return points
    cells = np.floor(points[:, :2] / link_m).astype(np.int64)
    cells -= cells.min(axis=0)
    grid = np.zeros(tuple(cells.max(axis=0) + 1), dtype=bool)
    grid[cells[:, 0], cells[:, 1]] = True
    labels, n = ndimage.label(grid, structure=np.ones((3, 3), dtype=bool))
    if n <= 1:
        return points
    of_point = labels[cells[:, 0], cells[:, 1]]
    return points[of_point == np.argmax(np.bincount(of_point))]


def estimate_dropbox(points, place_position, search_radius_m=0.5, min_wall_height_m=0.05, min_points=30,
                     link_m=0.03):
    """The open box the collision map shows at a place pose, or None when nothing box-like is there.

    The place pose is the box's origin (bottom centre): the points within search_radius_m of it in x-y that stand
    more than min_wall_height_m above it are its walls (and whatever already lies in it). The box is taken as
    symmetric about the place pose, so a box the camera saw only part of still comes out whole: its long side is
    the major axis of those points, its half extents their robust largest distance from the centre along and
    across it, its rim the robust top of the points near the walls. Only the biggest group of those points
    connected in x-y (link_m cells) counts: an object standing on the main table's corner is within the search
    radius of the course's boxes, and its points had turned the box by 0.33 rad and made it 0.45 m long
    (layouts_bench, 6 of 43 collision maps)."""
    pts = np.asarray(points, dtype=np.float64)
    place = np.asarray(place_position, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3 or not len(pts) or place.shape != (3,) or not np.all(np.isfinite(place)):
        return None
    pts = pts[:, :3][np.all(np.isfinite(pts[:, :3]), axis=1)]
    d = pts[:, :2] - place[:2]
    near = pts[(np.hypot(d[:, 0], d[:, 1]) < search_radius_m) & (pts[:, 2] > place[2] + min_wall_height_m)
               & (pts[:, 2] < place[2] + 0.6)]
    near = _largest_connected(near, link_m)          # not what stands near it on another table
    if len(near) < min_points:
        return None
    rel = near[:, :2] - place[:2]
    cov = rel.T @ rel / len(rel)                     # about the place pose, not the points' mean: half a box
    vals, vecs = np.linalg.eigh(cov)                 # seen is still centred on its origin
    major = vecs[:, 1] * (1.0 if vecs[0, 1] >= 0 else -1.0)     # an axis, not a direction: keep it facing +x
    yaw = math.atan2(major[1], major[0])
    along = np.abs(rel @ major)
    across = np.abs(rel @ np.array([-major[1], major[0]]))
    half_long, half_short = float(np.percentile(along, 99)), float(np.percentile(across, 99))
    walls = (along > half_long - 0.04) | (across > half_short - 0.04)
    rim = float(np.percentile(near[walls, 2], 95)) if walls.sum() >= 10 else float(np.percentile(near[:, 2], 95))
    box = DropboxEstimate((float(place[0]), float(place[1])), yaw, half_long, half_short, rim, float(place[2]),
                          int(len(near)))
    # the floor inside: the lowest points within the walls (the camera looks down into the box)
    low = pts[(pts[:, 2] > place[2] - 0.02) & (pts[:, 2] < rim - 0.05)]
    inside = low[box.contains_xy(low[:, :2], margin_m=0.03)] if len(low) else low
    if len(inside) >= 10:
        box = DropboxEstimate(box.centre, yaw, half_long, half_short, rim, box.floor_z, box.points,
                              float(np.percentile(inside[:, 2], 10)))
    return box
