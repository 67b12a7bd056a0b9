"""Score a Recognition against the simulator's per-point truth (benchmarks and tests only, never the perception path).

Each cluster's truth is the body most of its full-resolution points came from. An object is visible when the
clean camera frame shows at least `min_visible_points` of it; a visible trained object is labelled when exactly one
cluster is mostly that object and carries its name. A wrong label is a cluster named X that is mostly something
else; an extra cluster is one that is mostly no object at all (table, robot, noise); a distractor (an object the
classifier was never trained on) is accepted when its cluster carries any name but unknown.
"""
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from ..labels import UNKNOWN_LABEL
from ..perception.cloud import PointColumns
from ..perception.pipeline import PerceptionPipeline
from ..perception.voxels import first_per_voxel, voxel_grid


@dataclass
class RecognitionScore:
    visible: List[str] = field(default_factory=list)          # trained objects the camera sees
    labelled: List[str] = field(default_factory=list)         # ... found as one cluster with their name
    missing: List[str] = field(default_factory=list)          # ... not labelled (merged, unknown, split, lost)
    wrong: List[tuple] = field(default_factory=list)          # (label given, object it is mostly)
    extra: int = 0                                            # clusters that are mostly no object
    distractors_accepted: List[tuple] = field(default_factory=list)   # (distractor, label given)
    distractors_seen: int = 0
    centroid_errors_m: Dict[str, float] = field(default_factory=dict)

    def merge(self, other: "RecognitionScore"):
        for name in ("visible", "labelled", "missing", "wrong", "distractors_accepted"):
            getattr(self, name).extend(getattr(other, name))
        self.extra += other.extra
        self.distractors_seen += other.distractors_seen
        self.centroid_errors_m.update({f"{len(self.centroid_errors_m)}:{k}": v
                                       for k, v in other.centroid_errors_m.items()})
        return self


def crop_mask(config):
    """points -> mask of the points the PipelineConfig's passthrough keeps (the pipeline's own crop)."""
    def mask(points):
        keep = np.zeros(len(points), dtype=bool)
        keep[PerceptionPipeline._crop(PointColumns.of_array(points), config.passthrough)] = True
        return keep
    return mask


def visible_objects(clean_frame, body_names, names, min_visible_points=30, crop=None, min_voxels=None,
                    leaf_size_m=0.01, voxel_minimum=None):
    """name -> (visible surface centroid (3,), point count) of each named object seen in a noise-free frame;
    crop(points) -> mask limits it to what the pipeline's crop keeps. min_voxels: the object must also cover that
    many voxels of leaf_size_m (give the pipeline's min_cluster_size: less than that, no cluster could hold it;
    measured in clutter, such objects show 40-50 points, a 2 x 2 cm corner behind another object).
    voxel_minimum(counts) -> points a voxel needs (give the pipeline's PerceptionPipeline.voxel_minimum): then only
    voxels the pipeline's voxel grid keeps count, as only those can be in a cluster (measured in clutter: corners of
    43-51 points cover 8-11 voxels, of which 6-7 hold the 3 points a 640 x 480 frame's voxel needs)."""
    points, body = clean_frame.points, clean_frame.body
    if crop is not None:
        keep = crop(points)
        points, body = points[keep], body[keep]
    kept_voxel = None
    if min_voxels and voxel_minimum is not None:
        grid = voxel_grid(points[:, :3], leaf_size_m)
        kept_voxel = grid.counts >= voxel_minimum(grid.counts)
    by_name = {v: k for k, v in body_names.items()}
    out = {}
    for name in names:
        mask = body == by_name.get(name, -999)
        if int(mask.sum()) < min_visible_points:
            continue
        if min_voxels:
            if kept_voxel is not None:
                voxels = np.unique(grid.point_voxel[mask])
                if int(kept_voxel[voxels].sum()) < min_voxels:
                    continue
            elif len(first_per_voxel(points[mask, :3], leaf_size_m)) < min_voxels:
                continue
        out[name] = (points[mask, :3].astype(np.float64).mean(axis=0), int(mask.sum()))
    return out


def score_recognition(recognition, point_body, body_names, visible, distractors=(), trained=None) -> RecognitionScore:
    """recognition: what ObjectRecognizer returned for the noisy frame whose per-point body ids are point_body;
    visible: visible_objects() of the same scene; trained: the classifier's classes (others are distractors)."""
    score = RecognitionScore()
    truth_of_cluster: List[Optional[str]] = []
    for member in (o.members for o in recognition.objects):
        bodies, counts = np.unique(point_body[member], return_counts=True)
        body = int(bodies[int(np.argmax(counts))])
        truth_of_cluster.append(body_names.get(body))
    distractors = set(distractors)
    if trained is not None:
        distractors |= {n for n in visible if n not in set(trained)}
    for obj, truth in zip(recognition.objects, truth_of_cluster):
        if truth is None or truth not in visible:
            if truth not in distractors:
                score.extra += 1
            continue
        if truth in distractors:
            if obj.label != UNKNOWN_LABEL:
                score.distractors_accepted.append((truth, obj.label))
        elif obj.label not in (UNKNOWN_LABEL, truth):
            score.wrong.append((obj.label, truth))
    score.distractors_seen = len(distractors & set(visible))
    for name, (centroid, _) in visible.items():
        if name in distractors:
            continue
        score.visible.append(name)
        hits = [o for o, t in zip(recognition.objects, truth_of_cluster) if t == name and o.label == name]
        if len(hits) == 1:
            score.labelled.append(name)
            score.centroid_errors_m[name] = float(np.linalg.norm(np.asarray(hits[0].centroid) - centroid))
        else:
            score.missing.append(name)
    return score


__all__ = ["RecognitionScore", "visible_objects", "score_recognition"]
