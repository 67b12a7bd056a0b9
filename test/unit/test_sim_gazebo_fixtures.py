"""sim.gazebo_fixtures: a Gazebo-format fixture library laid out like the course's (the dropbox's link yawed inside
its SDF, a concave open-box mesh collision) overrides the built-in fixtures; the world comes out as the course's
worlds describe, and a pick still works."""
import numpy as np
import pybullet as p
import pytest

from pr2_perception.evaluation.outcomes import in_dropbox
from pr2_perception.evaluation.scenes import true_surface_centroids
from pr2_perception.sim.gazebo_fixtures import COURSE_DROPBOX_LINK_YAW, write_course_fixtures
from pr2_perception.sim.models import ModelLibrary, reset_model_pose
from pr2_perception.sim.pick_place_executor import PickPlaceExecutor
from pr2_perception.sim.world import Simulator


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return write_course_fixtures(tmp_path_factory.mktemp("course_models"))


def test_laid_out_like_the_course(library):
    lib = ModelLibrary([library])
    for name in ("table", "dropbox"):
        info = lib.info(name)
        assert info.kind == "gazebo" and info.folder.startswith(library) and info.static
    sdf = open(f"{library}/dropbox/model.sdf").read()
    assert f"0 0 0 0 0 {COURSE_DROPBOX_LINK_YAW}" in sdf and "model://dropbox/meshes/dropbox.obj" in sdf
    assert lib.info("dropbox").collision.kind == "mesh"


@pytest.fixture(scope="module")
def course_world(library):
    sim = Simulator(models_dirs=[library], seed=2)
    states = sim.load_scene(1)
    yield sim, states
    sim.close()


def test_the_world_comes_out_as_the_courses_describe(course_world):
    """test1.yaml places the dropboxes at yaw 0 as the course's worlds do: with the link's yaw applied, each box's
    long side runs along x (x +-0.3, y 0.56..0.86 on the left), standing on a side table whose top is at 0.61."""
    _, s = course_world
    box = s["dropbox_left"]
    np.testing.assert_allclose(box.aabb_min, (-0.30, 0.56, 0.605), atol=0.004)
    np.testing.assert_allclose(box.aabb_max, (0.30, 0.86, 0.805), atol=0.004)
    np.testing.assert_allclose(s["dropbox_right"].aabb_min[:2], (-0.30, -0.86), atol=0.004)
    for name in ("table", "side_table_left", "side_table_right"):
        assert s[name].aabb_max[2] == pytest.approx(0.61, abs=1e-3), name     # the link's own pose applied
    np.testing.assert_allclose(s["side_table_left"].aabb_min[:2], (-0.457, 0.43), atol=0.004)
    with Simulator(seed=2) as builtin:                     # the same world with the built-in models
        b = builtin.load_scene(1)
        for name in ("table", "side_table_left", "dropbox_left", "dropbox_right"):
            np.testing.assert_allclose(b[name].aabb_min, s[name].aabb_min, atol=0.004)
            np.testing.assert_allclose(b[name].aabb_max, s[name].aabb_max, atol=0.004)


def test_the_concave_box_holds_what_falls_in(course_world):
    sim, s = course_world
    body = s["soap2"].body
    before = p.getBasePositionAndOrientation(body, physicsClientId=sim.client)
    try:
        reset_model_pose(sim.client, body, (0.1, 0.71, 0.70))
        sim.settle()
        now = sim.object_states()["soap2"]
        assert now.aabb_min[2] < 0.64, "it must fall inside, onto the box's floor, not rest on a hull over it"
        assert in_dropbox(now.aabb_min, now.aabb_max, s["dropbox_left"].aabb_min, s["dropbox_left"].aabb_max)
    finally:
        p.resetBasePositionAndOrientation(body, *before, physicsClientId=sim.client)
        sim.settle()


def test_a_pick_works_with_the_course_fixtures(course_world):
    from test_manipulation import LEFT_BOX, perceived_map
    sim, _ = course_world
    truth = true_surface_centroids(sim, sim.object_names())
    executor = PickPlaceExecutor(sim, planning_budget_s=None)     # tests do not time the planner
    try:
        out = executor.execute("soap2", "left", tuple(truth["soap2"]), LEFT_BOX, perceived_map(sim, truth["soap2"]))
    finally:
        executor.close()
    assert out.success, out.message
    assert out.knocked == []
