"""The collision map for the motion planner (/pr2/3d_map/points): the table, the side tables and dropboxes the robot
turned to see, and every recognised object except the one about to be picked (the planner must be allowed to touch
it). Everything in it comes from the head camera; the planner knows nothing else about the workcell."""
from typing import Dict, List, Tuple

import numpy as np
from scipy import ndimage

_EMPTY = np.empty((0, 4), dtype=np.float32)

# Where the robot looks for the side tables and dropboxes, turning in place (world yaw, rad): left, then right. Not
# the full +-pi/2: with the arms tucked, turning much further than ~1.2 rad sweeps the far arm's elbow into the main
# table's front edge (measured: 7.5 cm clear at 0.95, 2 cm at 1.2); at 0.95 the side table and its whole dropbox
# are in view.
LOOK_AROUND_YAWS = (0.95, -0.95)


def thin(points, leaf_size_m):
    """One point per occupied voxel (the first), in input order: collision checks need occupancy, not density."""
    points = np.asarray(points)
    if len(points) == 0:
        return points
    cells = np.floor(points[:, :3] / leaf_size_m).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return points[np.sort(first)]


def dense(points, leaf_size_m, min_points):
    """The points in voxels holding at least min_points of them: a surface seen by the camera fills its voxels
    with dozens of points, the sensor's scattered noise points (the original noise model: one per voxel of the
    clean cloud, spread by ~2.5 cm) rarely more than one."""
    points = np.asarray(points)
    if len(points) == 0 or min_points <= 1:
        return points
    cells = np.floor(points[:, :3] / leaf_size_m).astype(np.int64)
    _, inverse, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    return points[counts[inverse.ravel()] >= min_points]


class CollisionMap:
    def __init__(self, leaf_size_m=0.02, min_z_m=0.05, max_range_m=3.0, min_points_per_voxel=6,
                 base_half_width_m=0.35, base_top_m=0.40):
        self.leaf_size_m = leaf_size_m
        self.min_z_m = min_z_m            # the floor is no obstacle for an arm above a table
        self.max_range_m = max_range_m    # what is far from the robot cannot be hit
        self.min_points_per_voxel = min_points_per_voxel   # of a raw camera cloud (dense())
        # the head camera sees the front of the robot's own base (its top at 0.31 m, 0.67 m square) in every look:
        # once the robot turns, those points would stand where the base sweeps, so the base's footprint at the
        # heading of the look is cut out (nothing else can stand there)
        self.base_half_width_m = base_half_width_m
        self.base_top_m = base_top_m
        # per area (a heading the robot looked at; None: the one in front) its latest look: (table, objects), the
        # objects as (label, confidence, points)
        self._seen: Dict[object, Tuple[np.ndarray, List[Tuple[str, float, np.ndarray]]]] = {}
        self.surroundings = _EMPTY

    @property
    def table(self):
        """The table points of every area's latest look."""
        tables = [table for table, _ in self._seen.values()]
        return np.vstack(tables) if tables else _EMPTY

    @property
    def objects(self) -> List[Tuple[str, float, np.ndarray]]:
        """(label, confidence, points) of every area's latest look."""
        return [o for _, objects in self._seen.values() for o in objects]

    def set_scene(self, recognition):
        """The table and the objects of one recognition (pr2_perception.recognition.Recognition)."""
        if recognition is None or recognition.pipeline is None:
            return
        self.set_seen(recognition.pipeline.table, [(o.label, o.confidence, o.full_cluster)
                                                   for o in recognition.objects])

    def set_seen(self, table_points, objects, area=None):
        """The table and the objects ((label, confidence, points), ...) of one look, already in the map's frame
        (a recognition made in another frame, turned back: the challenge world's headings). It replaces the last
        look at the same `area` and keeps the others': a robot facing one wing of a table still has the wing
        behind it in the map."""
        objects = [(label, confidence, thin(points, self.leaf_size_m)) for label, confidence, points in objects]
        self._seen[area] = (thin(table_points, self.leaf_size_m), objects)

    def add_surroundings(self, points, robot_yaw_rad=0.0):
        """A raw cloud taken while turned to robot_yaw_rad (side tables, dropboxes): floor, far, sparse (noise)
        points and the robot's own base dropped, thinned, kept."""
        points = np.asarray(points, dtype=np.float32)
        points = points[np.all(np.isfinite(points[:, :3]), axis=1)] if len(points) else _EMPTY
        keep = (points[:, 2] > self.min_z_m) & (np.linalg.norm(points[:, :2], axis=1) < self.max_range_m)
        keep &= ~self._on_base(points, robot_yaw_rad)
        kept = dense(points[keep], self.leaf_size_m, self.min_points_per_voxel)
        self.surroundings = thin(np.vstack([self.surroundings, kept]), self.leaf_size_m)

    def _on_base(self, points, yaw_rad):
        c, s = np.cos(yaw_rad), np.sin(yaw_rad)
        ahead = points[:, 0] * c + points[:, 1] * s         # the robot's frame at that heading
        side = -points[:, 0] * s + points[:, 1] * c
        half = self.base_half_width_m
        return (np.abs(ahead) <= half) & (np.abs(side) <= half) & (points[:, 2] <= self.base_top_m)

    def without(self, target_label) -> np.ndarray:
        """Everything, minus the most confident object labelled target_label (the one the pick goes for). Over
        the table only the latest recognition counts: what the clouds taken turned showed there (objects since
        picked, moved) is left out."""
        objects = self.objects
        target = max((i for i, o in enumerate(objects) if o[0] == target_label),
                     key=lambda i: objects[i][1], default=None)
        parts = [self.table, self._surroundings_off_table()]
        parts += [pts for i, (_, _, pts) in enumerate(objects) if i != target]
        return np.vstack(parts) if parts else _EMPTY

    def _surroundings_off_table(self):
        """The surroundings minus what stands over a table a look has seen since: over each look's table top
        (table_cells: where objects stand and in their shadows too), above its top (the median height of that
        look's table points)."""
        sur = self.surroundings
        if not len(sur):
            return sur
        sur_cells = np.floor(sur[:, :2] / self.leaf_size_m).astype(np.int64)
        stale = np.zeros(len(sur), dtype=bool)
        for table, _ in self._seen.values():
            if not len(table):
                continue
            origin, occupied = table_cells(table, self.leaf_size_m)
            ij = sur_cells - origin
            inside = np.all((ij >= 0) & (ij < occupied.shape), axis=1)
            over = np.zeros(len(sur), dtype=bool)
            over[inside] = occupied[ij[inside, 0], ij[inside, 1]]
            stale |= over & (sur[:, 2] > float(np.median(table[:, 2])) + self.leaf_size_m / 2)
        return sur[~stale]


def table_cells(table_points, leaf_size_m):
    """(origin cell, occupancy grid) of a table top seen from above: the cells its points fall in, the holes they
    enclose filled, grown by one cell. The camera sees no table under an object nor in the shadow a tall one casts
    behind it, and the latest look is what counts there: a snack box seen while the robot looked around, picked
    since, had stayed in the map in the shadow of a soap in front of it (no table seen within a cell of it), and
    the arms had no way down to the soap (layouts_bench --course-fixtures layout 64)."""
    cells = np.floor(np.asarray(table_points)[:, :2] / leaf_size_m).astype(np.int64)
    origin = cells.min(axis=0) - 1
    ij = cells - origin
    occupied = np.zeros(tuple(ij.max(axis=0) + 2), dtype=bool)
    occupied[ij[:, 0], ij[:, 1]] = True
    occupied = ndimage.binary_fill_holes(occupied)
    return origin, ndimage.binary_dilation(occupied, structure=np.ones((3, 3), dtype=bool))
