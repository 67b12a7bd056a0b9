"""pr2_perception.evaluation.recognition: which objects count as visible (the benchmarks' denominator)."""
from types import SimpleNamespace

import numpy as np

from pr2_perception.evaluation.recognition import visible_objects


def _frame(points_per_voxel, n_voxels, body_id=5):
    """An object of n_voxels 1 cm voxels in a row, points_per_voxel points in each, and a dense table patch."""
    rng = np.random.default_rng(0)
    cells = np.repeat(np.arange(n_voxels), points_per_voxel)
    obj = np.column_stack([0.005 + 0.01 * cells + rng.uniform(-0.004, 0.004, len(cells)),
                           np.full(len(cells), 0.205), np.full(len(cells), 0.805)])
    table = np.column_stack([0.005 + 0.01 * np.repeat(np.arange(50), 8), np.full(400, 0.505), np.full(400, 0.605)])
    points = np.vstack([obj, table]).astype(np.float32)
    body = np.concatenate([np.full(len(obj), body_id), np.full(len(table), 1)])
    return SimpleNamespace(points=points, body=body), {body_id: "glue", 1: "table"}


def test_only_voxels_the_grid_keeps_count_toward_min_voxels():
    minimum = lambda counts: 3                                  # noqa: E731  the pipeline's per-voxel minimum
    for per_voxel, n_voxels, seen in ((4, 10, True), (2, 20, False), (4, 7, False)):
        frame, names = _frame(per_voxel, n_voxels)
        kept = visible_objects(frame, names, ["glue"], min_visible_points=10, min_voxels=8, voxel_minimum=minimum)
        assert ("glue" in kept) == seen, (per_voxel, n_voxels)
    frame, names = _frame(2, 20)                                # occupancy alone: 20 voxels, visible
    assert "glue" in visible_objects(frame, names, ["glue"], min_visible_points=10, min_voxels=8)
    centroid, count = visible_objects(frame, names, ["glue"], min_visible_points=10)["glue"]
    assert count == 40 and abs(centroid[2] - 0.805) < 1e-6
    assert visible_objects(frame, names, ["glue"], min_visible_points=41) == {}
