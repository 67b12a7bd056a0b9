"""sim.layouts: seeded random layouts of the RoboND objects on the main table, and their pick lists."""
import math

import numpy as np
import pytest

pytest.importorskip("pybullet")

from pr2_perception.manipulation.pick_list import read_dropboxes, read_pick_list  # noqa: E402
from pr2_perception.resources import config_path  # noqa: E402
from pr2_perception.sim.layouts import (  # noqa: E402
    LAYOUT_SCENE_BASE, footprint, layout_from_name, random_layout,
)
from pr2_perception.sim.procedural import MAIN_TABLE_TOP, MAIN_TABLE_TOP_Z, OBJECTS  # noqa: E402
from pr2_perception.sim.world import SceneError, SceneSpec, Simulator  # noqa: E402

SEEDS = range(40)


def _gap(a, b):
    """Smallest distance between two convex polygons' edges (sampled densely): the footprints' gap."""
    def samples(poly):
        return np.concatenate([poly[i] + np.linspace(0, 1, 40)[:, None] * (poly[(i + 1) % 4] - poly[i])
                               for i in range(4)])
    sa, sb = samples(a), samples(b)
    return float(np.min(np.linalg.norm(sa[:, None, :] - sb[None, :, :], axis=2)))


def test_same_seed_same_layout_and_seeds_differ():
    a, b = random_layout(7), random_layout(7)
    assert a.world_dict() == b.world_dict() and a.pick_list == b.pick_list
    assert len({tuple(random_layout(s).pick_list) for s in range(10)}) == 10


@pytest.mark.parametrize("seed", SEEDS)
def test_layout_rules(seed):
    layout = random_layout(seed)
    objects = layout.scene.objects
    names = [o.name for o in objects]
    assert 3 <= len(objects) <= 8 and len(set(names)) == len(names) and set(names) <= set(OBJECTS)
    assert sorted(n for n, _ in layout.pick_list) == sorted(names)            # every object, once
    assert {g for _, g in layout.pick_list} <= {"red", "green"}
    half = np.array(MAIN_TABLE_TOP) / 2
    polys = []
    for o in objects:
        assert o.position[2] == MAIN_TABLE_TOP_Z and o.roll == 0 and o.pitch == 0
        sx, sy, _ = OBJECTS[o.name].size
        poly = footprint(((-sx / 2, -sy / 2, 0), (sx / 2, sy / 2, 0)), o.position[0], o.position[1], o.yaw)
        assert np.all(np.abs(poly - (0.6, 0.0)) <= half - 0.02 + 1e-9), o.name      # on the top, 2 cm in
        polys.append(poly)
    for i in range(len(polys)):
        for j in range(i + 1, len(polys)):
            assert _gap(polys[i], polys[j]) >= 0.02 - 2e-3, (names[i], names[j])
    assert [f.name for f in layout.scene.fixtures] == [f.name for f in SceneSpec.load("test1").fixtures]


def test_random_positions_yaws_and_groups_cover_the_table():
    objs = [o for s in SEEDS for o in random_layout(s).scene.objects]
    xs, ys, yaws = (np.array([f(o) for o in objs]) for f in (lambda o: o.position[0], lambda o: o.position[1],
                                                           lambda o: o.yaw))
    assert xs.min() < 0.45 and xs.max() > 0.75 and ys.min() < -0.3 and ys.max() > 0.3
    assert yaws.min() < -2.5 and yaws.max() > 2.5
    groups = [g for s in SEEDS for _, g in random_layout(s).pick_list]
    assert 0.3 < groups.count("red") / len(groups) < 0.7


def test_written_files_load_as_world_and_pick_list(tmp_path):
    layout = random_layout(3, test_scene_num=LAYOUT_SCENE_BASE + 3)
    world, picks = layout.write(tmp_path)
    spec = SceneSpec.load(world)
    assert spec.test_scene_num == 103 and [o.name for o in spec.objects] == [o.name for o in layout.scene.objects]
    items = read_pick_list(picks, read_dropboxes(config_path("dropbox.yaml")))
    assert [(i.name, i.group) for i in items] == list(layout.pick_list)


def test_layout_by_name():
    spec = SceneSpec.load("layout_5")
    assert spec.name == "layout_5" and spec.test_scene_num == LAYOUT_SCENE_BASE + 5
    assert layout_from_name("layout:5").scene.objects == spec.objects
    assert layout_from_name("test1") is None and layout_from_name("layout_x") is None


@pytest.mark.parametrize("bad", [-1, 2.5, True, "3"])
def test_bad_seeds_are_refused(bad):
    with pytest.raises(SceneError, match="layout seed"):
        random_layout(bad)


def test_objects_that_do_not_fit_are_a_clear_error():
    with pytest.raises(SceneError, match="no room"):
        random_layout(0, min_objects=8, max_objects=8, min_gap_m=0.3, attempts=20)


def test_another_librarys_sizes_give_other_footprints(tmp_path, monkeypatch):
    """A user library whose `eraser` is a 0.2 x 0.1 box: the layouts read its footprint from the library."""
    from test_sim_models import write_obj_model
    from pr2_perception.sim.models import ModelLibrary
    monkeypatch.setenv("PR2_PERCEPTION_CACHE", str(tmp_path / "cache"))
    write_obj_model(str(tmp_path / "lib" / "eraser"), texture=False)
    lib = ModelLibrary([str(tmp_path / "lib")])
    seed = next(s for s in SEEDS if "eraser" in [o.name for o in random_layout(s).scene.objects])
    layout = random_layout(seed, library=lib)
    assert layout.world_dict() != random_layout(seed).world_dict()
    (x0, y0, _), (x1, y1, _) = lib.info("eraser").bounds
    assert (x1 - x0, y1 - y0) == pytest.approx((0.2, 0.1), abs=1e-3)


@pytest.mark.parametrize("seed", [0, 9])
def test_layouts_load_and_rest_where_placed(seed):
    layout = random_layout(seed)
    with Simulator() as sim:
        states = sim.load_scene(layout.scene)
        for o in layout.scene.objects:
            s = states[o.name]
            assert np.linalg.norm(np.subtract(s.position[:2], o.position[:2])) < 0.01, o.name
            assert abs(s.aabb_min[2] - MAIN_TABLE_TOP_Z) < 0.005, o.name
            yaw = math.atan2(2 * (s.orientation[3] * s.orientation[2]), 1 - 2 * s.orientation[2] ** 2)
            assert abs(math.remainder(yaw - o.yaw, 2 * math.pi)) < 0.05, o.name
