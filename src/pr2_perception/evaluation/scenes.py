"""Judge an output_<scene>.yaml against the simulator's ground truth, and draw what perception found.

Evaluation only: this module reads the simulator's truth (which body each point belongs to), which the perception
path never does. An item is correctly labelled when its pick pose lies within `match_radius_m` of the visible
surface centroid of the object it names, and closer to it than to any other object; when the nearest object is
another one, the perception labelled that object with this item's name (a wrong label).
"""
import statistics
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np
from PIL import Image, ImageDraw

from ..atomic import atomic_write_png
from ..validation import InputError
from ..yaml_file import read_yaml
from ..labels import UNKNOWN_LABEL
from ..manipulation.pick_place import ARM_FOR_GROUP


@dataclass
class ItemScore:
    name: str
    group: str
    in_yaml: bool = False
    correct: bool = False
    wrong_label: bool = False           # the pose is at another object: that object was labelled `name`
    nearest_object: Optional[str] = None
    centroid_error_m: Optional[float] = None   # to the named object's true centroid (correct items only)
    arm_ok: bool = False
    place_ok: bool = False


@dataclass
class SceneScore:
    scene: int
    items: List[ItemScore] = field(default_factory=list)
    latency_ms: Optional[float] = None

    @property
    def n_correct(self):
        return sum(i.correct and i.arm_ok and i.place_ok for i in self.items)

    @property
    def n_wrong(self):
        return sum(i.wrong_label for i in self.items)

    def centroid_errors_m(self):
        return [i.centroid_error_m for i in self.items if i.centroid_error_m is not None]

    def summary(self):
        errors = self.centroid_errors_m()
        return {"scene": self.scene, "pick_list_items": len(self.items), "correctly_labelled": self.n_correct,
                "wrong_labels": self.n_wrong, "missing": sum(not i.in_yaml for i in self.items),
                "centroid_error_mean_m": float(np.mean(errors)) if errors else None,
                "centroid_error_max_m": float(np.max(errors)) if errors else None,
                "perception_latency_ms": self.latency_ms, "items": [asdict(i) for i in self.items]}


def true_surface_centroids(sim, names) -> Dict[str, np.ndarray]:
    """Mean of the clean camera points of each named object (what a perfect cluster would average)."""
    frame = sim.capture(noise=False)
    states = sim.object_states()
    out = {}
    for name in names:
        pts = frame.points[frame.body == states[name].body]
        if len(pts):
            out[name] = pts[:, :3].astype(np.float64).mean(axis=0)
    return out


def judge_output(yaml_path, scene, pick_list, dropboxes, truth: Dict[str, np.ndarray], match_radius_m=0.03,
                 arm_for_group=None) -> SceneScore:
    """pick_list: [PickItem]; dropboxes: [Dropbox]; truth: object name -> true centroid (every scene object)."""
    arms = arm_for_group or ARM_FOR_GROUP
    boxes = {b.group: np.asarray(b.position) for b in dropboxes}
    # no file: nothing was written for this scene (every item missing); a broken file raises InputError
    entries = ((read_yaml(yaml_path, InputError, "output") or {}).get("object_list") or []
               if Path(yaml_path).exists() else [])
    by_name = {e.get("object_name"): e for e in entries if isinstance(e, dict)}
    score = SceneScore(scene)
    names = list(truth)
    centres = np.array([truth[n] for n in names]) if names else np.empty((0, 3))
    for item in pick_list:
        s = ItemScore(item.name, item.group)
        entry = by_name.get(item.name)
        if entry is not None and int(entry.get("test_scene_num", -1)) == int(scene):
            s.in_yaml = True
            pick = _position(entry["pick_pose"])
            distances = np.linalg.norm(centres - pick, axis=1)
            nearest = int(np.argmin(distances))
            s.nearest_object = names[nearest]
            if names[nearest] == item.name and distances[nearest] <= match_radius_m:
                s.correct = True
                s.centroid_error_m = float(distances[nearest])
            elif names[nearest] != item.name:
                s.wrong_label = True
            s.arm_ok = entry.get("arm_name") == arms.get(item.group)
            s.place_ok = bool(np.allclose(_position(entry["place_pose"]), boxes.get(item.group, np.full(3, np.nan)),
                                          atol=1e-6))
        score.items.append(s)
    return score


def execution_summary(path):
    """What pr2_sim reported for each pick (simulator truth), or None when the scene was not executed."""
    if not path.exists():
        return None
    picks = (read_yaml(path, InputError, "execution report") or {}).get("picks") or []
    times = [p["sim_time_s"] for p in picks]
    return {"picks": len(picks), "placed_in_correct_box": sum(p["success"] for p in picks),
            "dropped": sum(p["dropped"] for p in picks),
            "knocked_over": sorted({name for p in picks for name in p["knocked"]}),
            "sim_time_per_pick_median_s": statistics.median(times) if times else None,
            "sim_time_per_pick_max_s": max(times) if times else None, "details": picks}


def _position(pose):
    p = pose["position"]
    return np.array([float(p["x"]), float(p["y"]), float(p["z"])])


def annotate(frame, recognition, path, width):
    """The camera image with each recognised cluster outlined (its pixels' bounding box) and labelled."""
    image = Image.fromarray(frame.rgb.copy())
    draw = ImageDraw.Draw(image)
    for obj in recognition.objects:
        pixels = frame.pixel[obj.members]  # members index the points given to recognize(): the frame's points
        pixels = pixels[pixels >= 0]  # noise points have no pixel
        if not len(pixels):
            continue
        v, u = np.divmod(pixels, width)
        box = (int(u.min()), int(v.min()), int(u.max()), int(v.max()))
        colour = (0, 255, 0) if obj.label != UNKNOWN_LABEL else (255, 64, 64)
        draw.rectangle(box, outline=colour, width=2)
        text = f"{obj.label} {obj.confidence:.2f}"
        draw.rectangle((box[0], max(0, box[1] - 12), box[0] + 7 * len(text), box[1]), fill=(0, 0, 0))
        draw.text((box[0] + 1, max(0, box[1] - 12)), text, fill=colour)
    return atomic_write_png(path, image)
