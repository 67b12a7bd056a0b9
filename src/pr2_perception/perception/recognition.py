"""Recognition: the perception pipeline plus the trained classifier, per cloud (the work of the seed's
pcl_callback, minus ROS). Used by the perception node, the demo's evaluation and the rosbag test alike.
"""
import time
from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from ..labels import UNKNOWN_LABEL
from .classifier import ObjectClassifier
from .features import extract_features
from .pipeline import PerceptionPipeline, PipelineResult


@dataclass
class RecognizedObject:
    label: str                  # the classifier's label, or "unknown" below the confidence threshold
    confidence: float           # calibrated probability of that label
    cluster: np.ndarray         # (M,4) downsampled cluster (what the features were computed on)
    full_cluster: np.ndarray    # (M',4) every sensor point the cluster stands for
    centroid: tuple             # mean x, y, z of full_cluster, plain floats (the pick position)


@dataclass
class Recognition:
    objects: List[RecognizedObject] = field(default_factory=list)
    pipeline: Optional[PipelineResult] = None
    timings: dict = field(default_factory=dict)   # pipeline stages + "features", "classify", "total"

    @property
    def labels(self):
        return [o.label for o in self.objects]


class ObjectRecognizer:
    """pipeline -> features per cluster -> classifier; features use the classifier's own FeatureConfig, so
    run-time features always match training."""

    def __init__(self, pipeline: PerceptionPipeline, classifier: ObjectClassifier, min_confidence=0.0):
        self.pipeline = pipeline
        self.classifier = classifier
        self.min_confidence = float(min_confidence)

    def recognize(self, points) -> Recognition:
        started = time.perf_counter()
        result = self.pipeline.run(points)
        recognition = Recognition(pipeline=result, timings=dict(result.timings))
        if not result.clusters:
            recognition.timings["total"] = time.perf_counter() - started
            return recognition
        tick = time.perf_counter()
        features = np.array([extract_features(c, self.classifier.features_, self.pipeline.backend)
                             for c in result.clusters])
        recognition.timings["features"] = time.perf_counter() - tick
        tick = time.perf_counter()
        labels, confidence = self.classifier.predict_with_confidence(features, self.min_confidence)
        # a cluster without colour (a depth-only cloud, a colour field the node could not read) cannot be told
        # apart by a model trained on colour: unknown, never a confident guess from its shape alone
        colourless = np.array([not np.isfinite(c[:, 3]).any() for c in result.clusters])
        labels, confidence = np.where(colourless, UNKNOWN_LABEL, labels), np.where(colourless, 0.0, confidence)
        recognition.timings["classify"] = time.perf_counter() - tick
        for label, conf, cluster, full, centroid in zip(labels, confidence, result.clusters, result.full_clusters,
                                                         result.centroids()):
            recognition.objects.append(RecognizedObject(str(label), float(conf), cluster, full,
                                                        tuple(float(v) for v in centroid)))
        recognition.timings["total"] = time.perf_counter() - started
        return recognition


__all__ = ["ObjectRecognizer", "Recognition", "RecognizedObject", "UNKNOWN_LABEL"]
