"""manipulation.pick_place: pick list + dropboxes + hand-written detections -> requests and the output YAML."""
import logging
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from pr2_perception.manipulation.pick_list import Dropbox, PickItem, PickListError
from pick_helpers import DROPBOXES, PICK_LIST_2, det
from pr2_perception.manipulation.pick_place import (
    Detection, PickPlaceRequestData, centroid, make_yaml_dict, output_filename, plan_pick_place, send_to_yaml,
    write_output_yaml)

# --- centroid ---

def test_centroid_is_plain_python_floats_of_xyz_only():
    c = centroid(np.array([[0.0, 0.0, 0.5, 9.0], [1.0, -2.0, 1.5, 7.0]], dtype=np.float32))
    assert c == (0.5, -1.0, 1.0)
    assert all(type(v) is float for v in c)
    assert centroid([[1, 2, 3]]) == (1.0, 2.0, 3.0)


def test_centroid_skips_non_finite_points_and_refuses_empty_or_bad_shapes():
    assert centroid([[0, 0, 0, np.nan], [2, 2, 2, 1], [np.nan, 5, 5, 1]]) == (1.0, 1.0, 1.0)
    for bad in (np.empty((0, 4)), [[np.nan, 0, 0]], np.zeros(3), np.zeros((4, 2))):
        with pytest.raises(ValueError):
            centroid(bad)


# --- planning ---

def scene2_detections():
    """Scene 2 in an arbitrary detection order, with an unknown cluster and an object not on the list."""
    return [det("glue", 0.634, 0.132), det("unknown", 0.3, 0.0), det("soap2", 0.46, 0.225),
            det("book", 0.59, 0.28), det("eraser", 0.6, -0.4), det("soap", 0.56, 0.0),
            det("biscuits", 0.57, -0.246)]


def test_requests_follow_the_pick_list_order_with_arm_and_dropbox_by_group():
    plan = plan_pick_place(2, PICK_LIST_2, DROPBOXES, scene2_detections())
    assert [r.object_name for r in plan.requests] == ["biscuits", "soap", "book", "soap2", "glue"]
    assert [r.arm_name for r in plan.requests] == ["right", "right", "left", "left", "left"]
    for r in plan.requests:
        assert r.test_scene_num == 2
        assert r.place_position == ((0.0, 0.71, 0.605) if r.arm_name == "left" else (0.0, -0.71, 0.605))
    glue = plan.requests[-1]
    assert glue.pick_position == pytest.approx((0.634, 0.132, 0.7), abs=1e-6)
    assert all(type(v) is float for r in plan.requests for v in r.pick_position + r.place_position)
    assert plan.missing == []
    assert sorted(d.label for d in plan.ignored) == ["eraser", "unknown"]


def test_arm_mapping_can_be_overridden():
    plan = plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, [det("soap", 0.5, 0)],
                           arm_for_group={"red": "right", "green": "left"})
    assert plan.requests[0].arm_name == "left"
    assert plan.requests[0].place_position == (0.0, -0.71, 0.605)  # the dropbox still follows the group


def test_missing_items_are_skipped_and_logged(caplog):
    detections = [d for d in scene2_detections() if d.label not in ("book", "glue")]
    with caplog.at_level(logging.WARNING, logger="pr2_perception.manipulation.pick_place"):
        plan = plan_pick_place(2, PICK_LIST_2, DROPBOXES, detections)
    assert [r.object_name for r in plan.requests] == ["biscuits", "soap", "soap2"]
    assert plan.missing == [PickItem("book", "red"), PickItem("glue", "red")]
    logged = " ".join(r.getMessage() for r in caplog.records if r.levelno == logging.WARNING)
    assert "'book'" in logged and "'glue'" in logged and "not detected" in logged


def test_injected_logger_is_used(caplog):
    log = logging.getLogger("test.mover")
    with caplog.at_level(logging.INFO, logger="test.mover"):
        plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, [], logger=log)
    assert [r.name for r in caplog.records] == ["test.mover"]


@pytest.mark.parametrize("order", [(0, 1, 2), (2, 1, 0), (1, 0, 2)])
def test_duplicate_label_uses_the_more_confident_detection(order, caplog):
    dups = [det("soap", 0.56, 0.0, confidence=0.9), det("soap", 0.46, 0.225, confidence=0.6),
            det("soap", 0.3, -0.3, confidence=0.2)]
    with caplog.at_level(logging.WARNING, logger="pr2_perception.manipulation.pick_place"):
        plan = plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, [dups[i] for i in order])
    assert plan.requests[0].pick_position == pytest.approx((0.56, 0.0, 0.7), abs=1e-6)
    assert sorted(d.confidence for d in plan.ignored) == [0.2, 0.6]
    assert any("duplicate" in r.getMessage() for r in caplog.records)


def test_duplicate_tie_keeps_the_first_detection():
    first, second = det("soap", 0.56, 0.0, confidence=0.5), det("soap", 0.46, 0.2, confidence=0.5)
    plan = plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, [first, second])
    assert plan.requests[0].pick_position == pytest.approx((0.56, 0.0, 0.7), abs=1e-6)
    assert plan.ignored == [second]


def test_unknown_is_never_matched_even_if_the_pick_list_names_it():
    items = [PickItem("unknown", "red"), PickItem("soap", "green")]
    plan = plan_pick_place(1, items, DROPBOXES, [det("unknown", 0.5, 0.1, confidence=1.0)])
    assert plan.requests == []
    assert plan.missing == items
    assert [d.label for d in plan.ignored] == ["unknown"]
    # a custom unknown label works the same way
    plan = plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, [det("soap", 0.5, 0)], unknown_label="soap")
    assert plan.requests == [] and len(plan.ignored) == 1


def test_detection_without_points_is_ignored_and_a_usable_duplicate_takes_over():
    empty = Detection("soap", np.empty((0, 4), np.float32), 0.99)
    plan = plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, [empty])
    assert plan.requests == [] and plan.ignored == [empty] and len(plan.missing) == 1
    plan = plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, [empty, det("soap", 0.5, 0, confidence=0.4)])
    assert plan.requests[0].pick_position == pytest.approx((0.5, 0.0, 0.7), abs=1e-6)


@pytest.mark.parametrize("items, boxes, arms, expected", [
    ([PickItem("soap", "blue")], DROPBOXES, None, "'soap': group 'blue' has no dropbox"),
    ([PickItem("soap", "blue")], DROPBOXES + [Dropbox("back", "blue", (1.0, 0.0, 0.6))], None,
     "'soap': group 'blue' has no arm"),
    ([PickItem("soap", "red")], DROPBOXES + [Dropbox("extra", "red", (1.0, 0.0, 0.6))], None, "share group 'red'"),
])
def test_plan_refuses_inconsistent_configuration_whatever_was_detected(items, boxes, arms, expected):
    with pytest.raises(PickListError, match=expected):
        plan_pick_place(1, items, boxes, [], arm_for_group=arms)


@pytest.mark.parametrize("scene", [0, -1, 1.0, 2.9, "1", True, None])
def test_bad_scene_numbers_are_refused(scene):
    with pytest.raises(PickListError, match=r"test_scene_num = .*(whole number|>= 1)"):
        plan_pick_place(scene, PICK_LIST_2, DROPBOXES, [])


def test_numpy_scene_number_becomes_int():
    plan = plan_pick_place(np.int64(3), [PickItem("soap", "green")], DROPBOXES, [det("soap", 0.5, 0)])
    assert type(make_yaml_dict(plan.requests[0])["test_scene_num"]) is int


# --- YAML ---

EXPECTED_YAML = """\
object_list:
- test_scene_num: 1
  arm_name: right
  object_name: biscuits
  pick_pose:
    position: {x: 0.5, y: -0.25, z: 0.625}
    orientation: {x: 0, y: 0, z: 0, w: 0}
  place_pose:
    position: {x: 0, y: -0.71, z: 0.605}
    orientation: {x: 0, y: 0, z: 0, w: 0}
- test_scene_num: 1
  arm_name: left
  object_name: soap2
  pick_pose:
    position: {x: 0.25, y: 0.125, z: 0.75}
    orientation: {x: 0, y: 0, z: 0, w: 0}
  place_pose:
    position: {x: 0, y: 0.71, z: 0.605}
    orientation: {x: 0, y: 0, z: 0, w: 0}
"""


def key_paths(node, prefix=()):
    """Every mapping's keys in order, by path: equal only if the key order matches everywhere."""
    if isinstance(node, dict):
        yield prefix, list(node)
        for k, v in node.items():
            yield from key_paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from key_paths(v, prefix + (i,))


def small_scene1_plan():
    # Two points each, symmetric about binary-exact centroids, so the parsed floats compare exactly.
    biscuits = Detection("biscuits", np.array([[0.25, -0.5, 0.5, 0.0], [0.75, 0.0, 0.75, 0.0]]), 0.8)
    soap2 = Detection("soap2", np.array([[0.0, 0.0, 0.5], [0.5, 0.25, 1.0]]), 0.7)
    items = [PickItem("biscuits", "green"), PickItem("soap", "green"), PickItem("soap2", "red")]
    return plan_pick_place(1, items, DROPBOXES, [soap2, biscuits])


def test_yaml_matches_the_reference_format_and_round_trips(tmp_path):
    dicts = small_scene1_plan().yaml_dicts()
    path = send_to_yaml(output_filename(1, tmp_path), dicts)
    assert path == tmp_path / "output_1.yaml"
    written = yaml.safe_load(path.read_text())
    expected = yaml.safe_load(EXPECTED_YAML)
    assert written == {"object_list": dicts}
    assert written == expected
    assert list(key_paths(written)) == list(key_paths(expected))
    assert list(dicts[0]) == ["test_scene_num", "arm_name", "object_name", "pick_pose", "place_pose"]
    assert list(dicts[0]["pick_pose"]) == ["position", "orientation"]
    assert list(dicts[0]["pick_pose"]["orientation"]) == ["x", "y", "z", "w"]
    assert "!!" not in path.read_text()  # plain YAML: no python/numpy tags


def test_make_yaml_dict_gives_plain_types():
    request = PickPlaceRequestData(np.int32(2), "glue", "left", tuple(np.float32([0.6, 0.1, 0.7])), (0, 0.71, 0.605))
    d = make_yaml_dict(request)
    assert type(d["test_scene_num"]) is int
    for pose in ("pick_pose", "place_pose"):
        assert all(type(v) is float for v in d[pose]["position"].values())
    yaml.safe_dump(d)  # would raise on numpy scalars


def test_output_filename():
    assert output_filename(3) == Path("output_3.yaml")
    assert output_filename(2, "/tmp/out") == Path("/tmp/out/output_2.yaml")
    with pytest.raises(ValueError):
        output_filename("x")


def test_send_to_yaml_creates_the_parent_directory(tmp_path):
    path = tmp_path / "a" / "b" / "output_1.yaml"
    send_to_yaml(path, [])
    assert yaml.safe_load(path.read_text()) == {"object_list": []}
    assert os.stat(path).st_mode & 0o777 == 0o644


@pytest.mark.parametrize("failing", ["replace", "fsync", "write"])
def test_interrupted_write_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch, failing):
    path = tmp_path / "output_1.yaml"
    send_to_yaml(path, small_scene1_plan().yaml_dicts())
    good = path.read_text()

    def crash(*args, **kwargs):
        raise OSError("simulated crash")

    if failing == "write":
        real_fdopen = os.fdopen

        def fdopen(*args, **kwargs):
            f = real_fdopen(*args, **kwargs)
            f.write = crash
            return f
        monkeypatch.setattr(os, "fdopen", fdopen)
    else:
        monkeypatch.setattr(os, failing, crash)
    with pytest.raises(OSError, match="simulated crash"):
        send_to_yaml(path, [{"test_scene_num": 1}])
    monkeypatch.undo()
    assert path.read_text() == good
    assert sorted(p.name for p in tmp_path.iterdir()) == ["output_1.yaml"]


def test_unserialisable_data_leaves_nothing_behind(tmp_path):
    path = tmp_path / "output_1.yaml"
    with pytest.raises(yaml.YAMLError):
        send_to_yaml(path, [{"x": object()}])
    assert list(tmp_path.iterdir()) == []


def test_nan_confidence_loses_to_any_number():
    nan, real = det("soap", 0.3, 0.3, confidence=float("nan")), det("soap", 0.5, 0.0, confidence=0.1)
    for order in ([nan, real], [real, nan]):
        plan = plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, order)
        assert plan.requests[0].pick_position == pytest.approx((0.5, 0.0, 0.7), abs=1e-6)
        assert plan.ignored == [nan]


def test_an_output_file_is_only_replaced_by_the_same_scene(tmp_path):
    plan = plan_pick_place(1, [PickItem("soap", "green")], DROPBOXES, [det("soap", 0.5, 0.0)])
    path = write_output_yaml(1, tmp_path, plan.yaml_dicts())
    assert path == output_filename(1, tmp_path)
    write_output_yaml(1, tmp_path, plan.yaml_dicts())                      # the same scene again: replaced
    other = plan_pick_place(2, [PickItem("soap", "green")], DROPBOXES, [det("soap", 0.6, 0.0)])
    path.write_text(yaml.safe_dump({"object_list": other.yaml_dicts()}))   # scene 2's result in output_1.yaml
    before = path.read_text()
    with pytest.raises(PickListError, match="holds the result of scene 2: not replaced by scene 1"):
        write_output_yaml(1, tmp_path, plan.yaml_dicts())
    path.write_text("just notes\n")
    with pytest.raises(PickListError, match="not an output file"):
        write_output_yaml(1, tmp_path, plan.yaml_dicts())
    assert path.read_text() == "just notes\n" and before != path.read_text()
    with pytest.raises(PickListError, match="test_scene_num"):
        write_output_yaml(True, tmp_path, plan.yaml_dicts())
