"""manipulation.pick_session: the pick list one request at a time, from fresh detections."""
import pytest
from pick_helpers import DROPBOXES, PICK_LIST_2, det

from pr2_perception.manipulation.pick_session import PickSession

SCENE_2 = [det("biscuits", 0.57, -0.25), det("soap", 0.56, 0.0), det("book", 0.59, 0.28), det("soap2", 0.46, 0.23),
           det("glue", 0.63, 0.13)]


def test_requests_in_pick_list_order_from_what_is_seen():
    session = PickSession(2, PICK_LIST_2, DROPBOXES)
    order = []
    while not session.finished:
        req = session.next_request(SCENE_2)
        order.append((req.object_name, req.arm_name))
        session.record(req, True, "placed")
    assert order == [("biscuits", "right"), ("soap", "right"), ("book", "left"), ("soap2", "left"),
                     ("glue", "left")]
    assert session.summary() == {"placed": [i.name for i in PICK_LIST_2], "failed": [], "never_seen": []}
    assert [e["success"] for e in session.executed] == [True] * 5
    assert session.executed[0]["pick_pose"]["position"]["x"] == pytest.approx(0.57)
    assert session.executed[0]["test_scene_num"] == 2


def test_failed_items_are_retried_after_the_others_and_only_max_attempts_times():
    session = PickSession(2, PICK_LIST_2[:3], DROPBOXES, max_attempts=2)
    asked = []
    while not session.finished:
        req = session.next_request(SCENE_2)
        asked.append(req.object_name)
        session.record(req, req.object_name != "biscuits", "no path" if req.object_name == "biscuits" else "")
    assert asked == ["biscuits", "soap", "book", "biscuits"]
    assert session.summary()["failed"] == ["biscuits"] and session.items["biscuits"].attempts == 2


def test_an_item_not_seen_yet_is_tried_once_it_is():
    session = PickSession(2, PICK_LIST_2[:2], DROPBOXES)
    req = session.next_request([d for d in SCENE_2 if d.label != "biscuits"])   # hidden behind something
    assert req.object_name == "soap"
    session.record(req, True, "placed")
    assert session.next_request([d for d in SCENE_2 if d.label not in ("biscuits", "soap")]) is None
    req = session.next_request(SCENE_2)
    assert req.object_name == "biscuits"
    session.record(req, True, "placed")
    assert session.finished


def test_nothing_pending_seen_is_none():
    session = PickSession(2, PICK_LIST_2, DROPBOXES)
    assert session.next_request([]) is None and not session.finished
    assert session.summary()["never_seen"] == [i.name for i in PICK_LIST_2]
