"""Working through a pick list one request at a time, perceiving again between picks (ROS-free).

After each pick the scene has changed: the picked object is gone, its neighbours may have moved, objects it hid
come into view. So every request is planned from a fresh recognition: the first pick-list item still pending that
this recognition detects. An item not detected now is tried again once it is (a later recognition may see it);
an item whose pick failed is tried again up to max_attempts times in all. pr2_mover drives a session from
perception_node's stable results; the benches drive one in-process.
"""
import logging
import math
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from . import grasp as G
from .pick_place import Detection, PickPlaceRequestData, make_yaml_dict, plan_pick_place

ORDERS = ("tallest_first", "pick_list")
HEIGHT_STEP_M = 0.02     # heights this close count as one (cluster noise): the pick list's order decides


@dataclass
class ItemRecord:
    name: str
    group: str
    attempts: int = 0
    placed: bool = False
    messages: List[str] = field(default_factory=list)


class PickSession:
    def __init__(self, test_scene_num, pick_list, dropboxes, max_attempts=2, arm_for_group=None, logger=None,
                 order="tallest_first"):
        if order not in ORDERS:
            raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
        self.order = order
        self.scene = test_scene_num
        self.pick_list = list(pick_list)
        self.dropboxes = list(dropboxes)
        self.max_attempts = int(max_attempts)
        self.arm_for_group = arm_for_group
        self.log = logger or logging.getLogger(__name__)
        self.items: Dict[str, ItemRecord] = {i.name: ItemRecord(i.name, i.group) for i in self.pick_list}
        self.executed: List[dict] = []       # one entry per request sent (the output_<n>.yaml fields + outcome)

    @property
    def pending(self):
        """Pick-list items neither placed nor out of attempts, in pick-list order."""
        return [i for i in self.pick_list if not self.items[i.name].placed
                and self.items[i.name].attempts < self.max_attempts]

    @property
    def finished(self):
        return not self.pending

    def next_request(self, detections: List[Detection]) -> Optional[PickPlaceRequestData]:
        """The request for the first pending item these detections include, or None (nothing pending is seen).
        Items not tried yet go first; then those whose pick failed (what blocked them may have gone since: a
        neighbour picked, the object nudged), least tried first. Among those, order "tallest_first" leaves
        crowded items (every grasp of its cluster would sweep a neighbour's points: grasp.grasp_crowding) until
        the others, then takes the tallest detection (its points' z extent, in HEIGHT_STEP_M steps: its own
        height, on a table or a shelf), then pick-list order; "pick_list" only the latter. Tallest first packs a
        box as first-fit decreasing does: a tall item needs the box's floor and room for the arm round it, a flat
        one fits on top of others, and the last snack box or book for a filling box was what had been left on
        the table (bench/layouts_bench.py). A crowded item's neighbours picked first leave it a clear grasp: the
        sticky notes taken first pushed both neighbours 2-3 cm (layouts_bench layout 25)."""
        pending = sorted(self.pending, key=lambda i: self.items[i.name].attempts)   # stable: pick-list order
        if not pending:
            return None
        plan = plan_pick_place(self.scene, pending, self.dropboxes, detections, arm_for_group=self.arm_for_group,
                               logger=self.log)
        if not plan.requests:
            return None
        order = {i.name: k for k, i in enumerate(pending)}
        if self.order == "pick_list":
            heights, crowded = {}, {}
        else:
            heights, crowded = _heights(detections), _crowded(detections, {r.object_name for r in plan.requests})
        return min(plan.requests, key=lambda r: (self.items[r.object_name].attempts, crowded.get(r.object_name, False),
                                                 -heights.get(r.object_name, 0), order[r.object_name]))

    def record(self, request: PickPlaceRequestData, success: bool, message: str = ""):
        item = self.items[request.object_name]
        item.attempts += 1
        item.placed = item.placed or bool(success)
        item.messages.append(message)
        self.executed.append(dict(make_yaml_dict(request), success=bool(success), message=str(message)))

    def summary(self):
        placed = [n for n, r in self.items.items() if r.placed]
        failed = [n for n, r in self.items.items() if not r.placed and r.attempts]
        never = [n for n, r in self.items.items() if not r.attempts]
        return {"placed": placed, "failed": failed, "never_seen": never}


def _xyz_of(detection):
    """A detection's points as (N,3) (none when they are not points: fewer than three columns)."""
    points = np.asarray(detection.points, dtype=np.float64)
    if points.ndim == 0 or points.shape[-1] < 3:
        return np.zeros((0, 3))
    return points.reshape(-1, points.shape[-1])[:, :3]


def _crowded(detections, labels):
    """label -> whether every grasp of each of its detections would sweep G.CROWDED_MIN_POINTS or more of the other
    detections' points (grasp.grasp_crowding), for the labels asked about."""
    xyz = [_xyz_of(d) for d in detections]
    crowded = {}
    for k, d in enumerate(detections):
        if d.label not in labels:
            continue
        others = [p for j, p in enumerate(xyz) if j != k]
        fewest = G.grasp_crowding(xyz[k], np.concatenate(others) if others else np.zeros((0, 3)))
        crowded[d.label] = crowded.get(d.label, True) and fewest is not None and fewest >= G.CROWDED_MIN_POINTS
    return crowded


def _heights(detections):
    """label -> the z extent of its detections' finite points (the tallest, for a label seen twice), in
    HEIGHT_STEP_M steps."""
    heights = {}
    for d in detections:
        z = _xyz_of(d)[:, 2]
        z = z[np.isfinite(z)]
        if len(z):
            heights[d.label] = max(heights.get(d.label, -math.inf), round(float(np.ptp(z)) / HEIGHT_STEP_M))
    return heights


__all__ = ["PickSession", "ItemRecord", "ORDERS"]
