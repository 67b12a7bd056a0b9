"""evaluation.outcomes: in a box, knocked, ended outside, and a rate's interval (from states, no simulator)."""
from types import SimpleNamespace

import pytest

from pr2_perception.evaluation.outcomes import ended_outside, in_dropbox, wilson_interval


def state(lo, hi, model="object"):
    return SimpleNamespace(aabb_min=lo, aabb_max=hi, model=model)


TABLE = state((0.3, -0.6, 0.0), (1.1, 0.6, 0.61), "table")
BOX = state((-0.3, 0.56, 0.61), (0.3, 0.86, 0.81), "dropbox")


def test_in_dropbox_needs_the_object_inside_and_below_the_rim():
    assert in_dropbox((0.0, 0.65, 0.62), (0.05, 0.7, 0.7), BOX.aabb_min, BOX.aabb_max)
    assert not in_dropbox((0.0, 0.65, 0.82), (0.05, 0.7, 0.9), BOX.aabb_min, BOX.aabb_max)     # on the rim
    assert not in_dropbox((0.28, 0.65, 0.62), (0.4, 0.7, 0.7), BOX.aabb_min, BOX.aabb_max)     # over a wall


def test_ended_outside_is_what_was_held_and_is_in_no_box_nor_on_the_table():
    final = {
        "table": TABLE, "dropbox_left": BOX,
        "placed": state((0.0, 0.65, 0.62), (0.05, 0.7, 0.7)),
        "put_back": state((0.6, 0.0, 0.61), (0.65, 0.05, 0.7)),
        "on_the_floor": state((0.0, 0.3, 0.0), (0.05, 0.35, 0.06)),
        "pushed_out": state((0.25, 0.86, 0.61), (0.32, 0.95, 0.7)),       # on the side table, past the wall
        "never_held": state((0.0, 0.3, 0.0), (0.05, 0.35, 0.06)),         # knocked off: not a drop
    }
    held = ["placed", "put_back", "on_the_floor", "pushed_out", "placed", "not_in_the_world"]
    assert ended_outside(final, held, TABLE) == ["on_the_floor", "pushed_out"]
    assert ended_outside(final, held) == ["on_the_floor", "pushed_out", "put_back"]   # no table given
    assert ended_outside(final, []) == []


def test_wilson_interval():
    lo, hi = wilson_interval(182, 187)
    assert lo == pytest.approx(0.939, abs=0.002) and hi == pytest.approx(0.989, abs=0.002)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    lo, hi = wilson_interval(30, 30)
    assert hi == 1.0 and 0.88 < lo < 0.9
    lo, hi = wilson_interval(0, 30)
    assert lo == 0.0 and 0.1 < hi < 0.12
