"""evaluation.clusters.score_clusters: hand-made results with known truth (found, merged, split, purity)."""
import numpy as np

from pr2_perception.evaluation.clusters import score_clusters
from pr2_perception.perception.pipeline import PipelineResult

#            0  1  2  3  4  5  6  7  8   9  (input points)
LABELS = np.array([1, 1, 1, 2, 2, 2, 3, 3, 0, -1])


def _result(groups):
    """A PipelineResult whose clusters are the given input indices (full resolution = the same points)."""
    points = np.column_stack([np.arange(10, dtype=np.float32)] * 3 + [np.zeros(10, np.float32)])
    groups = [np.asarray(g) for g in groups]
    return PipelineResult(clusters=[points[g] for g in groups], cluster_sources=groups,
                          full_clusters=[points[g] for g in groups])


def test_each_object_once_is_perfect():
    score = score_clusters(_result([[0, 1, 2], [3, 4, 5], [6, 7]]), LABELS, 3)
    assert score.perfect and score.found_once == [1, 2, 3] and score.missing == [] and score.split == []
    assert [c.label for c in score.clusters] == [1, 2, 3] and score.min_purity == 1.0
    np.testing.assert_allclose(score.clusters[0].centroid, [1.0, 1.0, 1.0])  # mean of points 0, 1, 2


def test_merged_split_and_impure_clusters():
    # objects 1 and 2 merged (1 wins 3:2), object 3 split in two, a cluster of table + noise
    score = score_clusters(_result([[0, 1, 2, 3, 4], [6], [7], [8, 9]]), LABELS, 3)
    assert not score.perfect
    assert score.found_once == [1] and score.split == [3] and score.missing == [2]
    assert score.clusters[0].purity == 0.6 and score.clusters[0].label_counts == {1: 3, 2: 2}
    assert score.clusters[3].label in (0, -1) and score.min_purity == 0.5


def test_no_clusters():
    score = score_clusters(_result([]), LABELS, 3)
    assert score.missing == [1, 2, 3] and score.min_purity == 0.0 and not score.perfect
