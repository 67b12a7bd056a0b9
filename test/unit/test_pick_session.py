"""manipulation.pick_session: the pick list one request at a time, from fresh detections."""
import numpy as np
import pytest
from pick_helpers import DROPBOXES, PICK_LIST_2, box_cluster, det

from pr2_perception.manipulation.pick_list import PickItem
from pr2_perception.manipulation.pick_place import Detection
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


def standing(label, x, y, height_m):
    """A detection of an object height_m tall (to a few mm) standing on the table."""
    return det(label, x, y, z=0.61 + height_m / 2, spread=height_m / 2, n=400)


# scene 2's objects at the course's heights (../shared/reference.md)
SCENE_2_STANDING = [standing("biscuits", 0.57, -0.25, 0.157), standing("soap", 0.56, 0.0, 0.105),
                    standing("book", 0.59, 0.28, 0.204), standing("soap2", 0.46, 0.23, 0.102),
                    standing("glue", 0.63, 0.13, 0.129)]


def picked_order(session, detections, succeeds=lambda name: True):
    asked = []
    while not session.finished:
        req = session.next_request(detections)
        asked.append(req.object_name)
        session.record(req, succeeds(req.object_name), "")
    return asked


def test_tallest_first_picks_by_the_detections_heights_and_ties_go_in_pick_list_order():
    # soap (0.105 m) and soap2 (0.102 m) are one height step apart at most: pick-list order between them
    assert picked_order(PickSession(2, PICK_LIST_2, DROPBOXES), SCENE_2_STANDING) == [
        "book", "biscuits", "glue", "soap", "soap2"]
    reversed_list = PickSession(2, PICK_LIST_2[::-1], DROPBOXES)
    assert picked_order(reversed_list, SCENE_2_STANDING) == ["book", "biscuits", "glue", "soap2", "soap"]


def test_tallest_first_still_retries_failed_items_after_the_untried_ones():
    session = PickSession(2, PICK_LIST_2, DROPBOXES, max_attempts=2)
    assert picked_order(session, SCENE_2_STANDING, succeeds=lambda name: name != "book") == [
        "book", "biscuits", "glue", "soap", "soap2", "book"]


def test_pick_list_order_ignores_heights():
    session = PickSession(2, PICK_LIST_2, DROPBOXES, order="pick_list")
    assert picked_order(session, SCENE_2_STANDING) == [i.name for i in PICK_LIST_2]


def test_a_height_is_taken_from_finite_points_only():
    book = standing("book", 0.59, 0.28, 0.204)
    book.points[:5, 2] = np.nan                     # a cluster with NaN rows is ranked on the others
    glue = standing("glue", 0.63, 0.13, 0.129)
    session = PickSession(2, [PickItem("glue", "red"), PickItem("book", "red")], DROPBOXES)
    assert session.next_request([glue, book]).object_name == "book"


def test_an_unknown_order_is_refused():
    with pytest.raises(ValueError, match="order must be one of"):
        PickSession(2, PICK_LIST_2, DROPBOXES, order="shortest_first")


def test_tallest_first_goes_by_an_objects_own_height_not_by_how_high_it_stands():
    shelf = standing("soap", 0.56, 0.0, 0.105)
    shelf.points[:, 2] += 0.3                        # on a shelf 0.3 m above the table: still the shorter one
    session = PickSession(2, PICK_LIST_2[:2], DROPBOXES)
    assert session.next_request([standing("biscuits", 0.57, -0.25, 0.157), shelf]).object_name == "biscuits"


def boxed(label, size, centre):
    return Detection(label, box_cluster(size, 0.0, centre=centre), 0.9)


def test_tallest_first_leaves_an_item_whose_grasps_both_sweep_a_neighbour_until_they_are_gone():
    """Sticky notes with a box 1 cm beyond two of its sides: both grasps would push one (layouts_bench layout 25),
    so a neighbour with a clear grasp goes first though all are as tall and sticky is first in the list; once that
    one is gone, sticky's grasp across it is clear."""
    scene = [boxed("sticky_notes", (0.06, 0.06, 0.10), (0.5, 0.0)), boxed("soap2", (0.05, 0.05, 0.10), (0.565, 0.0)),
             boxed("eraser", (0.05, 0.05, 0.10), (0.5, 0.065))]
    items = [PickItem("sticky_notes", "red"), PickItem("soap2", "red"), PickItem("eraser", "red")]
    session = PickSession(1, items, DROPBOXES)
    asked = []
    while not session.finished:
        req = session.next_request([d for d in scene if d.label not in asked])     # a picked one is gone
        asked.append(req.object_name)
        session.record(req, True, "")
    assert asked == ["soap2", "sticky_notes", "eraser"]
    assert picked_order(PickSession(1, items, DROPBOXES, order="pick_list"), scene) == [i.name for i in items]
    alone = PickSession(1, items[:1], DROPBOXES)                      # crowded but nothing else pending: still asked
    assert alone.next_request(scene).object_name == "sticky_notes"


def test_detections_without_points_are_ranked_without_them():
    """A cluster with no points or only two columns (not what the pipeline makes; a user's own detections) has no
    height and hems nothing in: the request still comes."""
    glue = standing("glue", 0.63, 0.13, 0.129)
    odd = [Detection("book", np.zeros((0, 4), np.float32), 0.9), Detection("soap", np.ones((20, 2)), 0.9)]
    session = PickSession(2, [PickItem("book", "red"), PickItem("glue", "red"), PickItem("soap", "green")],
                          DROPBOXES)
    assert session.next_request([*odd, glue]).object_name == "glue"
