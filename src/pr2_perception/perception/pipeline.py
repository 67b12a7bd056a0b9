"""The tabletop perception pipeline: filters -> RANSAC table plane -> Euclidean clusters (the seed's pcl_callback
without ROS).

Every stage keeps track of which input point each surviving point came from (``source``: one representative per
point), so colour stays exact and tests can score clusters against ground truth, and of which input points each
surviving point stands for (``owner``: the voxel grid merges many into one), so a cluster can be expanded back to
full resolution: its centroid is then the mean of every sensor point on the object, not of voxel centres. Bad input
never raises out of run(): the result says why it is empty or partial (``result.reason``).
"""
import logging
import time
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from .backends import get_backend
from .cloud import PointColumns, centroid_xyz, segment_covariances
from .clustering import euclidean_clusters, neighbour_pairs, pairs_within
from .config import PipelineConfig
from .voxels import downsample

# stage name in result.stages/timings for each filter (the seed's topic names without "pcl_")
STAGE_NAMES = {"outlier_removal": "noise_filtered", "voxel_grid": "downsampled", "passthrough": "passthrough"}
_EMPTY = np.empty((0, 4), dtype=np.float32)
AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class PipelineResult:
    clusters: List[np.ndarray] = field(default_factory=list)        # (M_i,4) float32 per object, largest first
    cluster_sources: List[np.ndarray] = field(default_factory=list)  # per cluster: index into the input of each point
    table: np.ndarray = field(default_factory=lambda: _EMPTY)
    objects: np.ndarray = field(default_factory=lambda: _EMPTY)
    cluster_members: List[np.ndarray] = field(default_factory=list)  # per cluster: every input point it stands for
    full_clusters: List[np.ndarray] = field(default_factory=list)    # per cluster: those input points (M'_i,4)
    stage_sources: Dict[str, np.ndarray] = field(default_factory=dict)  # stage -> source index of each point
    plane: Optional[np.ndarray] = None                               # (a, b, c, d), unit normal, or None
    planes: List[np.ndarray] = field(default_factory=list)           # every plane removed, biggest first
    cluster_planes: List[Optional[np.ndarray]] = field(default_factory=list)  # per cluster: the plane it stands on
    stages: Dict[str, np.ndarray] = field(default_factory=dict)
    timings: Dict[str, float] = field(default_factory=dict)
    reason: Optional[str] = None                                     # why the result is empty or partial
    dropped: List[tuple] = field(default_factory=list)               # (why, size) of clusters that are no objects
    # with run(pairs_within_m=r): (P,2) pairs of points of one cluster at most r apart, each once, indexing the
    # clusters concatenated (extract_features_of_clusters' `pairs`: the normals need no search of their own)
    cluster_pairs: Optional[np.ndarray] = None

    @property
    def ok(self):
        return self.reason is None

    def centroids(self):
        """(K,3) float64 centroid of each cluster over its full-resolution points (the pick position)."""
        return np.array([centroid_xyz(c) for c in self.full_clusters]).reshape(-1, 3)


def _follow(owner, new_of_current):
    """The new owner (input point -> current point, -1 dropped) after a stage mapped current point i to new point
    new_of_current[i] (-1: dropped). owner None is the identity (nothing merged or dropped yet)."""
    if owner is None:
        return new_of_current
    alive = owner >= 0
    owner[alive] = new_of_current[owner[alive]]
    return owner


def _renumber(keep):
    """Mask -> new index of each kept point, -1 for the dropped ones."""
    new = np.full(len(keep), -1, dtype=np.int64)
    new[keep] = np.arange(int(np.count_nonzero(keep)))
    return new


class _Stop(Exception):
    """Internal: the cloud cannot go further; the message becomes result.reason."""


class PerceptionPipeline:
    """Runs the configured stages with one backend. Thread-compatible: run() keeps no state between calls."""

    def __init__(self, config: Optional[PipelineConfig] = None, backend=None, logger=None):
        self.config = config or PipelineConfig()
        self.backend = get_backend(backend or self.config.backend)
        self.log = logger or logging.getLogger(__name__)

    def run(self, points, pairs_within_m=0.0) -> PipelineResult:
        """points: (N,4) [x, y, z, rgb] or (N,3) array, or PointColumns (views of a message: see cloud.py).
        pairs_within_m > 0: also result.cluster_pairs at that radius (the features' normal radius), from the
        clustering's own neighbour search."""
        result = PipelineResult()
        started = time.perf_counter()
        stage = "input"
        try:
            columns = self._columns(points)
            order = list(self.config.filter_order)
            tick = time.perf_counter()
            crop = self.config.passthrough if order[:1] == ["passthrough"] else ()
            source = self._crop(columns, crop)  # the crop first, on the columns: only what it keeps is copied
            if not len(source) and not (crop and columns.finite().any()):
                raise _Stop("empty cloud (no finite points)")
            cloud = columns.rows(source)       # source: input index of each kept point (stages replace, never mutate)
            # owner: which current point each kept input point is represented by; full resolution = `cloud` here
            owner, full, full_source = None, cloud, source
            if order[:1] == ["passthrough"]:
                self._record(result, "passthrough", cloud, source, tick)
                order = order[1:]
            for stage in order:
                tick = time.perf_counter()
                cloud, source, new_of_current = getattr(self, "_" + stage)(cloud, source)
                if new_of_current is not None:
                    owner = _follow(owner, new_of_current)
                self._record(result, stage, cloud, source, tick)
            stage = "plane"
            self._segment(cloud, source, (owner, full, full_source), result, float(pairs_within_m or 0))
        except _Stop as stop:
            result.reason = str(stop)
        except Exception as exc:  # a backend failure must not take the caller (a ROS node) down
            result.reason = f"{stage} failed: {type(exc).__name__}: {exc}"
            self.log.warning("perception pipeline: %s", result.reason)
        result.timings["total"] = time.perf_counter() - started
        return result

    @staticmethod
    def _record(result, stage, cloud, source, tick):
        name = STAGE_NAMES[stage]
        result.timings[name] = time.perf_counter() - tick
        result.stages[name] = cloud
        result.stage_sources[name] = source
        if len(cloud) == 0:
            raise _Stop(f"no points left after {stage}")

    def _columns(self, points):
        if not isinstance(points, PointColumns):
            try:
                points = np.asarray(points, dtype=np.float32)
            except (TypeError, ValueError) as exc:
                raise _Stop(f"input is not a numeric array: {exc}") from None
            if points.ndim != 2 or points.shape[1] not in (3, 4):
                raise _Stop(f"input must be (N,3) or (N,4) [x, y, z, rgb], got shape {points.shape}")
            points = PointColumns.of_array(points)  # (N,3): no colour channel, colour unknown
        if len(points) > self.config.max_input_points:
            raise _Stop(f"cloud of {len(points)} points exceeds max_input_points ({self.config.max_input_points})")
        return points

    @staticmethod
    def _crop(columns, limits):
        """Indices of the finite points within every limit. Each limit is tested only on the points the previous
        ones kept, and NaN fails every comparison, so finiteness is checked only on what is left, and only
        on the axes no finite limit tested."""
        index = None
        for limit in limits:
            values = columns.axis(limit.axis)
            # the first limit sees every point of a strided view: a contiguous copy and two comparisons on it
            # take 0.3 ms at 320k points, the comparisons on the view 0.5 (measured); later limits see gathers
            values = np.ascontiguousarray(values) if index is None else values[index]
            inside = (values >= limit.min_m) & (values <= limit.max_m)
            index = np.flatnonzero(inside) if index is None else index[inside]
        if index is None:
            return np.flatnonzero(columns.finite())
        bounded = {limit.axis for limit in limits if np.isfinite(limit.min_m) and np.isfinite(limit.max_m)}
        unchecked = [axis for axis in "xyz" if axis not in bounded]
        finite = np.ones(len(index), dtype=bool)
        for axis in unchecked:
            finite &= np.isfinite(columns.axis(axis)[index])
        return index if finite.all() else index[finite]

    # --- filter stages: (cloud (n,4) float32, source (n,) int64) -> (cloud, source, new index of each old point
    #     or None when nothing changed) ---

    def _passthrough(self, cloud, source):
        keep = np.zeros(len(cloud), dtype=bool)
        keep[self._crop(PointColumns.of_array(cloud), self.config.passthrough)] = True
        return cloud[keep], source[keep], _renumber(keep)

    def _voxel_grid(self, cloud, source):
        cfg = self.config.voxel_grid
        if not cfg.enabled:
            return cloud, source, None
        out, member, new_of_point = downsample(cloud, cfg.leaf_size_m, self.voxel_minimum)
        return out, source[member], new_of_point

    def voxel_minimum(self, counts):
        """The per-voxel point minimum for a cloud whose occupied voxels hold `counts` points (see
        VoxelGridConfig.density_adaptive)."""
        cfg = self.config.voxel_grid
        if not cfg.density_adaptive or cfg.min_points_per_voxel <= 2:
            return cfg.min_points_per_voxel
        voxels_of_count = np.bincount(counts)
        voxels_of_count[:2] = 0   # lone points are the noise: their count says nothing of the density
        if not voxels_of_count.any():
            return cfg.min_points_per_voxel
        return min(cfg.min_points_per_voxel, max(2, int(_median_of_histogram(voxels_of_count)) // 2))

    def _outlier_removal(self, cloud, source):
        cfg = self.config.outlier_removal
        if not cfg.enabled:
            return cloud, source, None
        keep = self.backend.statistical_outlier_mask(cloud, cfg.mean_k, cfg.std_dev_mul_thresh)
        return cloud[keep], source[keep], _renumber(keep)

    def _segment(self, cloud, source, trace, result, pairs_within_m):
        owner, full, full_source = trace
        if owner is None:
            owner = np.arange(len(full), dtype=np.int64)
        tick = time.perf_counter()
        plane_cfg = self.config.plane
        plane, inliers = self._fit_plane(cloud)
        is_table = np.zeros(len(cloud), dtype=bool)
        if plane is not None and len(inliers) >= plane_cfg.min_inliers:
            is_table[inliers] = True
            result.plane = plane
            result.planes.append(plane)
            self._more_planes(cloud, is_table, result)
        else:
            result.reason = (f"no table plane found ({len(inliers)} inliers, "
                             f"plane.min_inliers is {plane_cfg.min_inliers}); clustering all points")
        result.table, result.objects = cloud[is_table], cloud[~is_table]
        objects_source = source[~is_table]
        result.stages["table"], result.stages["objects"] = result.table, result.objects
        result.stage_sources["table"], result.stage_sources["objects"] = source[is_table], objects_source
        result.timings["plane"] = time.perf_counter() - tick

        tick = time.perf_counter()
        cfg = self.config.clustering
        xyz = result.objects[:, :3].astype(np.float64)
        pairs = neighbour_pairs(xyz, max(cfg.cluster_tolerance_m, pairs_within_m))
        close = pairs if pairs_within_m <= cfg.cluster_tolerance_m else pairs_within(xyz, pairs,
                                                                                      cfg.cluster_tolerance_m)
        clusters = euclidean_clusters(
            result.objects, cfg.cluster_tolerance_m, cfg.min_cluster_size, cfg.max_cluster_size, close)
        supports = [self._support(result.objects[idx], result.planes) for idx in clusters]
        clusters, supports, result.dropped = self._objects_only(result.objects, clusters, supports)
        result.cluster_planes = supports
        result.clusters = [result.objects[idx] for idx in clusters]
        result.cluster_sources = [objects_source[idx] for idx in clusters]
        if pairs_within_m > 0:
            near = pairs if pairs_within_m >= cfg.cluster_tolerance_m else pairs_within(xyz, pairs, pairs_within_m)
            result.cluster_pairs = _pairs_of_clusters(near, clusters, len(xyz))
        result.stages["cluster"] = np.vstack(result.clusters) if clusters else _EMPTY
        result.stage_sources["cluster"] = (np.concatenate(result.cluster_sources) if clusters
                                           else np.empty(0, dtype=np.int64))

        members = _expand_clusters(clusters, np.flatnonzero(~is_table), len(cloud), owner)
        result.cluster_members = [full_source[m] for m in members]
        result.full_clusters = [np.take(full, m, axis=0) for m in members]   # 5x faster than full[m] (measured)
        result.timings["clustering"] = time.perf_counter() - tick

    def _fit_plane(self, cloud):
        """(plane, inlier indices): the backend's RANSAC on at most plane.max_ransac_points of the cloud, evenly
        spaced in it, then, as PCL finishes its own RANSAC (optimize_coefficients), the plane refitted by least
        squares to every point within the threshold and the inliers selected again with it. The RANSAC's cost is
        iterations x points (scene 3's 8k voxels: python-pcl 2.0 ms, Open3D 4.4; a quarter of them 0.5 and 1.2),
        and the refit makes the plane the table's, whichever sample found it."""
        cfg = self.config.plane
        step = -(-len(cloud) // cfg.max_ransac_points) if cfg.max_ransac_points else 1
        plane, inliers = self.backend.segment_plane(cloud[::step], cfg.distance_threshold_m, cfg.max_iterations)
        if step == 1 or plane is None:
            return plane, inliers
        xyz = cloud[:, :3].astype(np.float64)
        near = xyz[np.abs(xyz @ plane[:3] + plane[3]) < cfg.distance_threshold_m]
        if len(near) < 3:
            return None, np.empty(0, dtype=np.int64)
        centre = centroid_xyz(near)
        spread = near - centre
        normal = np.linalg.eigh(spread.T @ spread)[1][:, 0]     # np.cov's eigenvectors, without its overhead
        normal = normal if normal @ plane[:3] >= 0 else -normal
        plane = np.append(normal, -normal @ centre)
        return plane, np.flatnonzero(np.abs(xyz @ plane[:3] + plane[3]) < cfg.distance_threshold_m)

    def _more_planes(self, cloud, is_table, result):
        """Planes after the first (PlaneConfig.max_planes), each fitted on the points no plane has taken yet."""
        cfg = self.config.plane
        while len(result.planes) < cfg.max_planes:
            rest = np.flatnonzero(~is_table)
            if len(rest) < cfg.extra_min_inliers:
                return
            plane, inliers = self._fit_plane(cloud[rest])
            if plane is None or len(inliers) < cfg.extra_min_inliers:
                return
            is_table[rest[inliers]] = True
            result.planes.append(plane)

    @staticmethod
    def _support(cluster, planes):
        """The plane a cluster stands on: of the horizontal planes (normal within 15 deg of z) below its bottom
        (2 cm tolerance), the nearest; the first plane when none is (one plane: always the table)."""
        if len(planes) <= 1:
            return planes[0] if planes else None
        xyz = cluster[:, :3].astype(np.float64)
        best, gap = planes[0], np.inf
        for plane in planes:
            up = plane if plane[2] >= 0 else -plane
            if up[2] < np.cos(np.radians(15)):
                continue
            bottom = percentile(xyz @ up[:3] + up[3], 2)
            if -0.02 <= bottom < gap:
                best, gap = plane, bottom
        return best

    def _objects_only(self, objects, clusters, supports):
        """(the clusters that can be objects, their supporting planes, [(why a cluster was dropped, its size)]),
        see ObjectFilterConfig. The clusters are gathered once, their spreads and extents computed together
        (cloud.segment_covariances, reduceat): a gather, mean and product per cluster had cost 0.46 ms a frame,
        this 0.41 (Debian 12, measured)."""
        cfg = self.config.object_filter
        if not cfg.enabled or not clusters:
            return clusters, supports, []
        sizes = np.array([len(idx) for idx in clusters], dtype=np.int64)
        xyz = np.take(objects, np.concatenate(clusters), axis=0)[:, :3].astype(np.float64)  # gathered once
        _, covariances, starts, _ = segment_covariances(xyz, sizes)
        whys = [None] * len(clusters)
        for k, plane in enumerate(supports):
            if plane is None:
                continue
            up = plane if plane[2] >= 0 else -plane                   # heights above the table, not below it
            top = percentile(xyz[starts[k]:starts[k] + sizes[k]] @ up[:3] + up[3], 98)
            if top < cfg.min_height_m:
                whys[k] = f"too flat: its top is {top * 1000:.0f} mm above the table plane"
        if cfg.min_thickness_m > 0:
            # the spread along the second principal axis: ~0 for points on a line
            thickness = np.sqrt(np.maximum(np.linalg.eigvalsh(covariances)[:, 1], 0.0))
            thickness[sizes < 3] = 0.0
            for k in np.flatnonzero(thickness < cfg.min_thickness_m):
                whys[k] = whys[k] or f"a line: {thickness[k] * 1000:.1f} mm thick"
        lows, highs = np.minimum.reduceat(xyz, starts, axis=0), np.maximum.reduceat(xyz, starts, axis=0)
        for limit in (limit for limit in self.config.passthrough if limit.axis != "z"):
            axis = AXES[limit.axis]
            cut = lows[:, axis] <= limit.min_m + cfg.clip_margin_m
            cut |= highs[:, axis] >= limit.max_m - cfg.clip_margin_m
            for k in np.flatnonzero(cut):
                whys[k] = whys[k] or f"cut by the crop's {limit.axis} limits"
        kept = [idx for idx, why in zip(clusters, whys) if why is None]
        kept_supports = [plane for plane, why in zip(supports, whys) if why is None]
        return kept, kept_supports, [(why, len(idx)) for idx, why in zip(clusters, whys) if why is not None]


def percentile(values, q):
    """np.percentile(values, q) of a 1-D array for one q (its default linear interpolation, equal to the last few
    bits) without its Python overhead: 0.1 ms a call against 10 us, and the pipeline calls it per cluster."""
    n = len(values)
    if n == 0:
        raise ValueError("percentile of an empty array")
    position = (q / 100) * (n - 1)
    below = int(np.floor(position))
    above = min(below + 1, n - 1)
    ordered = np.partition(values, (below, above))
    a, b = float(ordered[below]), float(ordered[above])
    return a + (b - a) * (position - below)


def _median_of_histogram(histogram):
    """The median (np.median's) of the values v repeated histogram[v] times: a voxel grid's counts are small
    integers, and their bincount costs a seventh of the partition percentile() needs (20k counts: 0.19 ms against
    0.03, measured)."""
    n = int(histogram.sum())
    position = 0.5 * (n - 1)
    below = int(np.floor(position))
    lower, upper = np.searchsorted(np.cumsum(histogram), [below, min(below + 1, n - 1)], side="right")
    return lower + (upper - lower) * (position - below)


def _pairs_of_clusters(pairs, clusters, n_objects):
    """Pairs of objects-cloud points -> those of two points of one cluster, renumbered to index the clusters
    concatenated in order."""
    position = np.full(n_objects, -1, dtype=np.int64)
    cluster_of = np.full(n_objects, -1, dtype=np.int64)
    start = 0
    for k, idx in enumerate(clusters):
        position[idx] = np.arange(start, start + len(idx))
        cluster_of[idx] = k
        start += len(idx)
    first, second = pairs[:, 0], pairs[:, 1]    # 1-D gathers index (numpy 2.2's 1-D take() is 3x slower)
    a, b = position[first], position[second]
    same = (a >= 0) & (cluster_of[first] == cluster_of[second])
    return np.column_stack([a[same], b[same]])


def _expand_clusters(clusters, object_rows, n_current, owner):
    """Full resolution: for each cluster (indices into the objects cloud), the finite input points that its
    points stand for (through the voxel grid's merges), as indices into the finite cloud."""
    if not clusters:
        return []
    # int8 cluster numbers where they fit: the gather over every input point is the cost (0.16 ms less a frame)
    cluster_of_point = np.full(n_current + 1, -1, dtype=np.int8 if len(clusters) < 128 else np.int64)
    for k, idx in enumerate(clusters):
        cluster_of_point[object_rows[idx]] = k
    cluster_of_input = cluster_of_point[owner]    # owner -1 (dropped) indexes the last entry, -1
    rows = np.flatnonzero(cluster_of_input >= 0)
    of_row = cluster_of_input[rows]
    # a comparison per cluster over the members only is cheaper than sorting them by cluster
    return [rows[of_row == k] for k in range(len(clusters))]
