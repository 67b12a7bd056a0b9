"""Splitting a cluster that holds several objects (hypothesise, then let the classifier verify).

Objects closer than the cluster tolerance come out as one cluster: labelled unknown (the classifier's novelty check
flags it, or its confidence is low), or, when one object dominates, as that object at a modest confidence or with
an extent larger than that object ever had in training. Measured on the touching, 0.5 and 1 cm layouts of seeds
0-11, one or the other (confidence below split_below_confidence, 0.8) holds for all 38 merged clusters and for 6
of 72 single objects. Such a cluster is split into parts, and a split is kept only if the classifier confirms it.
Candidate splits, cheapest first, each on the cluster's full-resolution points without the table's skirt (points
just above the plane that bridge the gap at the objects' feet):

1. re-clustering on finer voxel grids with finer tolerances (fine_ and finer_tolerance_m, on voxels of half the
   tolerance): separates gaps down to about that tolerance;
2. convex patches: the fine voxels' neighbour graph without the voxels on concave creases (concavity()). Touching
   objects meet in a concave crease (seen from the camera: a face against a face, a top under a wall), while one
   object's surface only bends convexly, so the components are the objects (the idea of PCL's LCCP segmentation,
   per voxel rather than per supervoxel edge). Measured on the touching layouts' merged clusters of seeds 0-11:
   11 of 13 come apart into one pure patch per object, against 0 of 13 for LCCP's per-edge test on these voxels
   (the normals on both sides of a crease are blended, so no single edge looks concave enough);
3. for a cluster nothing could name, or one larger than its label ever was: straight cuts across the footprint, one
   per direction, where the colours on the two sides differ most (colour_cuts): objects that touch without a crease,
   side by side with their fronts in one plane.

A split keeps the parts the classifier names and splits its parts that may still hold several objects again
(max_depth), so five objects in one cluster come apart in steps, and an object merged with something never trained
on (a distractor) comes out named beside an unknown part. Pieces given one label are joined back unless together
they lose it (larger than that object ever was: then they are two of it), an unnamed piece joins a named neighbour
that keeps its label with it, and a part nothing can name stays unknown. A colour cut (the weakest evidence) counts
only when it names two different objects. Parts are downsampled exactly as the pipeline downsamples a cloud
(voxels.downsample, the same leaf and density-following minimum), so their features are the features the classifier
was trained on.
"""
from dataclasses import dataclass
from typing import List, Optional

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..labels import UNKNOWN_LABEL
from .cloud import rgb_to_hsv, unpack_rgb
from .clustering import euclidean_clusters
from .features import extract_features_of_clusters
from .normals import estimate_normals
from .voxels import downsample


@dataclass
class Part:
    label: str
    confidence: float
    cluster: np.ndarray         # (M,4) downsampled points: what the features were computed on
    rows: np.ndarray            # indices into the full-resolution cluster that was split
    larger_than_trained: bool = False   # ObjectClassifier.larger_than_trained


class ClusterSplitter:
    """split(full_cluster, plane, labelled) -> [Part, ...] verified by the classifier, or None (keep it whole)."""

    def __init__(self, pipeline, classifier, min_confidence):
        self.pipeline = pipeline
        self.classifier = classifier
        self.min_confidence = float(min_confidence)

    @property
    def config(self):
        return self.pipeline.config

    def should_try(self, label, confidence, n_voxels, larger_than_trained=False):
        """Whether a cluster (n_voxels: its downsampled size) with this label and confidence may hold several
        objects (see the module docstring); two objects need at least twice the smallest cluster's voxels."""
        cfg = self.config.splitting
        return (cfg.enabled and n_voxels >= 2 * self.config.clustering.min_cluster_size
                and (label == UNKNOWN_LABEL or confidence < cfg.split_below_confidence or larger_than_trained))

    def split(self, full_cluster, plane, cuts=True) -> Optional[List[Part]]:
        """Parts of a cluster that holds several objects, or None. cuts: colour cuts may be tried too (weak
        evidence: for a cluster nothing could name, or larger than its label ever was)."""
        rows = self._above_skirt(full_cluster, plane, self.config.splitting.table_skirt_m)
        return self._resolve(full_cluster, rows, cuts, depth=0)

    def _resolve(self, full_cluster, rows, cuts, depth):
        cfg = self.config.splitting
        for kind, partition in self._candidates(full_cluster, rows, cfg, cuts):
            parts = self._same_labels_joined(full_cluster, self._labelled(partition, full_cluster))
            if len(parts) < 2 or all(p.label == UNKNOWN_LABEL for p in parts):
                continue
            out, unnamed = [], []
            for part in parts:    # a part may still hold several objects: split it again, as its own cluster
                deeper = None
                if depth + 1 < cfg.max_depth and self.should_try(part.label, part.confidence, len(part.cluster),
                                                                 part.larger_than_trained):
                    deeper = self._resolve(full_cluster, part.rows, part.label == UNKNOWN_LABEL
                                           or part.larger_than_trained, depth + 1)
                for piece in deeper or [part]:
                    (unnamed if piece.label == UNKNOWN_LABEL else out).append(piece)
            out = self._same_labels_joined(full_cluster, out)
            if kind == "colour" and (len(out) < 2 or len({p.label for p in out}) < len(out)):
                # a colour cut is weak evidence: one object named and the rest unnamed is a bit cut off it, two of
                # one kind may be one object cut through; only two different objects named make it a split
                continue
            result = self._joined_back(full_cluster, out, unnamed)
            if len(result) >= 2:   # else every piece went back to one object: no split
                return result
        return None

    def _same_labels_joined(self, full_cluster, parts):
        """Parts given one label are pieces of that object (one in front cut it in two) when, joined, they keep the
        label (so are not novel, nor larger than it ever was plus the margin): then they are joined; otherwise
        they stay two objects of one kind (two copies side by side)."""
        by_label = {}
        for part in parts:
            if part.label != UNKNOWN_LABEL:
                by_label.setdefault(part.label, []).append(part)
        out = [p for p in parts if p.label == UNKNOWN_LABEL]
        for label, same in by_label.items():
            if len(same) > 1:
                again = self._labelled([np.concatenate([p.rows for p in same])], full_cluster)
                if again and again[0].label == label:
                    same = again
            out.extend(same)
        return out

    def _joined_back(self, full_cluster, named, unnamed):
        """Each unnamed part joins the nearest named part that keeps its label with it (a piece of that object cut
        off, say its shaded side); the others stay unknown."""
        for part in unnamed:
            centre = full_cluster[part.rows, :3].mean(axis=0)
            order = sorted(range(len(named)), key=lambda k: np.linalg.norm(
                full_cluster[named[k].rows, :3].mean(axis=0) - centre))
            for k in order:
                joined = self._labelled([np.concatenate([named[k].rows, part.rows])], full_cluster)
                if joined and joined[0].label == named[k].label:
                    named[k] = joined[0]
                    break
            else:
                named.append(part)
        return named

    def neighbours(self, cluster, others):
        """Indices of the `others` (downsampled clusters) within splitting.join_within_m of `cluster`, nearest
        first."""
        reach = self.config.splitting.join_within_m
        if reach <= 0 or not others or not len(cluster):
            return []
        tree = cKDTree(cluster[:, :3])
        gaps = [tree.query(o[:, :3], distance_upper_bound=reach)[0].min() if len(o) else np.inf for o in others]
        return [k for k in np.argsort(gaps, kind="stable") if gaps[k] <= reach]

    def joined(self, full_a, full_b, label) -> Optional[Part]:
        """The two full clusters as one Part if together they are confidently `label` (not novel), else None."""
        parts = self._labelled([np.arange(len(full_a) + len(full_b))], np.concatenate([full_a, full_b]))
        return parts[0] if parts and parts[0].label == label else None

    # --- candidates: lists of row-index arrays into the full cluster ---

    @staticmethod
    def _above_skirt(full_cluster, plane, skirt_m):
        if plane is None or skirt_m <= 0:
            return np.arange(len(full_cluster))
        up = plane if plane[2] >= 0 else -plane
        height = full_cluster[:, :3].astype(np.float64) @ up[:3] + up[3]
        return np.flatnonzero(height > skirt_m)

    def _candidates(self, full_cluster, rows, cfg, cuts):
        points = full_cluster[rows]
        if len(points) < 2 * self.config.clustering.min_cluster_size:
            return
        for tolerance in (t for t in (cfg.fine_tolerance_m, cfg.finer_tolerance_m) if t > 0):
            fine, _, voxel_of_point = downsample(points, tolerance / 2, lambda counts: 1)
            label = np.full(len(fine), -1)
            for k, idx in enumerate(euclidean_clusters(fine, tolerance, 1, len(fine))):
                label[idx] = k
            components = _big_components(fine[:, :3], label, cfg.min_patch_voxels)
            if len(components) >= 2:
                yield "gap", _partition(rows, voxel_of_point, components)
        if cfg.convex_patches:
            fine, _, voxel_of_point = downsample(points, cfg.patch_leaf_m, lambda counts: 1)
            components = self._convex_patches(fine, cfg)
            if len(components) >= 2:
                yield "crease", _partition(rows, voxel_of_point, components)
        if cuts:
            for partition in colour_cuts(points, rows, cfg.cut_directions):
                yield "colour", partition

    def _convex_patches(self, fine, cfg):
        """Components of the fine voxels' neighbour graph once the voxels on concave creases are taken out (module
        docstring, 2.); the crease voxels then join the nearest patch."""
        xyz = fine[:, :3].astype(np.float64)
        normals = estimate_normals(fine, cfg.patch_normal_radius_m,
                                   viewpoint=self.classifier.features_.viewpoint).astype(np.float64)
        crease = concavity(xyz, normals, cfg.patch_radius_m) >= cfg.crease_threshold
        pairs = cKDTree(xyz).query_pairs(2 * cfg.patch_leaf_m, output_type="ndarray")
        keep = ~crease[pairs[:, 0]] & ~crease[pairs[:, 1]]
        n = len(xyz)
        graph = coo_matrix((np.ones(int(keep.sum()), dtype=np.int8), (pairs[keep, 0], pairs[keep, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        label[crease] = -1
        return _big_components(xyz, label, cfg.min_patch_voxels)

    # --- verification ---

    def _labelled(self, partition, full_cluster) -> List[Part]:
        minimum = self.config.clustering.min_cluster_size
        kept = []
        for part_rows in partition:
            cloud, _, _ = downsample(full_cluster[part_rows], self.config.voxel_grid.leaf_size_m,
                                     self.pipeline.voxel_minimum)
            if len(cloud) >= minimum:
                kept.append((cloud, np.sort(part_rows)))
        if not kept:
            return []
        features = extract_features_of_clusters([c for c, _ in kept], self.classifier.features_)
        labels, confidence = self.classifier.predict_with_confidence(features, self.min_confidence, reject_novel=True)
        larger = self.classifier.larger_than_trained(features, labels, self.config.splitting.larger_margin_m)
        return [Part(str(label), float(conf), cloud, part_rows, bool(big))
                for label, conf, big, (cloud, part_rows) in zip(labels, confidence, larger, kept)]


def concavity(xyz, normals, radius_m):
    """(N,) how far a point's neighbours (within radius_m) lie in front of its tangent plane, on average, in units
    of radius_m: about 0 on a flat face (noise either way), > 0 on a concave crease (the other face rises in front of
    it), < 0 on a convex edge. A point without a normal gets 0 (it cannot tell)."""
    normals = np.nan_to_num(normals)
    pairs = cKDTree(xyz).query_pairs(radius_m, output_type="ndarray")
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    height = np.einsum("ij,ij->i", normals[i], xyz[j] - xyz[i])
    total = np.bincount(i, weights=height, minlength=len(xyz))
    count = np.bincount(i, minlength=len(xyz))
    return total / np.maximum(count, 1) / radius_m


def _big_components(xyz, label, min_size):
    """The components (label >= 0) of at least min_size points, as index arrays, each other point joined to the
    nearest of them (crease voxels, specks of noise, an edge whose normals are unreliable); [] if fewer than two."""
    sizes = np.bincount(label[label >= 0]) if (label >= 0).any() else np.zeros(0, dtype=np.int64)
    big = np.flatnonzero(sizes >= min_size)
    if len(big) < 2:
        return []
    label = label.copy()
    in_big = np.isin(label, big)
    if (~in_big).any():
        label[~in_big] = label[in_big][cKDTree(xyz[in_big]).query(xyz[~in_big])[1]]
    return [np.flatnonzero(label == k) for k in big]


def colour_cuts(points, rows, directions, positions=7, bins=(8, 4)):
    """Straight cuts across the footprint, one per direction (from the principal axis), each at the position of
    those tried where the colours on the two sides differ most (L1 distance of hue x saturation histograms);
    strongest first. For objects that touch without a crease: two boxes side by side, fronts in one plane."""
    if directions <= 0 or len(points) < 20:
        return
    xy = points[:, :2].astype(np.float64)
    centred = xy - xy.mean(axis=0)
    _, axes = np.linalg.eigh(centred.T @ centred)
    major = np.arctan2(axes[1, 1], axes[0, 1])
    hsv = rgb_to_hsv(unpack_rgb(np.ascontiguousarray(points[:, 3], dtype=np.float32)))
    colour = (np.minimum((hsv[:, 0] * bins[0]).astype(np.int64), bins[0] - 1) * bins[1]
              + np.minimum((hsv[:, 1] * bins[1]).astype(np.int64), bins[1] - 1))
    colour = np.where(np.isfinite(points[:, 3]), colour, -1)
    best = []
    for k in range(directions):
        angle = major + np.pi * k / directions
        along = centred @ np.array([np.cos(angle), np.sin(angle)])
        for at in np.percentile(along, np.linspace(15, 85, positions)):
            left = along < at
            score = _histogram_distance(colour[left], colour[~left], bins[0] * bins[1])
            if not best or len(best) <= k:
                best.append((score, left))
            elif score > best[k][0]:
                best[k] = (score, left)
    for _, left in sorted(best, key=lambda b: -b[0]):
        yield [rows[left], rows[~left]]


def _histogram_distance(a, b, n):
    a, b = a[a >= 0], b[b >= 0]
    if not len(a) or not len(b):
        return 0.0
    return float(np.abs(np.bincount(a, minlength=n) / len(a) - np.bincount(b, minlength=n) / len(b)).sum())


def _partition(rows, voxel_of_point, components):
    """Row indices of the full cluster per component of its fine voxels."""
    component_of_voxel = np.full(int(voxel_of_point.max()) + 1, -1)
    for k, idx in enumerate(components):
        component_of_voxel[idx] = k
    labels = component_of_voxel[voxel_of_point]
    return [rows[labels == k] for k in range(len(components))]


__all__ = ["ClusterSplitter", "Part", "concavity", "colour_cuts"]
