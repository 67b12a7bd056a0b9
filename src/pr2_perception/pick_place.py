"""Pick-and-place planning: pick list + dropboxes + classified clusters -> PickPlace requests and output_<n>.yaml.

The seed's pr2_mover without ROS and without its shortcuts: a pick-list item that was not detected is skipped and
reported (labels.index() used to raise, and a made-up pose would send the arm to a wrong place); the arm and the
place pose come from the item's group; the YAML is written atomically, once per scene, when the result is stable.
ROS-free: the node turns a PickPlaceRequestData into the PickPlace.srv fields and the rosparams into plain lists.
"""
import logging
import math
import numbers
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import List, Optional, Tuple

import numpy as np
import yaml

from .atomic import atomic_write_text

# The RoboND set-up: red items go to the dropbox named "left" (left arm), green ones to "right" (right arm).
# Override with plan_pick_place(..., arm_for_group=...) for other worlds.
ARM_FOR_GROUP = {"red": "left", "green": "right"}
UNKNOWN_LABEL = "unknown"  # the label classifier.ObjectClassifier gives low-confidence clusters (not imported: sklearn)
Position = Tuple[float, float, float]


class PickListError(ValueError):
    """A pick list or dropbox list that cannot be used; the message names the bad entry."""


@dataclass(frozen=True)
class PickItem:
    name: str
    group: str


@dataclass(frozen=True)
class Dropbox:
    name: str
    group: str
    position: Position


@dataclass(eq=False)  # compared by identity: elementwise == on the points array has no single truth value
class Detection:
    """One classified cluster: label, its points ((N,3) or (N,4) float, world frame) and the classifier's confidence."""
    label: str
    points: np.ndarray
    confidence: float


@dataclass(frozen=True)
class PickPlaceRequestData:
    """The PickPlace.srv request fields, as plain Python values (pick = object centroid, place = dropbox)."""
    test_scene_num: int
    object_name: str
    arm_name: str
    pick_position: Position
    place_position: Position


@dataclass
class PickPlacePlan:
    requests: List[PickPlaceRequestData] = field(default_factory=list)  # pick-list order, found items only
    missing: List[PickItem] = field(default_factory=list)  # on the pick list, not detected
    ignored: List[Detection] = field(default_factory=list)  # not on the list, unknown, no points, or a less
    #                                                         confident duplicate of a label that was used

    def yaml_dicts(self):
        return [make_yaml_dict(request) for request in self.requests]


def _entries(param, key, where):
    # Accept the rosparam value (a list) or the loaded config file ({key: [...]}), nothing else.
    if isinstance(param, dict) and set(param) == {key}:
        param = param[key]
    if not isinstance(param, (list, tuple)) or not param:
        raise PickListError(f"{where}: expected a non-empty list of entries, got {param!r}")
    for i, entry in enumerate(param):
        name = f"{where}[{i}]"
        if not isinstance(entry, dict):
            raise PickListError(f"{name}: expected a mapping, got {entry!r}")
        for k in ("name", "group"):
            if not isinstance(entry.get(k), str) or not entry[k].strip():
                raise PickListError(f"{name} {entry!r}: '{k}' must be a non-empty string")
        yield f"{name} ({entry['name']!r})", entry


def parse_dropboxes(dropbox_param, where="/dropbox") -> List[Dropbox]:
    """rosparam /dropbox ([{name, group, position: [x, y, z]}, ...]) -> Dropboxes; one box per group and name."""
    boxes, seen = [], {}
    for name, entry in _entries(dropbox_param, "dropbox", where):
        position = entry.get("position")
        if (not isinstance(position, (list, tuple)) or len(position) != 3
                or not all(isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
                           for v in position)):
            raise PickListError(f"{name}: 'position' must be 3 finite numbers [x, y, z], got {position!r}")
        for k in ("group", "name"):
            if (k, entry[k]) in seen:
                raise PickListError(f"{name}: {k} {entry[k]!r} already used by {seen[(k, entry[k])]}")
            seen[(k, entry[k])] = name
        boxes.append(Dropbox(entry["name"], entry["group"], tuple(float(v) for v in position)))
    return boxes


def parse_pick_list(object_list_param, dropboxes=None, where="/object_list") -> List[PickItem]:
    """rosparam /object_list ([{name, group}, ...]) -> PickItems in order; with dropboxes, every group needs one."""
    items, seen = [], {}
    groups = None if dropboxes is None else {box.group for box in dropboxes}
    for name, entry in _entries(object_list_param, "object_list", where):
        if entry["name"] in seen:
            raise PickListError(f"{name}: object already listed as {seen[entry['name']]}")
        if groups is not None and entry["group"] not in groups:
            raise PickListError(f"{name}: group {entry['group']!r} has no dropbox (dropbox groups: {sorted(groups)})")
        seen[entry["name"]] = name
        items.append(PickItem(entry["name"], entry["group"]))
    return items


def centroid(points) -> Position:
    """Mean x, y, z of the finite points, as Python floats (yaml.safe_dump cannot write numpy scalars)."""
    xyz = np.asarray(points, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] < 3:
        raise ValueError(f"points must be (N,3) or (N,4), got shape {xyz.shape}")
    xyz = xyz[np.isfinite(xyz[:, :3]).all(axis=1), :3]
    if not len(xyz):
        raise ValueError("no finite points: a cluster without points has no centroid")
    return tuple(float(v) for v in xyz.mean(axis=0))


def _checked_scene(test_scene_num):
    if isinstance(test_scene_num, bool) or not isinstance(test_scene_num, numbers.Integral) or test_scene_num < 1:
        raise ValueError(f"test_scene_num must be a positive integer, got {test_scene_num!r}")
    return int(test_scene_num)


def plan_pick_place(test_scene_num, pick_list, dropboxes, detections, unknown_label=UNKNOWN_LABEL,
                    arm_for_group=None, logger=None) -> PickPlacePlan:
    """One request per pick-list item that was detected, in pick-list order; see PickPlacePlan for the rest.

    A label detected twice (two clusters classified alike) uses the more confident detection (the first on a tie).
    Configuration errors (a group without dropbox or arm) raise PickListError whatever was detected.
    """
    log = logger or logging.getLogger(__name__)
    scene = _checked_scene(test_scene_num)
    arms = ARM_FOR_GROUP if arm_for_group is None else arm_for_group
    box_for_group = {}
    for box in dropboxes:
        if box.group in box_for_group:
            raise PickListError(f"dropboxes {box_for_group[box.group].name!r} and {box.name!r} "
                                f"share group {box.group!r}")
        box_for_group[box.group] = box
    for item in pick_list:
        if item.group not in box_for_group:
            raise PickListError(f"pick-list item {item.name!r}: group {item.group!r} has no dropbox")
        if item.group not in arms:
            raise PickListError(f"pick-list item {item.name!r}: group {item.group!r} has no arm in {arms!r}")

    plan = PickPlacePlan()
    wanted = {item.name for item in pick_list}
    best = {}  # label -> (detection, centroid)
    # Most confident first (sorted() is stable: the earlier detection wins a tie; NaN counts as least), so the
    # first usable one of a label is the one to pick and any later one is a duplicate.
    for det in sorted(detections, key=lambda d: -d.confidence if d.confidence == d.confidence else math.inf):
        reason = None
        if det.label == unknown_label or det.label not in wanted:
            reason = "unrecognised" if det.label == unknown_label else "not on the pick list"
        elif det.label in best:
            reason = f"duplicate, confidence {det.confidence:.3f} < {best[det.label][0].confidence:.3f}"
        else:
            try:
                best[det.label] = (det, centroid(det.points))
            except ValueError as exc:
                reason = str(exc)
        if reason:
            (log.info if reason in ("unrecognised", "not on the pick list") else log.warning)(
                "pick_place: ignoring detection %r: %s", det.label, reason)
            plan.ignored.append(det)

    for item in pick_list:
        if item.name not in best:
            log.warning("pick_place: scene %d: %r (group %s) not detected; skipped", scene, item.name, item.group)
            plan.missing.append(item)
            continue
        plan.requests.append(PickPlaceRequestData(scene, item.name, arms[item.group], best[item.name][1],
                                                  box_for_group[item.group].position))
    return plan


def _pose_dict(position):
    x, y, z = (float(v) for v in position)
    # The course's format: orientation left all zero (floats, as geometry_msgs/Pose's float64 fields give).
    return {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 0.0}}


def make_yaml_dict(request: PickPlaceRequestData) -> dict:
    """One object_list entry of output_<n>.yaml, keys in the reference order."""
    return {"test_scene_num": int(request.test_scene_num), "arm_name": str(request.arm_name),
            "object_name": str(request.object_name), "pick_pose": _pose_dict(request.pick_position),
            "place_pose": _pose_dict(request.place_position)}


def output_filename(test_scene_num, directory=".") -> Path:
    return Path(directory) / f"output_{_checked_scene(test_scene_num)}.yaml"


def send_to_yaml(path, dict_list) -> Path:
    """Write {"object_list": dict_list} atomically: readers (and a crash) see the old file or the new one, whole."""
    path = Path(path)
    text = yaml.safe_dump({"object_list": list(dict_list)}, sort_keys=False, default_flow_style=False)
    atomic_write_text(path, text)
    return path


@dataclass(frozen=True)
class StableResult:
    detections: Tuple[Detection, ...]  # those of the frame that made the result stable: plan from these
    frames: int


class ResultStabilizer:
    """Decides when a scene's result is settled enough to write its YAML (once per scene).

    Rule: a frame matches the first frame of the current streak when it has the same labels (as a multiset,
    'unknown' included) and every detection lies within position_tolerance_m of an unused detection with the same
    label there, so centroid jitter of millimetres is tolerated but two clusters swapping labels is not. A frame
    that does not match starts a new streak; a frame without detections (start-up, lost camera) clears the streak
    so an empty result is never locked in. Detections without finite points are left out. update() returns True
    on the frame completing frames_required matching frames in a row, once; later frames return False until reset()
    (call it when the scene changes).
    """

    def __init__(self, frames_required=3, position_tolerance_m=0.02, logger=None):
        if frames_required < 1 or position_tolerance_m < 0:
            raise ValueError("frames_required must be >= 1 and position_tolerance_m >= 0")
        self.frames_required = int(frames_required)
        self.position_tolerance_m = float(position_tolerance_m)
        self.log = logger or logging.getLogger(__name__)
        self.reset()

    def reset(self):
        self.result: Optional[StableResult] = None
        self._anchor, self._count = None, 0

    @property
    def is_stable(self):
        return self.result is not None

    def update(self, detections) -> bool:
        if self.result is not None:
            return False
        frame = defaultdict(list)  # label -> centroids
        for det in detections:
            try:
                frame[det.label].append(np.array(centroid(det.points)))
            except ValueError:
                continue
        if not frame:
            self._anchor, self._count = None, 0
            return False
        if self._anchor is not None and self._matches(frame):
            self._count += 1
        else:
            if self._anchor is not None:
                self.log.info("pick_place: result changed (%s -> %s); counting again",
                              sorted(self._anchor), sorted(frame))
            self._anchor, self._count = frame, 1
        if self._count >= self.frames_required:
            self.result = StableResult(tuple(detections), self._count)
            return True
        return False

    def _matches(self, frame):
        if {k: len(v) for k, v in frame.items()} != {k: len(v) for k, v in self._anchor.items()}:
            return False
        for label, positions in frame.items():
            unused = list(self._anchor[label])
            for p in positions:
                near = [i for i, q in enumerate(unused) if np.linalg.norm(p - q) <= self.position_tolerance_m]
                if not near:
                    return False
                unused.pop(near[0])
        return True
