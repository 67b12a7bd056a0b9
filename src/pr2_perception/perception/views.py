"""One scene seen from several headings (the challenge world: the robot turns left and right to see a table that
wraps round it). Each world-frame cloud is turned into its heading's frame (the robot's base frame at that heading:
same origin and z, x ahead) so that one crop box ahead of the robot serves every heading; what each view found is
turned back into the world and the views merged into one list."""
from dataclasses import dataclass
from typing import List, Sequence, Tuple

import numpy as np

from ..transforms import quat_from_rpy, quat_matrix
from .cloud import centroid_xyz


def _yaw_matrix(yaw_rad):
    return quat_matrix(quat_from_rpy(0.0, 0.0, float(yaw_rad)))


def to_heading_frame(points, yaw_rad):
    """(N,3+) world-frame points -> the same points in the frame of a robot at the origin turned to yaw_rad (extra
    columns such as rgb are kept as they are)."""
    points = np.asarray(points)
    out = points.copy()
    # row vectors: p_heading = R(yaw)^T p_world, i.e. p_world @ R(yaw)
    out[:, :3] = (points[:, :3].astype(np.float64) @ _yaw_matrix(yaw_rad)).astype(points.dtype)
    return out


def to_world_frame(points, yaw_rad):
    """The inverse of to_heading_frame."""
    return to_heading_frame(points, -float(yaw_rad))


@dataclass(eq=False)
class SeenObject:
    """A recognised object of one view, in the world frame."""
    label: str
    confidence: float
    points: np.ndarray          # every sensor point of the object (world frame)
    centroid: Tuple[float, float, float]
    yaw_rad: float              # the heading it was seen from


def seen_in_world(recognition, yaw_rad) -> List[SeenObject]:
    """The objects of a Recognition made on a heading-frame cloud, back in the world frame."""
    seen = []
    for obj in recognition.objects:
        pts = to_world_frame(obj.full_cluster, yaw_rad)
        centroid = tuple(float(v) for v in centroid_xyz(pts))
        seen.append(SeenObject(obj.label, float(obj.confidence), pts, centroid, float(yaw_rad)))
    return seen


def merge_views(views: Sequence[List[SeenObject]], same_object_m=0.05) -> List[SeenObject]:
    """One list from several views: an object whose centroid lies within same_object_m of one already kept from
    another view is the same object seen twice, and the more confident sighting stays (views that overlap, or a
    turn that shows part of the other side). Objects of one view are never merged with each other: the pipeline
    has already decided they are apart."""
    merged: List[SeenObject] = []
    for view in views:
        kept_before = list(merged)
        for obj in view:
            twin = min(kept_before, key=lambda o: _distance(o, obj), default=None)
            if twin is None or _distance(twin, obj) > same_object_m:
                merged.append(obj)
            elif obj.confidence > twin.confidence:
                merged[merged.index(twin)] = obj
                kept_before.remove(twin)
    return merged


def _distance(a: SeenObject, b: SeenObject) -> float:
    return float(np.linalg.norm(np.subtract(a.centroid, b.centroid)))
