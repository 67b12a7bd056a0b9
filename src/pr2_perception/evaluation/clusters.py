"""Score a pipeline result against per-point ground truth (tests, benchmarks and demos only; never the
perception path)."""
from dataclasses import dataclass
from typing import List

import numpy as np


@dataclass
class ClusterScore:
    size: int
    label: int          # majority ground-truth label of the cluster's points (<= 0: not an object)
    purity: float       # share of the cluster's points that carry that label
    centroid: np.ndarray  # the pick centroid: mean of the cluster's full-resolution points (float64)
    label_counts: dict  # ground-truth label -> number of the cluster's points


@dataclass
class SegmentationScore:
    clusters: List[ClusterScore]
    n_objects: int
    found_once: List[int]   # object labels that are the majority of exactly one cluster
    split: List[int]        # object labels that are the majority of several clusters
    missing: List[int]      # object labels that are no cluster's majority (missed, or merged into another)
    min_purity: float

    @property
    def perfect(self):
        return len(self.found_once) == self.n_objects and len(self.clusters) == self.n_objects


def score_clusters(result, labels, n_objects, full_resolution=False) -> SegmentationScore:
    """labels: (N,) ground truth of the points given to run(); objects are labelled 1..n_objects.
    full_resolution: count every input point a cluster stands for (cluster_members: what its pick centroid is the
    mean of, comparable with an object's point count in the cloud) instead of one point per voxel
    (cluster_sources)."""
    labels = np.asarray(labels)
    scores = []
    per_cluster = result.cluster_members if full_resolution else result.cluster_sources
    for source, centroid in zip(per_cluster, result.centroids()):
        values, counts = np.unique(labels[source], return_counts=True)
        best = int(np.argmax(counts))
        scores.append(ClusterScore(len(source), int(values[best]), float(counts[best] / len(source)), centroid,
                                   dict(zip(values.tolist(), counts.tolist()))))
    majority = [s.label for s in scores]
    objects = range(1, n_objects + 1)
    return SegmentationScore(
        clusters=scores, n_objects=n_objects,
        found_once=[o for o in objects if majority.count(o) == 1],
        split=[o for o in objects if majority.count(o) > 1],
        missing=[o for o in objects if majority.count(o) == 0],
        min_purity=min((s.purity for s in scores), default=0.0))
