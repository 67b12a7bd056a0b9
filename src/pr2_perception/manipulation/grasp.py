"""Grasp geometry for the PR2 stand-in's stepped parallel gripper, from perception data only (ROS-free).

Everything here works on point clouds (world frame, (N,3) or (N,4) XYZ[RGB]): the cluster perception found, or a
fresh camera frame cut around the requested pick position. Nothing reads the simulator's ground truth.

Yaw convention: a grasp yaw is the world yaw of the closing direction (the line the fingers move along), in
(-pi/2, pi/2]; the gripper grips across the object's narrow side, so the grasp yaw is the direction in the table
(x-y) plane across which the cluster's footprint is narrowest.

Gripper geometry (must match data/make_pr2_standin.py; test_manipulation checks it against the loaded URDF):
finger x runs along the approach axis from the finger joint (0.14 ahead of the palm; the tool frame is at finger
x 0.04), y outward from the gripper's mid-plane, q the finger joint (0..0.045):

    narrow pad  x 0.000..0.050, inner face at q + 0.001       opening 0.002..0.092
    step        x 0.040..0.050, joins the pad to the jaw
    wide jaw    x 0.050..0.085, inner face at q + 0.041       opening 0.082..0.172
"""
import math
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np
from scipy import ndimage

from ..transforms import quat_from_rpy, quat_mul

# --- gripper geometry ---------------------------------------------------------------------------------------------
FINGER_TRAVEL = 0.045
FINGER_GAP = 0.001
TOOL_X = 0.04                      # tool frame, finger x
NARROW = (0.0, 0.05)               # narrow pad, finger x range
WIDE = (0.05, 0.085)               # wide jaw, finger x range
WIDE_STEP = 0.04                   # wide jaw inner face = narrow inner face + this
PAD_THICKNESS, JAW_THICKNESS, PAD_WIDTH = 0.01, 0.008, 0.035
FINGER_BASE = 0.14                 # palm frame -> finger joints; tool frame 0.18 ahead of the palm frame
PALM_X = (0.03, 0.13)              # palm box along the approach axis (palm frame) ...
PALM = (0.10, 0.05)                # ... and its size along the closing direction and across it
NARROW_RANGE = (2 * FINGER_GAP, 2 * FINGER_GAP + 2 * FINGER_TRAVEL)                       # 0.002 .. 0.092
WIDE_RANGE = (NARROW_RANGE[0] + 2 * WIDE_STEP, NARROW_RANGE[1] + 2 * WIDE_STEP)           # 0.082 .. 0.172

# --- grasp planning parameters ------------------------------------------------------------------------------------
CLEARANCE_M = 0.014                # each side of the object when the fingers come down
NARROW_TOP_X = 0.006               # narrow grasp: the object's top sits at this finger x (4.4 cm of pad on it)
WIDE_TOP_X = 0.055                 # wide grasp: the object's top 5 mm below the step (3 cm of jaw on it)
TIP_ABOVE_TABLE_M = 0.012          # lowest the fingertips may go
MIN_WIDE_SQUEEZE_M = 0.006         # a wide grasp needs the object this much wider than the closed jaws
MAX_NARROW_WIDTH_M = 0.078         # up to this width the narrow pads grip (0.092 - 2 x 7 mm clearance)
CROWDED_MIN_POINTS = 10            # a grasp sweeping this many neighbour points pushes it (layouts_bench layout 25: 88)


# Gripper pointing straight down: the tool frame's +x (approach axis) along world -z.
GRIPPER_DOWN = quat_from_rpy(0.0, math.pi / 2, 0.0)


def closing_yaw_orientation(yaw):
    """Quaternion of the tool frame pointing straight down with the fingers closing along world yaw `yaw`.
    (GRIPPER_DOWN closes along world +y; turning it by yaw - pi/2 about world z closes along yaw.)"""
    return tuple(float(v) for v in quat_mul(quat_from_rpy(0.0, 0.0, yaw - math.pi / 2), GRIPPER_DOWN))


def wrap_half_turn(yaw):
    """An undirected line's yaw in (-pi/2, pi/2]."""
    y = math.remainder(float(yaw), math.pi)
    return math.pi / 2 if y <= -math.pi / 2 + 1e-12 else y


def _xyz(points):
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] < 3:
        raise ValueError(f"expected (N,3) or (N,4) points, got shape {pts.shape}")
    return pts[:, :3][np.all(np.isfinite(pts[:, :3]), axis=1)]


def _top_layer(xyz, depth_m=0.02, min_fraction=0.25):
    """The points within depth_m of the cluster's (robust) top: a box's top face, seen whole from the head camera.
    Falls back to every point when that layer is a small part of the cluster (a bottle's cap)."""
    if len(xyz) < 10:
        return xyz
    top = np.percentile(xyz[:, 2], 98)
    layer = xyz[xyz[:, 2] >= top - depth_m]
    return layer if len(layer) >= min_fraction * len(xyz) else xyz


def narrowest_yaw(xy, step_rad=0.05, max_points=2000):
    """Yaw (in (-pi/2, pi/2]) along which 2-D points are narrowest, by their robust (1-99 %) extent: across a box
    face's narrow side whatever its aspect. Principal axes are arbitrary for a near-square face: a sticky-notes pad
    0.058 x 0.061 turned 45 degrees came out 0.074 x 0.080 along them, too wide one way for the narrow pads and too
    narrow the other for the wide jaws, and the one grasp left came down on a neighbour (layouts_bench layout 45)."""
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) < 3:
        return 0.0
    xy = xy[::max(1, len(xy) // max_points)] - xy.mean(axis=0)

    def widths(yaws):
        lo, hi = np.percentile(xy @ np.stack([np.cos(yaws), np.sin(yaws)]), [1.0, 99.0], axis=0)
        return hi - lo

    coarse = np.arange(0.0, math.pi, step_rad)
    best = coarse[int(np.argmin(widths(coarse)))]
    fine = best + np.linspace(-step_rad, step_rad, 13)
    return wrap_half_turn(float(fine[int(np.argmin(widths(fine)))]))


def grasp_yaw_from_cluster(points) -> float:
    """Grasp yaw (closing direction) for an object's cluster: the direction its footprint is narrowest, so the
    fingers grip across the narrow side. The footprint is the cluster's top layer (a box's top face covers its
    footprint evenly; the side faces the camera also sees would widen one edge), or every point when there is no
    clear top face."""
    xyz = _xyz(points)
    if len(xyz) < 3:
        raise ValueError("grasp_yaw_from_cluster needs at least 3 points")
    return narrowest_yaw(_top_layer(xyz)[:, :2])


def extents_along(xy, yaw, lo_pct=1.0, hi_pct=99.0):
    """Robust extents of 2-D points along yaw and across it: (width along, length across, centre xy)."""
    u = np.array([math.cos(yaw), math.sin(yaw)])
    v = np.array([-u[1], u[0]])
    a, b = xy @ u, xy @ v
    a0, a1 = np.percentile(a, [lo_pct, hi_pct])
    b0, b1 = np.percentile(b, [lo_pct, hi_pct])
    centre = u * (a0 + a1) / 2 + v * (b0 + b1) / 2
    return float(a1 - a0), float(b1 - b0), centre


# --- perceiving the object at a pick position -----------------------------------------------------------------
@dataclass
class ObjectEstimate:
    """What a fresh frame shows at a pick position (all from camera points)."""
    found: bool
    centre: np.ndarray                     # (2,) footprint centre
    top_z: float
    table_z: float
    yaw: float                             # grasp yaw (across the narrowest extent)
    width: float                           # extent along yaw (across the fingers)
    length: float                          # extent across yaw
    points: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    obstacles: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))  # other things nearby

    @property
    def height(self):
        return self.top_z - self.table_z


def estimate_table_z(xyz, pick_position, radius_m=0.35, default=None):
    """Height of the supporting surface under a pick position: the densest 5 mm slab of points below it."""
    pick = np.asarray(pick_position, dtype=np.float64)
    near = xyz[(np.hypot(xyz[:, 0] - pick[0], xyz[:, 1] - pick[1]) < radius_m) & (xyz[:, 2] < pick[2] + 0.01)
               & (xyz[:, 2] > pick[2] - 0.4)]
    if len(near) < 50:
        return default
    z = near[:, 2]
    hist, edges = np.histogram(z, bins=np.arange(z.min(), z.max() + 0.005, 0.005))
    k = int(np.argmax(hist))
    slab = z[(z >= edges[k] - 0.005) & (z <= edges[k + 1] + 0.005)]
    return float(np.median(slab))


def dense_points(xyz, cell_m=0.01, min_cell_points=3):
    """The points lying in x-y grid cells holding at least min_cell_points (drops the sparse sensor noise)."""
    if not len(xyz):
        return xyz
    ij = np.floor(xyz[:, :2] / cell_m).astype(np.int64)
    _, inverse, counts = np.unique(ij, axis=0, return_inverse=True, return_counts=True)
    return xyz[counts[inverse.ravel()] >= min_cell_points]


def held_object_hits(tool_positions, hang_m, radius_m, obstacles, clearance_m=0.015):
    """Obstacle points inside the vertical cylinder a held object sweeps (radius_m around the tool's x-y, from
    hang_m below the tool up to it) along the tool positions."""
    if obstacles is None or not len(obstacles):
        return 0
    obs = np.asarray(obstacles, dtype=np.float64)
    hit = np.zeros(len(obs), dtype=bool)
    for x, y, z in tool_positions:
        hit |= ((np.hypot(obs[:, 0] - x, obs[:, 1] - y) < radius_m + clearance_m)
                & (obs[:, 2] > z - hang_m - clearance_m) & (obs[:, 2] < z + 0.02))
    return int(hit.sum())


class HeightMap:
    """The highest point of a cloud per x-y cell: what an object carried over a place must clear."""

    def __init__(self, points, cell_m=0.02):
        pts = np.asarray(points, dtype=np.float64)
        self.cell_m = float(cell_m)
        if pts.ndim != 2 or pts.shape[1] < 3 or not len(pts):
            self.origin, self.top = np.zeros(2), np.full((1, 1), -np.inf)
            return
        pts = pts[np.all(np.isfinite(pts[:, :3]), axis=1)]
        self.origin = pts[:, :2].min(axis=0) - cell_m
        ij = np.floor((pts[:, :2] - self.origin) / cell_m).astype(np.int64)
        self.top = np.full(tuple(ij.max(axis=0) + 2), -np.inf)
        np.maximum.at(self.top, (ij[:, 0], ij[:, 1]), pts[:, 2])

    def sweep_top(self, path_xy, radius_m, clearance_m=0.015):
        """The highest point within radius_m + clearance_m of the x-y path (a polyline); -inf when none."""
        path = np.asarray(path_xy, dtype=np.float64)[:, :2]
        if not len(path):
            return -math.inf
        r = radius_m + clearance_m
        dense = [path[0]]
        for a, b in zip(path[:-1], path[1:]):             # points every half cell along the path
            n = max(1, int(math.ceil(np.linalg.norm(b - a) / (self.cell_m / 2))))
            dense.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
        dense = np.asarray(dense)
        k = int(math.ceil(r / self.cell_m))
        offsets = np.array([(i, j) for i in range(-k, k + 1) for j in range(-k, k + 1)
                            if math.hypot(max(abs(i) - 0.5, 0), max(abs(j) - 0.5, 0)) * self.cell_m <= r])
        ij = np.floor((dense - self.origin) / self.cell_m).astype(np.int64)
        cells = (ij[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
        inside = np.all((cells >= 0) & (cells < self.top.shape), axis=1)
        cells = cells[inside]
        return float(self.top[cells[:, 0], cells[:, 1]].max()) if len(cells) else -math.inf


def estimate_object(points, pick_position, table_z=None, radius_m=0.25, cell_m=0.01, min_cell_points=3,
                    above_table_m=0.01, search_m=0.04, target=None) -> ObjectEstimate:
    """The object at pick_position in a camera frame: points above the table, kept where they are dense on a
    1 cm x-y grid (drops the sparse sensor-noise points), the connected blob at (or within search_m of) the pick
    position is the object, the rest are obstacles. Gives the footprint centre and extents along the grasp yaw
    (from grasp_yaw_from_cluster) and the top height.

    target: the object's cluster as perception segmented it ((N,3+) points), when known: the object is then the
    frame's points in the grid cells of that cluster (grown by one cell), so a neighbour a noise speck away does not
    merge into it; everything else dense is an obstacle."""
    xyz = _xyz(points)
    pick = np.asarray(pick_position, dtype=np.float64)
    if table_z is None:
        table_z = estimate_table_z(xyz, pick, default=float(pick[2]) - 0.05)
    d = np.hypot(xyz[:, 0] - pick[0], xyz[:, 1] - pick[1])
    sel = xyz[(d < radius_m) & (xyz[:, 2] > table_z + above_table_m) & (xyz[:, 2] < table_z + 0.6)]
    empty = ObjectEstimate(False, pick[:2].copy(), float(table_z), float(table_z), 0.0, 0.0, 0.0,
                           np.zeros((0, 3)), sel)
    if len(sel) < 10:
        return empty
    origin = pick[:2] - radius_m
    ij = np.floor((sel[:, :2] - origin) / cell_m).astype(int)
    n = int(math.ceil(2 * radius_m / cell_m)) + 1
    ij = np.clip(ij, 0, n - 1)
    counts = np.zeros((n, n), dtype=int)
    np.add.at(counts, (ij[:, 0], ij[:, 1]), 1)
    occupied = counts >= min_cell_points
    if target is not None:
        return _estimate_in_cells(sel, ij, occupied, origin, n, cell_m, _xyz(target), table_z, above_table_m, empty)
    labels, nlab = ndimage.label(occupied, structure=np.ones((3, 3)))
    if nlab == 0:
        return empty
    # the blob under the pick position, else the nearest within search_m
    ci, cj = np.floor((pick[:2] - origin) / cell_m).astype(int)
    r = int(math.ceil(search_m / cell_m))
    window = labels[max(ci - r, 0):ci + r + 1, max(cj - r, 0):cj + r + 1]
    if not window.any():
        return empty
    if labels[ci, cj]:
        target = labels[ci, cj]
    else:
        wi, wj = np.nonzero(window)
        k = int(np.argmin((wi + max(ci - r, 0) - ci) ** 2 + (wj + max(cj - r, 0) - cj) ** 2))
        target = window[wi[k], wj[k]]
    point_label = labels[ij[:, 0], ij[:, 1]]
    obj = sel[point_label == target]
    obstacles = sel[(point_label != target) & (point_label > 0)]
    if len(obj) < 10:
        return empty
    return _estimate(obj, table_z, obstacles)


def _estimate(obj, table_z, obstacles) -> ObjectEstimate:
    """The estimate of an object's points: grasp yaw across its footprint's narrow side, extents, robust top."""
    yaw = grasp_yaw_from_cluster(obj)
    width, length, centre = extents_along(obj[:, :2], yaw)
    top_z = float(np.percentile(obj[:, 2], 98))
    return ObjectEstimate(True, centre, top_z, float(table_z), yaw, width, length, obj, obstacles)


def _estimate_in_cells(sel, ij, occupied, origin, n, cell_m, target, table_z, above_table_m, empty,
                       overhang_gap_m=0.03):
    target = target[target[:, 2] > table_z + above_table_m]
    if len(target) < 10:
        return empty
    tij = np.clip(np.floor((target[:, :2] - origin) / cell_m).astype(int), 0, n - 1)
    mine = np.zeros((n, n), dtype=bool)
    mine[tij[:, 0], tij[:, 1]] = True
    grown = ndimage.binary_dilation(mine, structure=np.ones((3, 3)))
    dense = occupied[ij[:, 0], ij[:, 1]]
    # what hangs over the object (the challenge's upper shelf over an object on the lower tier) is no part of it
    # but an obstacle: the object ends a little above the top of its cluster
    over = sel[:, 2] > float(target[:, 2].max()) + overhang_gap_m
    obj = sel[mine[ij[:, 0], ij[:, 1]] & dense & ~over]
    if len(obj) < 10:                      # the fresh frame barely shows it: the cluster itself
        obj = target
    obstacles = sel[(~grown[ij[:, 0], ij[:, 1]] | over) & dense]
    return _estimate(obj, table_z, obstacles)


# --- choosing the grasp ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GraspPlan:
    mode: str              # "narrow" (pads next to the palm) | "wide" (jaws at the fingertips)
    position: tuple        # tool frame at the grasp
    yaw: float             # closing direction
    opening: float         # total opening (finger-joint sum) to come down with
    expected_width: float  # object width across the fingers
    collisions: int = 0    # obstacle points the open fingers would sweep through


def opening_for(mode, width):
    """Finger-joint opening (0..0.09) that leaves CLEARANCE_M each side of an object `width` wide."""
    face = width + 2 * CLEARANCE_M
    joint = face - (NARROW_RANGE[0] if mode == "narrow" else WIDE_RANGE[0])
    return float(min(max(joint, 0.0), 2 * FINGER_TRAVEL))


def grasp_mode(width) -> Optional[str]:
    if width <= MAX_NARROW_WIDTH_M:
        return "narrow"
    if WIDE_RANGE[0] + MIN_WIDE_SQUEEZE_M <= width <= WIDE_RANGE[1] - 0.01:
        return "wide"
    return None


def grasp_height(mode, top_z, table_z):
    """Tool-frame z for a grasp: the object's top at NARROW_TOP_X / WIDE_TOP_X along the fingers, but the
    fingertips never lower than TIP_ABOVE_TABLE_M over the table."""
    top_x = NARROW_TOP_X if mode == "narrow" else WIDE_TOP_X
    z = top_z - (TOOL_X - top_x)
    lowest = table_z + TIP_ABOVE_TABLE_M + (WIDE[1] - TOOL_X)
    return max(z, lowest)


def finger_boxes(tool_z, opening):
    """The open fingers' (and the palm's) volumes at a grasp, as boxes (u_range, v_range, z_range) in the grasp
    frame (u along the closing direction from the centre, v across it)."""
    q = opening / 2
    tool_palm_x = FINGER_BASE + TOOL_X
    boxes = [((-PALM[0] / 2, PALM[0] / 2), (-PALM[1] / 2, PALM[1] / 2),
              (tool_z + tool_palm_x - PALM_X[1], tool_z + tool_palm_x - PALM_X[0]))]
    for sign in (1.0, -1.0):
        for (x0, x1), inner, thick in ((NARROW, q + FINGER_GAP, PAD_THICKNESS),
                                       (WIDE, q + FINGER_GAP + WIDE_STEP, JAW_THICKNESS)):
            u = sorted((sign * inner, sign * (inner + thick)))
            z = (tool_z - (x1 - TOOL_X), tool_z - (x0 - TOOL_X))
            boxes.append((tuple(u), (-PAD_WIDTH / 2, PAD_WIDTH / 2), z))
    return boxes


def count_in_boxes(points, centre_xy, yaw, boxes, margin_m=0.0, sweep_up_m=0.0):
    """Points inside the boxes (u_range, v_range, z_range) of a frame at centre_xy whose u axis points at `yaw`,
    summed over the boxes (each grown by margin_m, its top raised by sweep_up_m: what a vertical motion sweeps)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) == 0:
        return 0
    u_axis = np.array([math.cos(yaw), math.sin(yaw)])
    v_axis = np.array([-u_axis[1], u_axis[0]])
    rel = pts[:, :2] - np.asarray(centre_xy)
    u, v, z = rel @ u_axis, rel @ v_axis, pts[:, 2]
    total = 0
    for (u0, u1), (v0, v1), (z0, z1) in boxes:
        inside = ((u >= u0 - margin_m) & (u <= u1 + margin_m) & (v >= v0 - margin_m) & (v <= v1 + margin_m)
                  & (z >= z0 - margin_m) & (z <= z1 + sweep_up_m))
        total += int(inside.sum())
    return total


def count_in_fingers(points, centre_xy, tool_z, yaw, opening, margin_m=0.008, sweep_up_m=0.2):
    """Obstacle points inside the open fingers' volumes at the grasp, swept up by sweep_up_m (the descent)."""
    return count_in_boxes(points, centre_xy, yaw, finger_boxes(tool_z, opening), margin_m, sweep_up_m)


def _axis_plan(estimate: ObjectEstimate, yaw, opening_step_m) -> Optional[GraspPlan]:
    """The grasp closing along `yaw`, or None when the object is too wide (or in the gap between the jaws' ranges)
    that way. The fingers come down as wide open as the neighbours allow (the visible footprint can be short of
    the real one, e.g. a bottle's hidden back half, and closing re-centres the object), never narrower than the
    width plus CLEARANCE_M each side."""
    width, _, centre = extents_along(estimate.points[:, :2], yaw)
    mode = grasp_mode(width)
    if mode is None:
        return None
    z = grasp_height(mode, estimate.top_z, estimate.table_z)
    least = opening_for(mode, width)
    best = None
    for opening in np.arange(2 * FINGER_TRAVEL, least - 1e-9, -opening_step_m).tolist() + [least]:
        hits = count_in_fingers(estimate.obstacles, centre, z, yaw, opening)
        if best is None or hits < best[1]:
            best = (opening, hits)
        if hits == 0:
            break
    return GraspPlan(mode, (float(centre[0]), float(centre[1]), float(z)), float(yaw), float(best[0]), float(width),
                     int(best[1]))


def grasp_candidates(estimate: ObjectEstimate, grasp_yaw=None, opening_step_m=0.005):
    """The grasps of a perceived object, best first: across its narrow side (or grasp_yaw if given) and across
    its long side when that fits too; one whose open fingers would sweep no obstacle point goes first, and when
    both would, the one sweeping fewer (a glue bottle half hidden behind a book, seen 2 cm wide, was grasped with
    135 of the soap's points in the jaws' way rather than 13 the other way round, and the jaw pushed
    the soap: scene 3 reversed, seed 1). Empty when neither side fits the gripper. A grasp that closes on nothing
    is retried with the next."""
    yaws = [estimate.yaw if grasp_yaw is None else wrap_half_turn(grasp_yaw)]
    yaws.append(wrap_half_turn(yaws[0] + math.pi / 2))
    ranked = []
    for rank, yaw in enumerate(yaws):
        plan = _axis_plan(estimate, yaw, opening_step_m)
        if plan is not None:
            ranked.append(((0, rank) if plan.collisions == 0 else (1, plan.collisions, rank), plan))
    return [plan for _, plan in sorted(ranked, key=lambda c: c[0])]


def grasp_crowding(cluster, neighbours, opening_step_m=0.005, reach_m=0.3) -> Optional[int]:
    """The fewest of the neighbours' points (other objects' clusters) that any grasp of this cluster would sweep
    with its open fingers (grasp_candidates, the table taken at the cluster's bottom); None when no grasp fits
    it or it has too few points. From perception's clusters alone: what deciding the order of the picks can
    know before the arm moves."""
    obj = _xyz(cluster)
    if len(obj) < 10:
        return None
    est = _estimate(obj, float(obj[:, 2].min()), None)
    near = _xyz(neighbours)
    near = near[np.hypot(near[:, 0] - est.centre[0], near[:, 1] - est.centre[1]) < reach_m]   # the rest cannot count
    candidates = grasp_candidates(replace(est, obstacles=near), opening_step_m=opening_step_m)
    return candidates[0].collisions if candidates else None


def plan_grasp(estimate: ObjectEstimate, grasp_yaw=None, opening_step_m=0.005) -> Optional[GraspPlan]:
    """The best of grasp_candidates, or None when neither side fits."""
    candidates = grasp_candidates(estimate, grasp_yaw, opening_step_m)
    return candidates[0] if candidates else None


def blind_grasp(pick_position, table_z, grasp_yaw=None) -> GraspPlan:
    """Nothing perceived at the pick position: a narrow grasp at the requested centroid (it will close on
    nothing, which the executor detects)."""
    yaw = 0.0 if grasp_yaw is None else wrap_half_turn(grasp_yaw)
    z = max(float(pick_position[2]), grasp_height("narrow", float(pick_position[2]), table_z))
    return GraspPlan("narrow", (float(pick_position[0]), float(pick_position[1]), z), yaw,
                     opening_for("narrow", 0.05), 0.05, 0)
