"""Recognition: the perception pipeline plus the trained classifier, per cloud (the work of the seed's
pcl_callback, minus ROS). Used by the perception node, the demo's evaluation and the rosbag test alike.
"""
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from ..labels import UNKNOWN_LABEL
from .classifier import ObjectClassifier
from .cloud import centroid_xyz
from .config import PipelineConfig
from .features import extract_features_of_clusters
from .model_file import load_model
from .pipeline import PerceptionPipeline, PipelineResult
from .splitting import ClusterSplitter


@dataclass
class RecognizedObject:
    label: str                  # the classifier's label, or "unknown" below the confidence threshold
    confidence: float           # calibrated probability of that label
    cluster: np.ndarray         # (M,4) downsampled cluster (what the features were computed on)
    full_cluster: np.ndarray    # (M',4) every sensor point the cluster stands for
    centroid: tuple             # mean x, y, z of full_cluster, plain floats (the pick position)
    members: np.ndarray = None  # (M',) index of each full_cluster point in the cloud given to recognize()
    split: bool = False         # a part of a cluster the splitter separated (see splitting.py)
    # the SVM's probability of each label before the confidence threshold and novelty (None: a split part)
    probabilities: Optional[Dict[str, float]] = None


@dataclass
class Recognition:
    objects: List[RecognizedObject] = field(default_factory=list)
    pipeline: Optional[PipelineResult] = None
    timings: dict = field(default_factory=dict)   # pipeline stages + "features", "classify", "total"

    @property
    def labels(self):
        return [o.label for o in self.objects]


class ObjectRecognizer:
    """pipeline -> features per cluster -> classifier (novel clusters are unknown) -> clusters it cannot vouch for
    split and re-classified (splitting.py). Features use the classifier's own FeatureConfig, so run-time features
    always match training."""

    def __init__(self, pipeline: PerceptionPipeline, classifier: ObjectClassifier, min_confidence=0.0):
        self.pipeline = pipeline
        self.classifier = classifier
        self.min_confidence = float(min_confidence)

    @classmethod
    def from_files(cls, model_path, config_path, min_confidence=0.0, backend=None):
        """A recognizer from a model file and a pipeline YAML (InputError subclasses when either is bad)."""
        classifier = load_model(model_path)
        return cls(PerceptionPipeline(PipelineConfig.from_yaml(config_path), backend=backend), classifier,
                   min_confidence)

    def recognize(self, points) -> Recognition:
        started = time.perf_counter()
        pipeline = self.pipeline      # one read: a live reconfiguration swaps it between clouds, never within one
        features_config = self.classifier.features_
        result = pipeline.run(points, pairs_within_m=features_config.normal_radius_m)
        recognition = Recognition(pipeline=result, timings=dict(result.timings))
        if not result.clusters:
            recognition.timings["total"] = time.perf_counter() - started
            return recognition
        tick = time.perf_counter()
        features = extract_features_of_clusters(result.clusters, features_config, pairs=result.cluster_pairs)
        recognition.timings["features"] = time.perf_counter() - tick
        tick = time.perf_counter()
        labels, confidence, proba = self.classifier.predict_with_confidence(features, self.min_confidence,
                                                                            reject_novel=True, return_proba=True)
        classes = [str(c) for c in self.classifier.classes_]
        # a cluster without colour (a depth-only cloud, a colour field the node could not read) cannot be told
        # apart by a model trained on colour: unknown, never a confident guess from its shape alone
        colourless = np.array([not np.isfinite(c[:, 3]).any() for c in result.clusters])
        labels, confidence = np.where(colourless, UNKNOWN_LABEL, labels), np.where(colourless, 0.0, confidence)
        larger = self.classifier.larger_than_trained(features, labels, pipeline.config.splitting.larger_margin_m)
        recognition.timings["classify"] = time.perf_counter() - tick
        tick = time.perf_counter()
        splitter = ClusterSplitter(pipeline, self.classifier, self.min_confidence)
        for label, conf, p, cluster, full, members, plane, is_colourless, is_larger in zip(
                labels, confidence, proba, result.clusters, result.full_clusters, result.cluster_members,
                result.cluster_planes, colourless, larger):
            tried = not is_colourless and splitter.should_try(label, conf, len(cluster), is_larger)
            parts = splitter.split(full, plane, cuts=label == UNKNOWN_LABEL or is_larger) if tried else None
            if parts is None:
                recognition.objects.append(_recognized(
                    str(label), float(conf), cluster, full, members,
                    probabilities=None if is_colourless else dict(zip(classes, map(float, p)))))
                continue
            for part in parts:
                recognition.objects.append(_recognized(part.label, part.confidence, part.cluster, full[part.rows],
                                                       members[part.rows], split=True))
        recognition.objects = _same_labels_joined(_fragments_joined(recognition.objects, splitter), splitter)
        recognition.timings["splitting"] = time.perf_counter() - tick
        recognition.timings["total"] = time.perf_counter() - started
        return recognition


def _fragments_joined(objects, splitter):
    """An unknown cluster that is a piece of a labelled neighbour (an object split in two by one in front of it)
    joins it when the two together keep the neighbour's label (ClusterSplitter.joined) and that label is the likeliest
    the SVM found for the piece alone. A piece likelier something else is another object, seen too little to name.
    Measured in clutter (bench/clutter_bench.py, 30 layouts per gap): two glue bottles of 14 and 18 voxels (glue
    0.54 and 0.73) and soda cans, a distractor (glue 0.31-0.45; soap or snacks 0.03-0.14), had joined a neighbour
    1-2 cm away and pulled its centroid up to 35 mm off. A test of likelihood ratios instead (join unless 4x likelier
    another label) still let two soda cans in (2.3x, 3.7x); the price of this one is a 10-voxel fragment of biscuits
    in scene 3 at 320x240 (soap2 0.28, biscuits 0.20) left apart, unknown."""
    named = [o for o in objects if o.label != UNKNOWN_LABEL]
    unknown = []
    for piece in (o for o in objects if o.label == UNKNOWN_LABEL):
        odds = piece.probabilities
        likeliest = max(odds, key=odds.get) if odds else None
        candidates = [k for k, o in enumerate(named) if likeliest in (None, o.label)]
        near = splitter.neighbours(piece.cluster, [named[k].cluster for k in candidates])
        for k in (candidates[j] for j in near):
            part = splitter.joined(named[k].full_cluster, piece.full_cluster, named[k].label)
            if part is not None:
                named[k] = _recognized(part.label, part.confidence, part.cluster,
                                       np.concatenate([named[k].full_cluster, piece.full_cluster]),
                                       np.concatenate([named[k].members, piece.members]), split=named[k].split)
                break
        else:
            unknown.append(piece)
    return named + unknown


def _same_labels_joined(objects, splitter):
    """Two clusters given one label within splitting.join_within_m of each other are two pieces of one object (an
    object behind a narrower one, seen on both sides of it) when together they keep that label, i.e. are neither
    novel nor larger than that object ever was: joined. Otherwise they stay two of a kind. Measured in clutter
    (bench/clutter_bench.py, 2 cm gaps, seed 10): one eraser came out as two 'eraser' clusters (0.87 and 0.75)."""
    objects = list(objects)
    k = 0
    while k < len(objects):
        a = objects[k]
        twin = None
        if a.label != UNKNOWN_LABEL:
            same = [j for j in range(k + 1, len(objects)) if objects[j].label == a.label]
            for n in splitter.neighbours(a.cluster, [objects[j].cluster for j in same]):
                b = objects[same[n]]
                part = splitter.joined(a.full_cluster, b.full_cluster, a.label)
                if part is not None:
                    twin = same[n]
                    objects[k] = _recognized(part.label, part.confidence, part.cluster,
                                             np.concatenate([a.full_cluster, b.full_cluster]),
                                             np.concatenate([a.members, b.members]), split=a.split or b.split)
                    break
        if twin is None:
            k += 1
        else:
            del objects[twin]      # and look at the joined object again: a third piece may join it too
    return objects


def _recognized(label, confidence, cluster, full, members, split=False, probabilities=None):
    centroid = tuple(float(v) for v in centroid_xyz(full))
    return RecognizedObject(label, confidence, cluster, full, centroid, members, split, probabilities)


__all__ = ["ObjectRecognizer", "Recognition", "RecognizedObject", "UNKNOWN_LABEL"]
