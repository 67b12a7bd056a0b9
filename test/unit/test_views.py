"""perception/views.py: heading frames and merging what several headings saw."""
import math

import numpy as np
import pytest

from pr2_perception.perception.recognition import Recognition, RecognizedObject
from pr2_perception.perception.views import SeenObject, merge_views, seen_in_world, to_heading_frame, to_world_frame


def test_turned_left_what_was_on_the_left_is_ahead():
    left = np.array([[0.0, 0.8, 0.6, 7.0]], dtype=np.float32)     # 0.8 m to the robot's left, rgb column 7
    ahead = to_heading_frame(left, math.pi / 2)
    np.testing.assert_allclose(ahead[0, :3], [0.8, 0.0, 0.6], atol=1e-6)
    assert ahead[0, 3] == 7.0 and ahead.dtype == np.float32


@pytest.mark.parametrize("yaw", [-2.5, -math.pi / 2, 0.3, math.pi])
def test_world_and_heading_frames_round_trip(yaw):
    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (50, 4)).astype(np.float32)
    back = to_world_frame(to_heading_frame(points, yaw), yaw)
    np.testing.assert_allclose(back, points, atol=1e-6)
    assert not np.allclose(to_heading_frame(points, yaw)[:, :2], points[:, :2])


def _seen(label, confidence, centroid, yaw=0.0):
    return SeenObject(label, confidence, np.array([centroid]), tuple(centroid), yaw)


def test_an_object_seen_from_two_headings_is_kept_once_the_more_confident():
    left = [_seen("book", 0.7, (0.0, 0.7, 0.6)), _seen("glue", 0.9, (-0.2, 0.9, 0.85))]
    right = [_seen("soap", 0.9, (0.0, -0.7, 0.6)), _seen("book", 0.95, (0.01, 0.71, 0.6))]
    merged = merge_views([left, right])
    assert sorted(o.label for o in merged) == ["book", "glue", "soap"]
    assert next(o for o in merged if o.label == "book").confidence == 0.95


def test_near_objects_of_one_view_stay_apart():
    view = [_seen("soap", 0.9, (0.5, 0.0, 0.6)), _seen("soap2", 0.9, (0.52, 0.0, 0.6))]
    assert len(merge_views([view])) == 2
    assert len(merge_views([view, [_seen("soap", 0.5, (0.51, 0.0, 0.6))]])) == 2


def test_seen_in_world_turns_clusters_and_centroids_back():
    cluster = np.array([[0.8, 0.0, 0.6, 1.0], [0.9, 0.0, 0.6, 1.0]], dtype=np.float32)   # ahead, heading frame
    obj = RecognizedObject("book", 0.9, cluster, cluster, (0.85, 0.0, 0.6))
    (seen,) = seen_in_world(Recognition(objects=[obj]), math.pi / 2)
    np.testing.assert_allclose(seen.centroid, (0.0, 0.85, 0.6), atol=1e-6)
    np.testing.assert_allclose(seen.points[:, 1], [0.8, 0.9], atol=1e-6)
