"""The collision map for the motion planner (/pr2/3d_map/points): the table, the side tables the robot turned to
see, and every recognised object except the one about to be picked (the planner must be allowed to touch it)."""
from typing import List, Tuple

import numpy as np

_EMPTY = np.empty((0, 4), dtype=np.float32)


def thin(points, leaf_size_m):
    """One point per occupied voxel (the first), in input order: collision checks need occupancy, not density."""
    points = np.asarray(points)
    if len(points) == 0:
        return points
    cells = np.floor(points[:, :3] / leaf_size_m).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return points[np.sort(first)]


class CollisionMap:
    def __init__(self, leaf_size_m=0.02, min_z_m=0.05, max_range_m=3.0):
        self.leaf_size_m = leaf_size_m
        self.min_z_m = min_z_m            # the floor is no obstacle for an arm above a table
        self.max_range_m = max_range_m    # what is far from the robot cannot be hit
        self.table = _EMPTY
        self.objects: List[Tuple[str, float, np.ndarray]] = []   # (label, confidence, points)
        self.surroundings = _EMPTY

    def set_scene(self, recognition):
        """The table and the objects of one recognition (pr2_perception.recognition.Recognition)."""
        if recognition is None or recognition.pipeline is None:
            return
        self.table = thin(recognition.pipeline.table, self.leaf_size_m)
        self.objects = [(o.label, o.confidence, thin(o.full_cluster, self.leaf_size_m)) for o in recognition.objects]

    def add_surroundings(self, points):
        """A cloud taken while turned (side tables, dropboxes): floor and far points dropped, thinned, kept."""
        points = np.asarray(points, dtype=np.float32)
        keep = (points[:, 2] > self.min_z_m) & (np.linalg.norm(points[:, :2], axis=1) < self.max_range_m)
        self.surroundings = thin(np.vstack([self.surroundings, points[keep]]), self.leaf_size_m)

    def without(self, target_label) -> np.ndarray:
        """Everything, minus the most confident object labelled target_label (the one the pick goes for)."""
        target = max((i for i, o in enumerate(self.objects) if o[0] == target_label),
                     key=lambda i: self.objects[i][1], default=None)
        parts = [self.table, self.surroundings] + [pts for i, (_, _, pts) in enumerate(self.objects) if i != target]
        return np.vstack(parts) if parts else _EMPTY
