"""manipulation.stabilizer: when a scene's recognition is settled enough to write its YAML."""
import logging

import numpy as np
import pytest

from pick_helpers import det
from pr2_perception.manipulation.pick_place import Detection
from pr2_perception.manipulation.stabilizer import ResultStabilizer


def frame(jitter=0.0, seed=0, swap=False):
    """Scene-1 detections; jitter moves each cluster by up to `jitter` metres."""
    rng = np.random.default_rng(seed)
    spots = [("biscuits", 0.54, -0.24), ("soap", 0.56, 0.0), ("soap2", 0.46, 0.22)]
    if swap:  # the two soaps' labels swapped: same labels, different assignment
        spots = [spots[0], ("soap", 0.46, 0.22), ("soap2", 0.56, 0.0)]
    return [det(label, x + rng.uniform(-jitter, jitter), y + rng.uniform(-jitter, jitter)) for label, x, y in spots]


def test_stabiliser_fires_once_after_n_identical_frames():
    s = ResultStabilizer(frames_required=3)
    assert [s.update(frame()) for _ in range(6)] == [False, False, True, False, False, False]
    assert s.is_stable and s.result.frames == 3
    assert sorted(d.label for d in s.result.detections) == ["biscuits", "soap", "soap2"]


def test_stabiliser_tolerates_centroid_jitter():
    s = ResultStabilizer(frames_required=4)
    assert [s.update(frame(jitter=0.004, seed=k)) for k in range(4)] == [False, False, False, True]


def test_stabiliser_restarts_counting_when_a_label_changes(caplog):
    s = ResultStabilizer(frames_required=3)
    changed = frame()
    changed[1] = Detection("unknown", changed[1].points, 0.3)
    with caplog.at_level(logging.INFO, logger="pr2_perception.manipulation.stabilizer"):
        results = [s.update(f) for f in (frame(), frame(), changed, frame(), frame(), frame())]
    assert results == [False, False, False, False, False, True]
    assert any("counting again" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize("other", [
    lambda: frame(swap=True),                      # same labels, swapped between clusters
    lambda: frame()[:2],                           # a cluster lost
    lambda: frame() + [det("soap", 0.3, 0.3)],     # a duplicate appeared
    lambda: [det("biscuits", 0.64, -0.24)] + frame()[1:],  # a cluster jumped 10 cm
])
def test_stabiliser_counts_a_changed_result_as_a_new_streak(other):
    s = ResultStabilizer(frames_required=2)
    assert [s.update(f) for f in (frame(), other(), frame())] == [False, False, False]
    assert s.update(frame())


def test_stabiliser_never_locks_in_an_empty_result_and_resets():
    s = ResultStabilizer(frames_required=2)
    assert [s.update([]) for _ in range(3)] == [False, False, False]
    assert [s.update(f) for f in (frame(), [], frame(), frame())] == [False, False, False, True]
    assert not s.update(frame())
    s.reset()  # new scene
    assert not s.is_stable and s.result is None
    assert [s.update(frame()), s.update(frame())] == [False, True]


def test_stabiliser_of_one_frame_and_bad_arguments():
    assert ResultStabilizer(frames_required=1).update(frame())
    with pytest.raises(ValueError):
        ResultStabilizer(frames_required=0)
