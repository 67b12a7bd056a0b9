"""manipulation.placement: the dropbox as the collision map shows it, and where to release in it."""
import math

import numpy as np
import pytest

from pr2_perception.manipulation.placement import (RIM_MARGIN_M, SLENDER_RATIO, SLOT_RANGE, TIP_ROOM_FRACTION,
                                                   DropboxEstimate, drop_slots, estimate_dropbox, is_slender,
                                                   placed_tops)

PLACE = (0.0, 0.71, 0.605)


def box_points(centre=(0.0, 0.71), size=(0.60, 0.30, 0.20), floor_z=0.605, yaw=0.0, spacing=0.02, keep=None):
    """Points on an open box's walls, rim and floor as a camera would show them (keep: a mask function of x-y)."""
    sx, sy, sz = size
    pts = []
    for z in np.arange(floor_z + 0.01, floor_z + sz + 1e-9, spacing):
        for x in np.arange(-sx / 2, sx / 2 + 1e-9, spacing):
            pts += [(x, -sy / 2, z), (x, sy / 2, z)]
        for y in np.arange(-sy / 2, sy / 2 + 1e-9, spacing):
            pts += [(-sx / 2, y, z), (sx / 2, y, z)]
    for x in np.arange(-sx / 2, sx / 2, spacing):          # the floor, seen from above
        for y in np.arange(-sy / 2, sy / 2, spacing):
            pts.append((x, y, floor_z + 0.01))
    pts = np.asarray(pts)
    c, s = math.cos(yaw), math.sin(yaw)
    xy = pts[:, :2] @ np.array([[c, s], [-s, c]]) + centre
    pts = np.column_stack([xy, pts[:, 2]])
    return pts[keep(pts)] if keep else pts


def test_the_course_box_from_its_points():
    table = np.column_stack([np.random.default_rng(0).uniform(-0.45, 0.45, (800, 2)) + (0, 0.7), np.full(800, 0.61)])
    box = estimate_dropbox(np.vstack([box_points(), table]), PLACE)
    assert isinstance(box, DropboxEstimate)
    assert abs(math.remainder(box.long_yaw, math.pi)) < 0.05 and -math.pi / 2 < box.long_yaw <= math.pi / 2
    assert box.half_long == pytest.approx(0.30, abs=0.015) and box.half_short == pytest.approx(0.15, abs=0.015)
    assert box.rim_z == pytest.approx(0.805, abs=0.01) and box.inner_floor_z == pytest.approx(0.615, abs=0.01)
    assert box.contains_xy([(0.2, 0.71)])[0] and not box.contains_xy([(0.0, 0.9)])[0]
    np.testing.assert_allclose(box.point_at(0.1), (0.1, 0.71), atol=0.01)
    np.testing.assert_allclose(box.point_at(0.1, -0.05), (0.1, 0.66), atol=0.01)   # across: left of the long axis


def test_half_a_box_seen_is_the_whole_box():
    """The camera saw only the box's +x half: the box is symmetric about the place pose (its origin)."""
    box = estimate_dropbox(box_points(keep=lambda p: p[:, 0] > -0.02), PLACE)
    assert box.half_long == pytest.approx(0.30, abs=0.02) and box.half_short == pytest.approx(0.15, abs=0.02)


def test_a_box_turned_across():
    box = estimate_dropbox(box_points(yaw=math.pi / 2), PLACE)
    assert abs(abs(box.long_yaw) - math.pi / 2) < 0.05 and box.half_long == pytest.approx(0.30, abs=0.015)


def test_an_object_on_the_next_table_is_not_part_of_the_box():
    # a 6 x 6 x 24 cm box standing on the main table's corner, 11 cm from the dropbox's corner: within the search
    # radius, but not the box (it once turned the estimate by 0.33 rad and made it 0.45 m long)
    g = np.arange(0.0, 0.061, 0.02)
    snack = np.array([(0.355 + x, 0.36 + y, z) for x in g for y in g for z in np.arange(0.66, 0.85, 0.02)])
    box = estimate_dropbox(np.vstack([box_points(), snack]), PLACE)
    assert abs(math.remainder(box.long_yaw, math.pi)) < 0.05
    assert box.half_long == pytest.approx(0.30, abs=0.015) and box.half_short == pytest.approx(0.15, abs=0.015)


@pytest.mark.parametrize("points, place", [
    (np.zeros((0, 3)), PLACE),                                          # an empty map
    (box_points(), (3.0, 3.0, 0.605)),                                  # nothing there
    (box_points(), (0.0, 0.71, float("nan"))),                          # a NaN place pose
    (np.column_stack([np.zeros(50), np.full(50, 0.71), np.full(50, 0.61)]), PLACE),   # a flat table only
    (np.zeros((10, 2)), PLACE),                                         # not points
])
def test_nothing_box_like_is_none(points, place):
    assert estimate_dropbox(points, place) is None


def test_drop_slots_stay_in_the_reachable_range_and_in_the_box():
    slots = drop_slots([], 0.08, 0.04, SLOT_RANGE, 0.285, 0.135)
    assert all(SLOT_RANGE[0] - 1e-9 <= x <= SLOT_RANGE[1] + 1e-9 for x, _, _, _ in slots)
    assert all(abs(x) + 0.08 <= 0.285 + 1e-9 and abs(y) + 0.04 <= 0.135 + 1e-9 for x, y, _, _ in slots)
    assert not any(turned for *_, turned in slots)


def test_drop_slots_prefer_the_reach_first_range_then_turn_the_item():
    # the whole box allowed, SLOT_RANGE first: the first item goes to an end of SLOT_RANGE, not of the box
    whole = (-0.285, 0.285)
    first = drop_slots([], 0.08, 0.04, whole, 0.285, 0.135, reach_first=SLOT_RANGE)[0]
    assert SLOT_RANGE[0] - 1e-9 <= first[0] <= SLOT_RANGE[1] + 1e-9 and not first[3]
    # SLOT_RANGE covered by one long item: a free place beyond it before anything on top of it
    placed = [(0.06, 0.0, 0.20, 0.135, 0.1)]
    x, _, under, _ = drop_slots(placed, 0.04, 0.04, whole, 0.285, 0.135, reach_first=SLOT_RANGE)[0]
    assert under == 0.0 and not SLOT_RANGE[0] <= x <= SLOT_RANGE[1]
    # a long item that fits only a quarter turn round beside a placed one (a 0.12 gap along the box)
    placed = [(-0.13, 0.0, 0.155, 0.135, 0.1), (0.215, 0.0, 0.07, 0.135, 0.1)]
    args = (0.15, 0.04, whole, 0.285, 0.135)
    assert drop_slots(placed, *args)[0][2] > 0                          # as it is: only on another item
    x, y, under, turned = drop_slots(placed, *args, turnable=True)[0]
    assert turned and under == 0.0 and 0.025 <= x - 0.04 and x + 0.04 <= 0.145      # turned: in the gap
    assert abs(y) + 0.15 <= 0.135 + 1e-9 or abs(y) <= 1e-9


def test_box_frame_is_point_at_inverted():
    box = DropboxEstimate((0.0, -0.71), 0.3, 0.3, 0.15, 0.805, 0.605, 100)
    along, across = box.to_box_frame([box.point_at(0.2, -0.05), box.point_at(-0.1, 0.08)])
    np.testing.assert_allclose(along, [0.2, -0.1], atol=1e-12)
    np.testing.assert_allclose(across, [-0.05, 0.08], atol=1e-12)


def test_drop_slots_give_a_slender_item_room_to_tip():
    # a standing book at the reachable end of a box (the executor's call): a squat item goes close beside it, a
    # glue bottle as narrow keeps room to tip
    book = [(0.21, 0.0, 0.057, 0.065, 0.204)]

    def best_and_gap(height_m):
        s = drop_slots(book, 0.026, 0.013, (-1.0, 1.0), 0.285, 0.145, turnable=True, reach_first=SLOT_RANGE,
                       height_m=height_m)[0]
        half_along, half_across = (0.013, 0.026) if s[3] else (0.026, 0.013)
        return s, max(abs(s[0] - 0.21) - 0.057 - half_along, abs(s[1]) - 0.065 - half_across)

    squat, gap = best_and_gap(0.02)
    assert gap == pytest.approx(0.03, abs=0.011)                       # the plain clearance, beside the book
    _, gap = best_and_gap(0.95 * SLENDER_RATIO * 0.026)                # taller than wide, but not slender
    assert gap == pytest.approx(0.03, abs=0.011)
    slender, gap = best_and_gap(0.126)
    assert gap >= TIP_ROOM_FRACTION * (0.126 - 0.026) - 1e-9
    assert slender[2] == 0.0                                           # on the floor, not on the book


def test_placed_tops_cover_each_item_at_its_top():
    box = DropboxEstimate((0.0, -0.71), math.pi / 2, 0.3, 0.15, 0.805, 0.605, 100, inner_floor_z=0.615)
    assert placed_tops(box, []).shape == (0, 3)
    pts = placed_tops(box, [(0.2, 0.0, 0.06, 0.08, 0.233), (-0.1, 0.05, 0.03, 0.03, 0.05)])
    snack = pts[np.isclose(pts[:, 2], 0.615 + 0.233)]
    along, across = box.to_box_frame(snack[:, :2])
    assert along.min() == pytest.approx(0.14) and along.max() == pytest.approx(0.26)    # its whole footprint
    assert across.min() == pytest.approx(-0.08) and across.max() == pytest.approx(0.08)
    np.testing.assert_allclose(box.point_at(0.2, 0.0), (0.0, -0.51), atol=1e-12)        # the long side along y
    assert np.sum(np.isclose(pts[:, 2], 0.615 + 0.05)) == len(pts) - len(snack) > 0


def test_drop_slots_rank_last_where_the_item_would_stand_out_of_the_box():
    # every slot is on something: a small tall item (0.15) at one end costs less to overlap than a wide low one
    # (0.12), but the new item (0.10 tall) on it would stand with its middle above the rim (0.19 over the floor)
    placed = [(-0.15, 0.0, 0.015, 0.015, 0.15), (0.05, 0.0, 0.15, 0.06, 0.12)]
    _, _, under, _ = drop_slots(placed, 0.05, 0.05, (-0.2, 0.2), 0.2, 0.06, height_m=0.1)[0]
    assert under == pytest.approx(0.12)
    _, _, under, _ = drop_slots(placed, 0.05, 0.05, (-0.2, 0.2), 0.2, 0.06)[0]      # its height unknown
    assert under == pytest.approx(0.15)


def test_drop_slots_in_box_only_leave_out_every_slot_standing_out_of_the_box():
    # the whole box under a plate 0.15 over its floor: a 0.10 tall item on it has its middle above the rim (0.19 over
    # the floor), every slot is on it; a 0.05 tall item on it is in the box
    placed = [(0.0, 0.0, 0.3, 0.1, 0.15)]
    assert drop_slots(placed, 0.05, 0.05, (-0.2, 0.2), 0.2, 0.06, height_m=0.1)            # ranked last, still there
    assert drop_slots(placed, 0.05, 0.05, (-0.2, 0.2), 0.2, 0.06, height_m=0.1, in_box_only=True) == []
    low = drop_slots(placed, 0.05, 0.05, (-0.2, 0.2), 0.2, 0.06, height_m=0.05, in_box_only=True)
    assert low and all(under == pytest.approx(0.15) for _, _, under, _ in low)
    # a free end: the tall item's slots are all there
    placed = [(0.05, 0.0, 0.15, 0.1, 0.15)]
    free = drop_slots(placed, 0.05, 0.05, (-0.2, 0.2), 0.2, 0.06, height_m=0.1, in_box_only=True)
    assert free and all(under == 0.0 and along <= -0.15 + 1e-9 for along, _, under, _ in free)


def test_drop_slots_never_offer_a_slot_on_what_reaches_the_rim():
    # a standing snack box (0.233 m) at one end, a low biscuit box (0.06 m) at the other, the box 0.19 m deep: no
    # slot is on the snack box, whatever the item, with in_box_only or without
    placed = [(-0.1, 0.0, 0.1, 0.06, 0.233), (0.1, 0.0, 0.1, 0.06, 0.06)]
    slots = drop_slots(placed, 0.09, 0.05, (-0.2, 0.2), 0.2, 0.06, height_m=0.03)
    assert slots and all(under < 0.19 - RIM_MARGIN_M for _, _, under, _ in slots)
    assert all(along > 0.0 for along, _, under, _ in slots if under > 0)        # on the biscuit box, not the snacks
    # both ends full to the rim: no room at all
    assert drop_slots([(-0.1, 0.0, 0.1, 0.06, 0.233), (0.1, 0.0, 0.1, 0.06, 0.2)], 0.09, 0.05, (-0.2, 0.2), 0.2,
                      0.06) == []


def test_only_an_item_far_taller_than_its_narrow_side_is_slender():
    """A glue bottle (0.043 x 0.054 x 0.129 m) tips as it lands; a standing book (0.093 x 0.098 x 0.204) and a snack
    box (0.125 x 0.164 x 0.233) do not count as slender (reference.md sizes)."""
    assert is_slender(0.0215, 0.027, 0.129)
    assert not is_slender(0.0465, 0.049, 0.204)
    assert not is_slender(0.0625, 0.082, 0.233)
    assert is_slender(0.05, 0.2, SLENDER_RATIO * 0.1) and not is_slender(0.05, 0.2, SLENDER_RATIO * 0.1 - 1e-3)
