"""Pick-and-place planning: pick list + dropboxes + classified clusters -> PickPlace requests and output_<n>.yaml.

The seed's pr2_mover without ROS and without its shortcuts: a pick-list item that was not detected is skipped and
reported (labels.index() used to raise, and a made-up pose would send the arm to a wrong place); the arm and the
place pose come from the item's group; the YAML is written atomically, once per scene, when the result is stable.
ROS-free: the node turns a PickPlaceRequestData into the PickPlace.srv fields and the rosparams into plain lists.
"""
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import List

import numpy as np
import yaml

from ..atomic import atomic_write_text
from ..labels import UNKNOWN_LABEL
from ..validation import as_int, require
from ..yaml_file import read_yaml
from .pick_list import PickItem, PickListError, Position

# The RoboND set-up: red items go to the dropbox named "left" (left arm), green ones to "right" (right arm).
# Override with plan_pick_place(..., arm_for_group=...) for other worlds.
ARM_FOR_GROUP = {"red": "left", "green": "right"}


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


def centroid(points) -> Position:
    """Mean x, y, z of the finite points, as Python floats (yaml.safe_dump cannot write numpy scalars)."""
    xyz = np.asarray(points, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] < 3:
        raise ValueError(f"points must be (N,3) or (N,4), got shape {xyz.shape}")
    xyz = xyz[np.isfinite(xyz[:, :3]).all(axis=1), :3]
    if not len(xyz):
        raise ValueError("no finite points: a cluster without points has no centroid")
    return tuple(float(v) for v in xyz.mean(axis=0))


def checked_scene_num(test_scene_num, key="test_scene_num"):
    """A scene number: a positive int (a bool, float or string is refused, never coerced: `true` or 2.9 must not
    become scene 1 or 2 and overwrite its result)."""
    scene = as_int(test_scene_num, key, PickListError)
    require(scene >= 1, key, scene, "must be >= 1", PickListError)
    return scene


def plan_pick_place(test_scene_num, pick_list, dropboxes, detections, unknown_label=UNKNOWN_LABEL,
                    arm_for_group=None, logger=None) -> PickPlacePlan:
    """One request per pick-list item that was detected, in pick-list order; see PickPlacePlan for the rest.

    A label detected twice (two clusters classified alike) uses the more confident detection (the first on a tie).
    Configuration errors (a group without dropbox or arm) raise PickListError whatever was detected.
    """
    log = logger or logging.getLogger(__name__)
    scene = checked_scene_num(test_scene_num)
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
    return Path(directory) / f"output_{checked_scene_num(test_scene_num)}.yaml"


def send_to_yaml(path, dict_list) -> Path:
    """Write {"object_list": dict_list} atomically: readers (and a crash) see the old file or the new one, whole."""
    path = Path(path)
    text = yaml.safe_dump({"object_list": list(dict_list)}, sort_keys=False, default_flow_style=False)
    atomic_write_text(path, text)
    return path


def write_output_yaml(test_scene_num, directory, dict_list, filename=None) -> Path:
    """send_to_yaml to <directory>/output_<scene>.yaml (or <directory>/<filename>: the challenge's
    output_challenge.yaml), but never over another scene's result: an existing file is replaced only when every
    entry in it is for this scene (PickListError otherwise, the file untouched)."""
    scene = checked_scene_num(test_scene_num)
    path = Path(directory) / filename if filename else output_filename(scene, directory)
    if path.exists():
        data = read_yaml(path, PickListError, "output file")
        entries = data.get("object_list") if isinstance(data, dict) else None
        if not isinstance(entries, list):
            raise PickListError(f"{path} exists and is not an output file (no object_list): not replaced")
        theirs = sorted({e.get("test_scene_num") for e in entries if isinstance(e, dict)} - {scene}, key=str)
        if theirs:
            raise PickListError(f"{path} holds the result of scene {theirs[0]}: not replaced by scene {scene}'s")
    return send_to_yaml(path, dict_list)
