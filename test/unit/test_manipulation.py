"""Tests for the ROS-free pick_place_routine (sim/pick_place_executor.py, manipulation/grasp.py, sim/motion.py):
grasp geometry from clusters, the success and knocked-over checks, bad requests, and real picks in the pybullet
world (IK-driven arm with position motors, friction grasp with the stepped fingers, planned in the collision map).

The real-pick tests take their pick positions from ground-truth visible-surface centroids (the mean of the object's
clean camera points: what a perfect cluster would give), to test manipulation apart from perception; the collision
map is what the pipeline makes of camera frames (the table, the clusters but the target, the side tables seen
turned). The executor itself only sees the request, that map and its own camera frame."""
import contextlib
import dataclasses
import functools
import math
from types import SimpleNamespace

import numpy as np
import pytest

p = pytest.importorskip("pybullet")

from pick_helpers import box_cluster  # noqa: E402

from pr2_perception.evaluation.outcomes import in_dropbox, knocked_objects  # noqa: E402
from pr2_perception.evaluation.scenes import true_surface_centroids  # noqa: E402
from pr2_perception.manipulation import grasp as G  # noqa: E402
from pr2_perception.manipulation.collision_map import LOOK_AROUND_YAWS, CollisionMap  # noqa: E402
from pr2_perception.manipulation.placement import SLOT_RANGE, drop_slots, estimate_dropbox, placed_tops  # noqa: E402
from pr2_perception.perception.pipeline import PerceptionPipeline  # noqa: E402
from pr2_perception.sim.models import reset_model_pose  # noqa: E402
from pr2_perception.sim.motion import ArmMover, run_steps  # noqa: E402
from pr2_perception.sim.pick_place_executor import (  # noqa: E402
    CARRY_CLEARANCE_M, MAX_FALL_M, PLACED_TOP_SLACK_M, UNWEDGE_ROLL_RAD, PickPlaceExecutor, PickPlaceOutcome, PlanCall,
    _Abort, _held_span, drive, run_scene,
)
from pr2_perception.sim.robot import REST  # noqa: E402
from pr2_perception.sim.world import Placement, SceneSpec, Simulator  # noqa: E402

LEFT_BOX = (0.0, 0.71, 0.605)
RIGHT_BOX = (0.0, -0.71, 0.605)


def line_angle_error(a, b):
    return abs(math.remainder(a - b, math.pi))


# --- geometry --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("yaw", [0.0, 0.4, -0.8, 1.2, math.pi / 2, 2.5])
def test_grasp_yaw_across_the_narrow_side(yaw):
    # soap: 0.119 x 0.148 (narrow along the box's x), seen with its front face (which alone would mislead PCA)
    pts = box_cluster((0.119, 0.148, 0.105), yaw)
    assert line_angle_error(G.grasp_yaw_from_cluster(pts), yaw) < 0.05
    # long along x this time: the fingers close along the box's y
    pts = box_cluster((0.20, 0.06, 0.10), yaw, noise=0.002)
    assert line_angle_error(G.grasp_yaw_from_cluster(pts), yaw + math.pi / 2) < 0.05


@pytest.mark.parametrize("yaw", [0.3, math.pi / 4, -1.0])
def test_grasp_yaw_of_a_near_square_face_is_square_to_its_sides(yaw):
    # a sticky-notes pad (0.058 x 0.061): its principal axes are arbitrary, its narrowest direction is not; across
    # either side it fits the narrow pads, so there are two grasps to choose from
    pts = box_cluster((0.058, 0.061, 0.116), yaw, spacing=0.003, noise=0.001)
    grasp_yaw = G.grasp_yaw_from_cluster(pts)
    assert min(line_angle_error(grasp_yaw, yaw), line_angle_error(grasp_yaw, yaw + math.pi / 2)) < 0.05
    width, length, _ = G.extents_along(pts[:, :2], grasp_yaw)
    assert max(width, length) < 0.066


def test_grasp_yaw_range_and_xyzrgb_input():
    pts = box_cluster((0.05, 0.12, 0.1), 0.3)
    pts4 = np.column_stack([pts, np.zeros(len(pts))]).astype(np.float32)
    yaw = G.grasp_yaw_from_cluster(pts4)
    assert -math.pi / 2 < yaw <= math.pi / 2
    assert line_angle_error(yaw, 0.3) < 0.05
    with pytest.raises(ValueError):
        G.grasp_yaw_from_cluster(np.zeros((2, 3)))


def test_estimate_object_finds_footprint_among_noise_and_neighbours():
    rng = np.random.default_rng(1)
    table = np.column_stack([rng.uniform(0.35, 0.85, 40000), rng.uniform(-0.3, 0.4, 40000), np.full(40000, 0.61)])
    target = box_cluster((0.06, 0.10, 0.12), 0.5, centre=(0.55, 0.1))
    neighbour = box_cluster((0.1, 0.1, 0.2), 0.0, centre=(0.55, 0.27))
    noise = np.column_stack([rng.uniform(0.35, 0.85, 300), rng.uniform(-0.3, 0.4, 300), rng.uniform(0.6, 0.9, 300)])
    cloud = np.concatenate([table, target, neighbour, noise])
    centroid = target.mean(axis=0)                      # biased towards the camera by the front face
    est = G.estimate_object(cloud, centroid)
    assert est.found
    assert est.table_z == pytest.approx(0.61, abs=0.003)
    assert est.top_z == pytest.approx(0.73, abs=0.005)
    np.testing.assert_allclose(est.centre, (0.55, 0.1), atol=0.006)
    assert line_angle_error(est.yaw, 0.5) < 0.05
    assert est.width == pytest.approx(0.06, abs=0.008) and est.length == pytest.approx(0.10, abs=0.008)
    assert len(est.obstacles) > 100                     # the neighbour, kept as an obstacle
    assert not G.estimate_object(cloud, (0.75, -0.2, 0.65)).found


def test_a_shelf_over_the_object_is_an_obstacle_not_part_of_it():
    """The challenge's upper shelf reaches over the far edge of an object on the lower tier: with the object's
    cluster given, the shelf's points in its cells are an obstacle, and the footprint and top are the object's."""
    rng = np.random.default_rng(2)
    tier = np.column_stack([rng.uniform(0.35, 0.95, 40000), rng.uniform(-0.2, 0.4, 40000), np.full(40000, 0.55)])
    target = box_cluster((0.10, 0.12, 0.15), 0.0, centre=(0.70, 0.1), table_z=0.55)
    shelf = np.column_stack([rng.uniform(0.73, 0.95, 20000), rng.uniform(-0.2, 0.4, 20000), np.full(20000, 0.825)])
    cloud = np.concatenate([tier, target, shelf])
    est = G.estimate_object(cloud, target.mean(axis=0), table_z=0.55, target=target)
    assert est.found
    assert est.top_z == pytest.approx(0.70, abs=0.005)
    assert min(est.width, est.length) == pytest.approx(0.10, abs=0.01)
    assert max(est.width, est.length) == pytest.approx(0.12, abs=0.01)
    assert (np.abs(est.obstacles[:, 2] - 0.825) < 0.01).sum() > 1000       # the shelf, over the object too


def test_grasp_modes_and_heights():
    assert G.grasp_mode(0.045) == "narrow" and G.grasp_mode(0.065) == "narrow"
    assert G.grasp_mode(0.093) == "wide" and G.grasp_mode(0.147) == "wide"
    assert G.grasp_mode(0.19) is None
    # narrow: the object's top 3.4 cm above the tool frame; the fingertips stay above the table
    assert G.grasp_height("narrow", 0.73, 0.61) == pytest.approx(0.73 - (G.TOOL_X - G.NARROW_TOP_X))
    assert G.grasp_height("narrow", 0.64, 0.61) == pytest.approx(0.61 + G.TIP_ABOVE_TABLE_M + G.WIDE[1] - G.TOOL_X)
    # wide: the narrow pads pass above the object
    assert G.grasp_height("wide", 0.767, 0.61) > 0.767
    # a too-wide object has no grasp
    est = G.ObjectEstimate(True, np.array([0.5, 0.0]), 0.8, 0.61, 0.0, 0.2, 0.2,
                           box_cluster((0.2, 0.2, 0.19), 0.0, centre=(0.5, 0.0)), np.zeros((0, 3)))
    assert G.plan_grasp(est) is None


def test_grasp_opening_shrinks_for_a_close_neighbour():
    target = box_cluster((0.05, 0.06, 0.11), 0.0, centre=(0.5, 0.0))
    lone = G.ObjectEstimate(True, np.array([0.5, 0.0]), 0.72, 0.61, 0.0, 0.05, 0.06, target, np.zeros((0, 3)))
    assert G.plan_grasp(lone).opening == pytest.approx(0.09)
    # a low box 9 cm away along the closing direction (x): the open fingertips would hit it; grasp across y or
    # open less
    wall = box_cluster((0.03, 0.2, 0.06), 0.0, centre=(0.59, 0.0))
    crowded = G.ObjectEstimate(True, np.array([0.5, 0.0]), 0.72, 0.61, 0.0, 0.05, 0.06, target, wall)
    plan = G.plan_grasp(crowded)
    assert plan.collisions == 0
    assert plan.opening < 0.09 or line_angle_error(plan.yaw, math.pi / 2) < 1e-6


def test_when_both_grasps_meet_a_neighbour_the_one_meeting_less_goes_first():
    """A small object between a tall box close beside it along its narrow side's closing direction (x) and a
    lower one farther off across it (y): neither grasp clears the neighbours, and the one whose jaws meet fewer
    of their points is tried first, though it is not across the narrow side."""
    target = box_cluster((0.03, 0.035, 0.11), 0.0, centre=(0.5, 0.0))
    near = box_cluster((0.05, 0.2, 0.12), 0.0, centre=(0.56, 0.0))       # 1.0 cm beyond the object's far face
    far = box_cluster((0.2, 0.02, 0.06), 0.0, centre=(0.5, 0.075))       # a low box across y
    est = G.ObjectEstimate(True, np.array([0.5, 0.0]), 0.72, 0.61, 0.0, 0.03, 0.035, target,
                           np.vstack([near, far]))
    first, second = G.grasp_candidates(est)
    assert 0 < first.collisions < second.collisions
    assert line_angle_error(first.yaw, math.pi / 2) < 1e-6              # across y, not across the narrow side
    alone = G.ObjectEstimate(True, np.array([0.5, 0.0]), 0.72, 0.61, 0.0, 0.03, 0.035, target, near)
    assert line_angle_error(G.grasp_candidates(alone)[0].yaw, math.pi / 2) < 1e-6 and \
        G.grasp_candidates(alone)[0].collisions == 0                    # clear of everything still goes first


def test_grasp_crowding_is_the_fewest_neighbour_points_any_grasp_sweeps():
    """From clusters alone: a 6 cm square box with a box 1 cm beyond one side still has the grasp across the
    other; with a box beyond each side both grasps sweep a neighbour."""
    target = box_cluster((0.06, 0.06, 0.10), 0.0, centre=(0.5, 0.0))
    beyond_x = box_cluster((0.05, 0.05, 0.10), 0.0, centre=(0.565, 0.0))
    beyond_y = box_cluster((0.05, 0.05, 0.10), 0.0, centre=(0.5, 0.065))
    assert G.grasp_crowding(target, np.zeros((0, 3))) == 0
    assert G.grasp_crowding(target, beyond_x) == 0
    assert G.grasp_crowding(target, np.vstack([beyond_x, beyond_y])) >= 100
    assert G.grasp_crowding(beyond_x, np.vstack([target, beyond_y])) == 0      # it can be grasped across y
    assert G.grasp_crowding(box_cluster((0.2, 0.25, 0.04), 0.0), beyond_x) is None   # no grasp fits
    assert G.grasp_crowding(target[:5], beyond_x) is None


def test_gripper_constants_match_the_urdf():
    sim = Simulator()
    try:
        robot = sim.robot
        link = robot.links["left_gripper_l_finger_link"]
        shapes = p.getCollisionShapeData(robot.body, link, physicsClientId=sim.client)
        com = p.getDynamicsInfo(robot.body, link, physicsClientId=sim.client)[3]     # shapes are given from it
        boxes = [(s[3][1], s[3][0], s[5][0] + com[0], s[5][1] + com[1]) for s in shapes]   # (y size, x size, x, y)
        # inner faces (y - half thickness) and x ranges of the narrow pad and the wide jaw
        spans = {round(x - sx / 2, 4): (round(x + sx / 2, 4), round(y - sy / 2, 4)) for sy, sx, x, y in boxes}
        assert spans[G.NARROW[0]] == (G.NARROW[1], G.FINGER_GAP)
        assert spans[G.WIDE[0]] == (G.WIDE[1], G.FINGER_GAP + G.WIDE_STEP)
        robot.set_gripper("left", 0.0)
        tool = np.asarray(robot.tool_pose("left").position)
        finger = np.asarray(robot.link_pose("left_gripper_l_finger_link").position)
        assert np.linalg.norm(tool - finger) == pytest.approx(G.TOOL_X, abs=1e-6)
        assert G.WIDE_RANGE == pytest.approx((0.082, 0.172))
    finally:
        sim.close()


def test_closing_yaw_orientation_turns_the_finger_axis():
    for yaw in (0.0, 0.7, -1.2, math.pi / 2):
        rot = np.asarray(p.getMatrixFromQuaternion(G.closing_yaw_orientation(yaw))).reshape(3, 3)
        np.testing.assert_allclose(rot[:, 0], (0, 0, -1), atol=1e-6)                 # approach down
        np.testing.assert_allclose(rot[:, 1], (math.cos(yaw), math.sin(yaw), 0), atol=1e-6)   # fingers' axis


# --- success, knocked, slots -------------------------------------------------------------------------------------
def test_in_dropbox_checks():
    box_lo, box_hi = (-0.3, 0.56, 0.605), (0.3, 0.86, 0.805)
    assert in_dropbox((-0.05, 0.65, 0.615), (0.05, 0.75, 0.72), box_lo, box_hi)
    assert in_dropbox((-0.05, 0.65, 0.615), (0.05, 0.75, 0.85), box_lo, box_hi)        # sticks out, but inside
    assert in_dropbox((-0.05, 0.74, 0.611), (0.05, 0.872, 0.75), box_lo, box_hi)       # leaning on the far wall
    assert not in_dropbox((-0.05, 0.65, 0.806), (0.05, 0.75, 0.9), box_lo, box_hi)    # resting on the rim
    assert not in_dropbox((0.25, 0.65, 0.615), (0.4, 0.75, 0.72), box_lo, box_hi)      # hanging over a wall
    assert not in_dropbox((-0.05, 0.83, 0.62), (0.05, 0.93, 0.75), box_lo, box_hi)    # half out over a wall
    assert not in_dropbox((-0.05, -0.75, 0.615), (0.05, -0.65, 0.72), box_lo, box_hi)  # the other box


def test_success_check_in_the_simulator():
    """soap2 dropped into the left box counts for the left box only; soap on the table counts for none."""
    with Simulator() as sim:
        states = sim.load_scene(1)
        reset_model_pose(sim.client, states["soap2"].body, (0.05, 0.7, 0.66))
        sim.settle()
        s = sim.object_states()
        left, right, soap2, soap = s["dropbox_left"], s["dropbox_right"], s["soap2"], s["soap"]
        assert in_dropbox(soap2.aabb_min, soap2.aabb_max, left.aabb_min, left.aabb_max)
        assert not in_dropbox(soap2.aabb_min, soap2.aabb_max, right.aabb_min, right.aabb_max)
        assert not in_dropbox(soap.aabb_min, soap.aabb_max, left.aabb_min, left.aabb_max)
        assert not in_dropbox(soap.aabb_min, soap.aabb_max, right.aabb_min, right.aabb_max)
        executor = PickPlaceExecutor(sim, planning_budget_s=None)     # tests do not time the planner
        try:
            assert executor.dropbox_at(LEFT_BOX)[0] == "dropbox_left"
            assert executor.dropbox_at(RIGHT_BOX)[0] == "dropbox_right"
        finally:
            executor.close()


def _state(position, lo, hi):
    return SimpleNamespace(position=position, aabb_min=lo, aabb_max=hi)


def test_knocked_objects():
    table = _state((0.6, 0, 0), (0.33, -0.455, 0.0), (0.87, 0.455, 0.61))
    before = {"a": _state((0.5, 0, 0.61), (0.47, -0.03, 0.61), (0.53, 0.03, 0.7)),
              "b": _state((0.6, 0.2, 0.61), (0.57, 0.17, 0.61), (0.63, 0.23, 0.7)),
              "c": _state((0.6, -0.2, 0.61), (0.57, -0.23, 0.61), (0.63, -0.17, 0.7)),
              "d": _state((0.0, 0.7, 0.41), (-0.03, 0.67, 0.41), (0.03, 0.73, 0.5))}      # already in a box
    after = dict(before)
    after["a"] = _state((0.51, 0.005, 0.61), (0.48, -0.025, 0.61), (0.54, 0.035, 0.7))    # 1.1 cm: not knocked
    after["b"] = _state((0.63, 0.2, 0.61), (0.6, 0.17, 0.61), (0.66, 0.23, 0.7))          # 3 cm: knocked
    after["c"] = _state((0.6, -0.2, 0.03), (0.57, -0.23, 0.0), (0.63, -0.17, 0.09))       # on the floor
    after["d"] = _state((0.05, 0.7, 0.41), (0.02, 0.67, 0.41), (0.08, 0.73, 0.5))         # moved in its box
    assert knocked_objects(before, after, ["a", "b", "c", "d"], table) == ["b", "c"]
    assert knocked_objects(before, after, ["a", "b", "c", "d"], table, exclude={"b"}) == ["c"]


def test_drop_slots_pack_from_the_ends_and_avoid_tall_items():
    first = drop_slots([], 0.08, 0.03, (-0.10, 0.20), 0.275, 0.135)
    assert abs(first[0][0]) == pytest.approx(0.195, abs=0.011)          # an end of the reachable range
    assert first[0][1] == pytest.approx(0.0)                            # on the centre line
    tall = [(first[0][0], 0.0, 0.08, 0.135, 0.233)]                    # a standing snack box across the whole box
    x, _, under, _ = drop_slots(tall, 0.08, 0.03, (-0.10, 0.20), 0.275, 0.135)[0]
    assert abs(x - first[0][0]) >= 0.16 and under == 0.0               # beside it, not on it
    full = tall + [(-0.10, 0.0, 0.08, 0.135, 0.157), (0.08, 0.0, 0.03, 0.135, 0.10)]
    x, _, under, _ = drop_slots(full, 0.075, 0.03, (-0.10, 0.20), 0.275, 0.135)[0]
    assert abs(x - first[0][0]) >= 0.15                                # on the low items rather than the tall one
    assert under > 0


def test_drop_slots_fill_a_row_beside_an_item_before_stacking():
    # one narrow item at the end, on the centre line: the next goes beside it, not on it, clear of the walls
    first = drop_slots([], 0.08, 0.03, (-0.10, 0.20), 0.275, 0.15)[0]
    assert first[1] == pytest.approx(0.0)
    placed = [(first[0], first[1], 0.08, 0.03, 0.05)]
    x, y, under, _ = drop_slots(placed, 0.08, 0.03, (-0.10, 0.20), 0.275, 0.15)[0]
    assert x == pytest.approx(first[0]) and under == 0.0
    assert 0.06 + 0.03 - 1e-9 <= abs(y) <= 0.15 - 0.03 - 0.02 + 1e-9    # beside it, with the clearance; off the wall
    wide = drop_slots(placed, 0.08, 0.08, (-0.10, 0.20), 0.275, 0.15)[0]
    assert abs(wide[0] - first[0]) >= 0.16                              # no room beside it: the other end
    spread = drop_slots(placed, 0.08, 0.03, (-0.10, 0.20), 0.275, 0.15, min_apart_m=0.05)[:6]
    assert all(np.hypot(a[0] - b[0], a[1] - b[1]) >= 0.05 - 1e-9 for i, a in enumerate(spread) for b in spread[:i])


# --- real picks ------------------------------------------------------------------------------------------------------
def perceived_map(sim, target):
    """The collision map pr2_mover would publish: the side tables and dropboxes seen turned, the table and every
    cluster the pipeline finds in a fresh frame but the one at the target's true centroid (removed, as the
    target is)."""
    cmap = CollisionMap()
    mover = ArmMover(sim)
    for yaw in LOOK_AROUND_YAWS:
        run_steps(mover.turn(yaw, max_velocity=0.5, max_s=6.0))
        cmap.add_surroundings(sim.capture().points, yaw)
    run_steps(mover.turn(0.0, max_velocity=0.5, max_s=6.0))
    result = PerceptionPipeline().run(sim.capture().points)
    others = [c for c in result.clusters
              if target is None or np.linalg.norm(c[:, :3].mean(axis=0) - target) > 0.05]
    return np.vstack([cmap.surroundings[:, :3], result.table[:, :3]] + [c[:, :3] for c in others])


@pytest.fixture(scope="module")
def scene1():
    sim = Simulator(seed=0)
    sim.load_scene(1)
    truth = true_surface_centroids(sim, sim.object_names())
    executor = PickPlaceExecutor(sim, planning_budget_s=None)     # tests do not time the planner
    yield sim, truth, executor
    executor.close()
    sim.close()


def _arm_home(sim, arm):
    np.testing.assert_allclose(sim.robot.arm_joint_values(arm), REST[arm], atol=0.03)
    assert abs(sim.robot.world_yaw()) < 0.01
    assert sim.robot.torso_height() < 0.005


BAD_REQUESTS = {
    "unknown arm": (dict(arm="middle"), "arm must be one of"),
    "empty name": (dict(name=""), "object_name must name"),
    "NaN pick": (dict(pick=(0.5, float("nan"), 0.7)), "not three finite numbers"),
    "missing place": (dict(place=(0.0, 0.71)), "not three finite numbers"),
    "no pose at all": (dict(pick=None), "is not three"),
    "no map": (dict(cmap=None), "collision map is empty"),
    "empty map": (dict(cmap=np.zeros((0, 3))), "collision map is empty"),
}


@pytest.mark.parametrize("case", list(BAD_REQUESTS))
def test_bad_requests_fail_without_moving(scene1, case):
    sim, truth, executor = scene1
    change, why = BAD_REQUESTS[case]
    request = dict(name="soap2", arm="left", pick=tuple(truth["soap2"]), place=LEFT_BOX, cmap=np.ones((10, 3)))
    request.update(change)
    before = sim.sim_time_s
    out = executor.execute(request["name"], request["arm"], request["pick"], request["place"], request["cmap"])
    assert isinstance(out, PickPlaceOutcome) and not out.success and why in out.message
    assert out.failure == "bad request" and sim.sim_time_s == before
    _arm_home(sim, "left")


@pytest.fixture(scope="module")
def scene1_map(scene1):
    sim, truth, _ = scene1
    return perceived_map(sim, truth["soap2"])


def test_a_dropbox_out_of_reach_fails_before_moving(scene1, scene1_map):
    """No box where the place pose is (nothing in the map there), or the other arm's box: failure, nothing moved."""
    sim, truth, executor = scene1
    for place, why in (((10.0, 10.0, 0.605), "no dropbox seen at the place position"),
                       (RIGHT_BOX, "the dropbox at (0.000, -0.710) is out of reach of the left arm")):
        before = sim.sim_time_s
        out = executor.execute("soap2", "left", tuple(truth["soap2"]), place, scene1_map)
        assert not out.success and why in out.message, out.message
        assert not out.grasped and out.knocked == [] and sim.sim_time_s - before < 2.5   # the final settle only
        _arm_home(sim, "left")


def test_a_box_full_to_its_rim_fails_before_moving(scene1, scene1_map):
    """The executor remembers a standing snack box's top (0.23 m) over the whole left box: no slot is offered, the
    pick fails as "box full" before anything moves, and the memory is left as it was."""
    sim, truth, executor = scene1
    key = (round(LEFT_BOX[0], 2), round(LEFT_BOX[1], 2))
    executor._placed[key] = [(0.0, 0.0, 0.3, 0.15, 0.233)]
    try:
        before = sim.sim_time_s
        out = executor.execute("soap2", "left", tuple(truth["soap2"]), LEFT_BOX, scene1_map)
        assert not out.success and out.failure == "box full" and "no room left" in out.message, out.message
        assert not out.grasped and out.knocked == [] and sim.sim_time_s - before < 2.5   # the final settle only
        assert executor._placed[key] == [(0.0, 0.0, 0.3, 0.15, 0.233)]
    finally:
        executor._placed.pop(key, None)
    _arm_home(sim, "left")


def test_nothing_at_the_pick_position_fails_before_moving(scene1, scene1_map):
    """A request for an object that is not there (an empty spot on the table): the camera shows nothing there."""
    sim, _, executor = scene1
    out = executor.execute("ghost", "left", (0.66, 0.32, 0.66), LEFT_BOX, scene1_map)
    assert not out.success and "nothing seen at the pick position" in out.message and out.failure == "not perceived"
    assert not out.grasped and out.placed_body is None and out.knocked == []
    _arm_home(sim, "left")


def test_planning_is_bounded_by_the_budget(scene1, scene1_map):
    sim, truth, executor = scene1
    unlimited, executor.planning_budget_s = executor.planning_budget_s, 1e-4
    try:
        out = executor.execute("soap2", "left", tuple(truth["soap2"]), LEFT_BOX, scene1_map)
    finally:
        executor.planning_budget_s = unlimited
    assert not out.success and out.failure == "planning time" and "budget" in out.message
    assert out.rejections == {} and not out.grasped          # stopped at the first deadline check, before any candidate
    _arm_home(sim, "left")


def test_planning_comes_before_any_motion_and_off_the_simulator(scene1, scene1_map):
    """steps() hands its planning out (PlanCall) before the world has stepped at all."""
    sim, truth, executor = scene1
    steps = executor.steps("soap2", "left", tuple(truth["soap2"]), (10.0, 10.0, 0.605), scene1_map)
    before = sim.sim_time_s
    first = next(steps)
    assert isinstance(first, PlanCall) and sim.sim_time_s == before
    result = first()
    steps.send(result)                     # the failure (no box there): only the settle steps follow
    out = drive(steps)
    assert out is None or not out.success


def test_the_way_home_from_a_grasp_starts_straight_up_to_where_the_map_is_clear(scene1, scene1_map):
    """From low over the table (a grasp that closed on nothing) the way home first rises straight up, the gripper
    as it is, to where the arm and a turn of the base clear the map: turned home from the grasp, an arm had swept
    a standing book off the table (--course-fixtures layout 50)."""
    sim, truth, executor = scene1
    plan = _first_plan(executor, sim, scene1_map, tuple(truth["soap2"]), "left", LEFT_BOX)
    state = executor._planning_state()
    state.update(zip(sim.robot.arm_joint_names("left"), plan.descend[-1]))        # at the grasp
    kind, (_, rise, _) = executor._plan_home("left", state, executor._homed(scene1_map))
    poses = executor.planner.tool_poses("left", rise)
    xyz = np.array([position for position, _ in poses])
    assert kind == "fold" and len(rise) > 1
    assert np.all(np.diff(xyz[:, 2]) > 0.01) and np.ptp(xyz[:, :2], axis=0).max() < 0.01
    np.testing.assert_allclose([orientation for _, orientation in poses], [poses[0][1]] * len(poses), atol=0.02)
    obstacles = executor.world.obstacles
    assert executor.planner.turn_clear("left", rise[-1], 0.0, 0.0, obstacles, margin_m=0.015)
    assert not executor.planner.turn_clear("left", rise[0], 0.0, 0.0, obstacles, margin_m=0.015)


def test_pick_soap2_into_the_left_box_from_true_surface_centroid(scene1, scene1_map):
    """One real pick: soap2 (scene 1, red -> left arm, left box), arm driven by its motors, joints within their
    limits and speeds (no teleport), nothing else disturbed, under 25 s simulated."""
    sim, truth, executor = scene1
    robot = sim.robot
    names = robot.arm_joint_names("left")
    limits = [(robot.joints[n].lower, robot.joints[n].upper) for n in names]
    vmax = np.array([robot._max_velocity[n] for n in names])
    trace = []
    step = sim.step

    def traced_step(seconds):
        step(seconds)
        trace.append((seconds, robot.arm_joint_values("left")))

    sim.step = traced_step
    try:
        outcomes = run_scene(sim, [("soap2", "left", tuple(truth["soap2"]), LEFT_BOX)], scene1_map,
                             executor=executor)
    finally:
        del sim.step
    out = outcomes[0]
    assert out.success, out.message
    assert out.picked_name == "soap2" and out.grasped and not out.dropped
    assert out.knocked == []
    assert out.sim_time_s < 25.0
    states = sim.object_states()
    assert in_dropbox(states["soap2"].aabb_min, states["soap2"].aabb_max, states["dropbox_left"].aabb_min,
                      states["dropbox_left"].aabb_max)
    _arm_home(sim, "left")
    q = np.array([t[1] for t in trace])
    for k, (lo, hi) in enumerate(limits):
        assert np.all(q[:, k] >= lo - 0.02) and np.all(q[:, k] <= hi + 0.02), names[k]
    dq = np.abs(np.diff(q, axis=0)) / np.array([t[0] for t in trace[1:]])[:, None]
    assert np.all(dq <= vmax * 1.2), "an arm joint moved faster than its limit (teleported?)"


def test_the_wrong_object_is_a_failure(scene1):
    """Asked for 'book' at soap's pose: whatever the arm does, the answer is failure, naming both."""
    sim, truth, executor = scene1
    cmap = perceived_map(sim, truth["soap"])
    out = executor.execute("book", "right", tuple(truth["soap"]), RIGHT_BOX, cmap)
    assert not out.success
    if out.grasped:
        assert out.picked_name == "soap" and out.failure == "wrong object" and "book" in out.message
    _arm_home(sim, "right")


def _placed_soap2_alone(spec, seed, placed=None):
    """Pick soap2 with the left arm into the left box in a world of its own (`placed`: what the executor is told is
    in that box already); asserts it was placed and the robot came back to rest. (outcome, final object states)."""
    with Simulator(seed=seed) as sim:
        sim.load_scene(spec)
        truth = true_surface_centroids(sim, sim.object_names())
        executor = PickPlaceExecutor(sim, planning_budget_s=None)     # as a loaded machine plans it too
        if placed is not None:
            executor._placed[(round(LEFT_BOX[0], 2), round(LEFT_BOX[1], 2))] = list(placed)
        try:
            out = executor.execute("soap2", "left", tuple(truth["soap2"]), LEFT_BOX,
                                   perceived_map(sim, truth["soap2"]))
        finally:
            executor.close()
        assert out.success, out.message
        _arm_home(sim, "left")
        return out, sim.object_states()


def test_a_pick_beyond_the_arm_turns_the_base():
    """soap2 at the far right corner of the table with the left arm into the left box: out of the arm's reach from
    where the robot stands (no IK solution with the gripper down), picked with the base turned right."""
    spec = SceneSpec.load(1)
    spec = dataclasses.replace(spec, objects=(Placement(name="soap2", model="soap2", position=(0.75, -0.35, 0.61),
                                                        yaw=0.4),))
    out, _ = _placed_soap2_alone(spec, seed=1)
    assert out.base_yaw < 0 and out.knocked == []


def test_a_tall_object_is_turned_back_over_its_neighbours_with_the_torso_up():
    """A snack box at the far right corner for the left arm, picked with the base turned right, a book standing on
    the arc the held box sweeps as the base turns back: at any height the arm reaches the snack box (hanging
    0.25 m) would sweep the book's top, so the torso rises first and the base turns with it up; the book stays
    where it stood and the snack box ends in the left box."""
    spec = dataclasses.replace(SceneSpec.load(1), objects=(
        Placement(name="snacks", model="snacks", position=(0.72, -0.30, 0.61), yaw=0.3),
        Placement(name="book", model="book", position=(0.72, -0.10, 0.61), yaw=0.0)))
    with Simulator(seed=1) as sim:
        sim.load_scene(spec)
        truth = true_surface_centroids(sim, sim.object_names())
        cmap = perceived_map(sim, truth["snacks"])
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        try:
            plan = _first_plan(executor, sim, cmap, tuple(truth["snacks"]), "left", LEFT_BOX)
            assert plan.base_yaw < 0 and plan.torso_first and plan.torso >= 0.1
            out = executor.execute("snacks", "left", tuple(truth["snacks"]), LEFT_BOX, cmap)
        finally:
            executor.close()
        assert out.success, out.message
        assert out.knocked == [] and out.base_yaw < 0
        states = sim.object_states()
        assert np.hypot(*np.subtract(states["book"].position[:2], (0.72, -0.10))) < 0.01
        _arm_home(sim, "left")


def test_a_slot_beyond_the_reach_from_where_the_robot_stands_is_reached_turned():
    """The part of the left box the arm reaches with the base at yaw 0 (placement.SLOT_RANGE) already holds items
    (as the executor remembers them): soap2 goes into the free end beyond it, carried with the base turned left,
    and the robot comes back to rest."""
    spec = SceneSpec.load(1)
    spec = dataclasses.replace(spec, objects=tuple(o for o in spec.objects if o.name == "soap2"))
    lo, hi = SLOT_RANGE
    out, states = _placed_soap2_alone(spec, seed=2, placed=[((lo + hi) / 2, 0.0, (hi - lo) / 2 + 0.06, 0.14, 0.12)])
    assert out.carry_yaw > 0 and out.knocked == []
    assert (states["soap2"].aabb_min[0] + states["soap2"].aabb_max[0]) / 2 < lo


@contextlib.contextmanager
def _alone(name, seed, model=None):
    """Scene 1 with only `name` on the table (or `model` in its place): (the simulator, its true surface centroid,
    the collision map)."""
    spec = SceneSpec.load(1)
    objects = [o for o in spec.objects if o.name == name]
    if model:
        objects, name = [dataclasses.replace(o, name=model, model=model) for o in objects], model
    with Simulator(seed=seed) as sim:
        sim.load_scene(dataclasses.replace(spec, objects=tuple(objects)))
        truth = true_surface_centroids(sim, sim.object_names())
        yield sim, tuple(truth[name]), perceived_map(sim, truth[name])


def _unseen_block(sim, half_extents, centre):
    """A fixed box put into the world after the map was made."""
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=list(half_extents), physicsClientId=sim.client)
    p.createMultiBody(0, shape, basePosition=list(centre), physicsClientId=sim.client)


def _unknown_plate(sim, box, height_m=0.13, over_rim_m=None):
    """A plate the map does not show, over the whole of a dropbox (long side along x) height_m above its floor (or
    over_rim_m above its rim). 12 cm up and short of the box's ends, it had left a biscuit box on it with its middle
    1 mm over the rim, and room at the ends: whether the box counted as full came down to the grasp yaw."""
    if over_rim_m is not None:
        height_m = box.rim_z - box.inner_floor_z + over_rim_m
    half_z = (box.inner_floor_z + height_m - box.floor_z) / 2
    _unseen_block(sim, (box.inner_half_long() - 0.005, 0.28, half_z), (*box.centre, box.floor_z + half_z))


def _execute_once(sim, name, arm, target, place, cmap, executor=None, **kwargs):
    """One pick by `executor` or one of its own (tests do not time the planner), closed after."""
    executor = executor or PickPlaceExecutor(sim, planning_budget_s=None)
    try:
        return executor.execute(name, arm, target, place, cmap, **kwargs)
    finally:
        executor.close()


def _first_plan(executor, sim, cmap, target, arm, place):
    """The plan the executor would make for this pick now (its _Plan: the slot, the box estimate)."""
    return executor._plan_pick(arm, executor._homed(target), executor._homed(place),
                               (executor._homed(sim.capture().points[:, :3]), None), executor._planning_state(),
                               executor._homed(cmap), None, 0, None, None)[1]


def test_a_slot_is_refused_where_the_arm_going_back_to_rest_would_meet_the_item_let_go():
    """After a release the arm goes home, the torso down, the base turns and the arm folds: a snack box stacked high
    in the box had stood where the elbow passes (layouts_bench --course-fixtures layouts 0, 8 and 25). The planned
    slot's own item clears that way; something standing where the ready pose's elbow is does not."""
    with _alone("soap2", seed=1) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        try:
            plan = _first_plan(executor, sim, cmap, target, "left", LEFT_BOX)
            meets = functools.partial(executor._way_to_rest_meets, "left", plan.home, plan.torso, plan.carry_yaw,
                                      plan.unfold)
            assert not meets(placed_tops(plan.box, [plan.slot]))
            assert not meets(np.zeros((0, 3)))
            saved = executor.planner._save("left")
            executor.planner._set("left", list(plan.unfold.ready))
            with executor.planner.at_yaw(plan.carry_yaw), executor.planner.at_torso(plan.torso):
                elbow = np.asarray(executor.planner.robot.link_pose("left_elbow_flex_link").position)
            executor.planner._restore("left", saved)
            assert meets(elbow + np.array([[0.0, 0.0, dz] for dz in (-0.02, 0.0, 0.02)]))
            # where the tucked arm's elbow is as the robot starts turning to leave rest for the next pick
            executor.planner._set("left", list(REST["left"]))
            with executor.planner.at_yaw(0.0):
                upper = np.asarray(executor.planner.robot.link_pose("left_elbow_flex_link").position)
            executor.planner._restore("left", saved)
            assert meets(upper + np.array([[0.0, 0.0, dz] for dz in (-0.02, 0.0, 0.02)]))
        finally:
            executor.close()


def test_the_release_is_checked_where_the_plan_lets_go(monkeypatch):
    """The held object and the opening fingers are checked against the box's walls at the slot the plan lets go in
    (they had been checked at the last slot the planner listed: a snack box let down at the box's end caught the
    rim, layouts_bench layout 25)."""
    checked = []
    real = PickPlaceExecutor._release_blocked

    def recording(points, drop_xy, *args):
        blocked = real(points, drop_xy, *args)
        checked.append((tuple(drop_xy), blocked))
        return blocked

    monkeypatch.setattr(PickPlaceExecutor, "_release_blocked", staticmethod(recording))
    with _alone("soap2", seed=1) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        try:
            plan = _first_plan(executor, sim, cmap, target, "left", LEFT_BOX)
        finally:
            executor.close()
    drop = plan.box.point_at(*plan.slot[:2])
    assert any(not blocked and np.hypot(*np.subtract(xy, drop)) < 0.005 for xy, blocked in checked)  # cm apart


@pytest.mark.parametrize("model, slender", [("glue", True), (None, False)])
def test_a_slender_item_goes_first_where_the_box_lets_it_down(monkeypatch, model, slender):
    """Where the walls or what is in the box stop a slender item (it tips when let go high) above MAX_FALL_M over
    what is under it, the slot is tried only after those where they do not: the high-release plans' budget had gone
    on two slots by a wall and a glue bottle was let go 0.2 m up and tipped onto a book, with the centre line free
    (layouts_bench layout 85). Any other item keeps the best slot and is let go high there: let down low a slot
    further on, soaps and a biscuit box met earlier items not where remembered (layouts 5, 17, 24). Here the box
    stops the held item below its rim all across the best end: a glue bottle, and a biscuit box, in scene 1's biscuit
    box's place."""
    real = PickPlaceExecutor._release_blocked
    end = SLOT_RANGE[1] - 0.02
    with _alone("biscuits", seed=1, model=model) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        box = estimate_dropbox(executor._homed(cmap), executor._homed(RIGHT_BOX))

        def high_at_the_end(points, drop_xy, drop_yaw, footprint, opening, release_z, hang, carry_z):
            along = float(box.to_box_frame(np.atleast_2d(drop_xy))[0][0])
            return (along > end and release_z - hang < box.rim_z + 0.02) or real(
                points, drop_xy, drop_yaw, footprint, opening, release_z, hang, carry_z)

        monkeypatch.setattr(PickPlaceExecutor, "_release_blocked", staticmethod(high_at_the_end))
        try:
            perceived, plan = executor._plan_pick("right", executor._homed(target), executor._homed(RIGHT_BOX),
                                                  (executor._homed(sim.capture().points[:, :3]), None),
                                                  executor._planning_state(), executor._homed(cmap), None, 0, None,
                                                  None)
            with executor.planner.at_yaw(plan.carry_yaw), executor.planner.at_torso(plan.torso):
                let_go_z = executor.planner.tool_positions("right", plan.lower[-1:])[0][2]
        finally:
            executor.close()
    fall = let_go_z - plan.grasp.position[2] + perceived.table_z - plan.support_z
    assert (plan.slot[0] <= end) == slender
    assert (fall <= MAX_FALL_M + 1e-6) == slender


def test_a_carry_passes_over_items_let_go_earlier_as_if_they_rested_tilted():
    """An item let go in a box may rest tilted, its top higher than its height over the floor (a snack box stood
    1.6 cm higher, and a soap carried over it met it: --course-fixtures layout 29): the held object passes over what
    the executor remembers with PLACED_TOP_SLACK_M more than CARRY_CLEARANCE_M to spare."""
    with _alone("soap2", seed=1) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        try:
            box = estimate_dropbox(executor._homed(cmap), executor._homed(LEFT_BOX))
            near = -1.0 if box.point_at(0.0, 1.0)[1] > box.centre[1] else 1.0       # the side towards the robot
            # a row of items standing 7 cm out of the box along its near side: every way in passes over it
            row = (0.0, near * (box.inner_half_short() - 0.05), box.inner_half_long() - 0.01, 0.035, 0.26)
            executor._placed[(round(LEFT_BOX[0], 2), round(LEFT_BOX[1], 2))] = [row]
            perceived, plan = executor._plan_pick("left", executor._homed(target), executor._homed(LEFT_BOX),
                                                  (executor._homed(sim.capture().points[:, :3]), None),
                                                  executor._planning_state(), executor._homed(cmap), None, 0, None,
                                                  None)
            with executor.planner.at_yaw(plan.carry_yaw), executor.planner.at_torso(plan.torso):
                tools = np.asarray(executor.planner.tool_positions("left", plan.carry))
        finally:
            executor.close()
    hang = plan.grasp.position[2] - perceived.table_z
    top = box.inner_floor_z + row[4]
    along, across = box.to_box_frame(tools[:, :2])
    # where the held object (a circle round the tool: _held_span) is over the row
    over = np.hypot(np.clip(np.abs(along - row[0]) - row[2], 0.0, None),
                    np.clip(np.abs(across - row[1]) - row[3], 0.0, None)) < 0.5 * _held_span(perceived.estimate)
    assert over.any()
    assert np.all(tools[over, 2] - hang >= top + CARRY_CLEARANCE_M + PLACED_TOP_SLACK_M - 0.005)


def test_the_robot_turns_as_the_arm_leaves_rest_and_as_it_folds_where_that_is_clear():
    """Leaving rest, the arm starts out to its exit before the turn away from the table is done, and the robot
    turns back before the arm is at ready (Unfold.leave_at, turn_at); folding is the same in reverse. Both end
    where the plain ones end, each at least 0.5 s sooner (a turn of ~0.95 rad at 1 rad/s overlapped twice). A block
    where the elbow passes midway through the turn-and-leave makes that unfold unclear."""
    with _alone("soap2", seed=1) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        try:
            executor._load_world(executor._planning_state(), executor._homed(cmap))
            unfold = executor._unfold_for("left")
            assert unfold.leave_at < 1.0 and unfold.turn_index < len(unfold.path) - 1
            times = []
            for u in (unfold, dataclasses.replace(unfold, turn_at=-1, leave_at=1.0)):
                t = sim.sim_time_s
                run_steps(executor._leave_rest("left", u))
                np.testing.assert_allclose(sim.robot.arm_joint_values("left"), u.ready, atol=0.03)
                assert abs(sim.robot.world_yaw()) < 0.01
                t1 = sim.sim_time_s
                run_steps(executor._fold("left", u))
                _arm_home(sim, "left")
                times.append((t1 - t, sim.sim_time_s - t1))
            assert times[0][0] < times[1][0] - 0.5 and times[0][1] < times[1][1] - 0.5, times
            planner = executor.planner
            states = planner.turning_configurations("left", [list(REST["left"]), list(unfold.exit)],
                                                    unfold.leave_at * unfold.turn, unfold.turn)
            q, yaw = states[len(states) // 2]
            saved = planner._save("left")
            planner._set("left", list(q))
            with planner.at_yaw(yaw):
                elbow = np.asarray(planner.robot.link_pose("left_elbow_flex_link").position)
            planner._restore("left", saved)
            block = elbow + np.stack(np.meshgrid(*[np.linspace(-0.03, 0.03, 4)] * 3), -1).reshape(-1, 3)
            executor._load_world(executor._planning_state(), executor._homed(np.vstack([cmap[:, :3], block])))
            assert not planner.turning_clear("left", [list(REST["left"]), list(unfold.exit)],
                                             unfold.leave_at * unfold.turn, unfold.turn, executor.world.obstacles)
            assert not planner.unfold_clear("left", unfold, list(REST["left"]), executor.world.obstacles)
        finally:
            executor.close()


def test_an_arm_held_up_by_something_the_map_does_not_show_fails_and_goes_home():
    """A block the camera never saw (put there after the map was made) where the left arm's unfold ends: the pick
    fails with the reason before anything else moves, the arm goes back to rest, nothing is knocked."""
    with _alone("soap2", seed=3) as (sim, target, cmap):
        _unseen_block(sim, (0.05, 0.05, 0.05), (-0.14, 0.41, 0.95))
        out = _execute_once(sim, "soap2", "left", target, LEFT_BOX, cmap)
        assert not out.success and out.failure == "no path", out.message
        assert "left arm was blocked while leaving its rest pose" in out.message
        assert out.knocked == [] and not out.grasped
        _arm_home(sim, "left")


def test_an_arm_left_out_of_rest_is_named_when_the_other_finds_no_way_out():
    """The left arm held short of its rest pose (as an item swept out of a box had held it, --course-fixtures
    layout 29) and in the map's way: the right arm's pick fails before moving, and the reason names the left arm."""
    with _alone("soap2", seed=3) as (sim, target, cmap):
        sim.robot.set_arm_joints("left", [1.68, -0.26, 1.59, -2.15, 0.0, -2.1, 1.15])   # where layout 29's stopped
        out = _execute_once(sim, "soap2", "right", target, RIGHT_BOX, cmap)
        assert not out.success and out.failure == "no path", out.message
        assert "no collision-free way out of its rest pose" in out.message
        assert "the left arm is 1.61 rad from its rest pose" in out.message     # its shoulder lift
        assert not out.grasped and out.knocked == []


def test_settling_stops_once_the_arm_has_stopped_short():
    """An arm that cannot get where it was sent (here: past a joint limit) is waited for until it stops moving,
    not for the whole max_s; one already there is not waited for."""
    with Simulator(seed=0) as sim:
        sim.load_scene(1)
        mover = ArmMover(sim)
        rest = sim.robot.arm_joint_values("left")
        beyond = list(rest)
        beyond[1] += 1.0                                  # the shoulder lift rests 0.05 rad from its limit
        sim.robot.command_arm_joints("left", beyond)
        start = sim.sim_time_s
        run_steps(mover.settle("left", beyond, max_s=2.0))
        assert sim.sim_time_s - start < 0.5
        assert max(abs(a - b) for a, b in zip(sim.robot.arm_joint_values("left"), beyond)) > 0.5
        here = sim.robot.arm_joint_values("left")
        start = sim.sim_time_s
        run_steps(mover.settle("left", here, max_s=2.0))
        assert sim.sim_time_s - start < 0.05


def _turned_scene(spec, yaw):
    """The scene with every fixture and object turned about the robot's axis by yaw (the same workcell, seen by a
    robot whose home heading is yaw)."""
    def turned(pl):
        x, y, z = pl.position
        c, s = math.cos(yaw), math.sin(yaw)
        return dataclasses.replace(pl, position=(c * x - s * y, s * x + c * y, z), yaw=pl.yaw + yaw)
    return dataclasses.replace(spec, fixtures=tuple(turned(f) for f in spec.fixtures),
                               objects=tuple(turned(o) for o in spec.objects))


def test_a_pick_from_another_home_heading_is_the_same_pick_turned():
    """Scene 1 turned by +90 deg round the robot, the robot turned to face it (home_yaw pi/2): soap2 goes into
    the (turned) left box as it does at yaw 0, and the robot ends at its home heading. Perception runs in the
    heading's frame (views.to_heading_frame) so the default crop box applies; everything handed to the executor is
    in the world frame."""
    from pr2_perception.perception.views import to_heading_frame, to_world_frame
    home = math.pi / 2
    spec = _turned_scene(SceneSpec.load(1), home)
    with Simulator(seed=0) as sim:
        sim.load_scene(spec)
        sim.set_world_yaw(home)
        truth = true_surface_centroids(sim, sim.object_names())
        cmap = CollisionMap()
        mover = ArmMover(sim)
        for yaw in LOOK_AROUND_YAWS:
            run_steps(mover.turn(home + yaw, max_velocity=0.5, max_s=6.0))
            cmap.add_surroundings(sim.capture().points, home + yaw)
        run_steps(mover.turn(home, max_velocity=0.5, max_s=6.0))
        result = PerceptionPipeline().run(to_heading_frame(sim.capture().points, home))
        clusters = [to_world_frame(c, home)[:, :3] for c in result.clusters]
        others = [c for c in clusters if np.linalg.norm(c.mean(axis=0) - truth["soap2"]) > 0.05]
        assert len(others) == len(clusters) - 1            # soap2 was seen, and left out of the map
        world_map = np.vstack([cmap.surroundings[:, :3], to_world_frame(result.table, home)[:, :3]] + others)
        c, s = math.cos(home), math.sin(home)
        left_box = (c * LEFT_BOX[0] - s * LEFT_BOX[1], s * LEFT_BOX[0] + c * LEFT_BOX[1], LEFT_BOX[2])
        out = _execute_once(sim, "soap2", "left", tuple(truth["soap2"]), left_box, world_map, home_yaw=home)
        assert out.success, out.message
        assert out.knocked == []
        states = sim.object_states()
        assert in_dropbox(states["soap2"].aabb_min, states["soap2"].aabb_max, states["dropbox_left"].aabb_min,
                          states["dropbox_left"].aabb_max)
        assert abs(sim.robot.world_yaw() - home) < 0.01
        np.testing.assert_allclose(sim.robot.arm_joint_values("left"), REST["left"], atol=0.03)


def test_a_home_yaw_that_is_not_an_angle_fails_without_moving(scene1, scene1_map):
    sim, truth, executor = scene1
    out = executor.execute("soap2", "left", tuple(truth["soap2"]), LEFT_BOX, scene1_map, home_yaw=float("nan"))
    assert not out.success and out.failure == "bad request" and "home_yaw" in out.message
    _arm_home(sim, "left")


def test_rejections_read_as_one_line():
    out = PickPlaceOutcome(False, "", 0.0, rejections={"torso lift": 2, "descent hits map": 5})
    assert out.rejections_text() == "descent hits map 5, torso lift 2"
    assert PickPlaceOutcome(True, "", 0.0).rejections_text() == ""


def test_an_object_lost_in_the_lift_is_a_grasp_that_did_not_hold():
    """Lost going straight up from the grasp, the object falls back where it stood: a grasp failure (the session
    tries it again from a fresh look), not a drop; the arm goes home."""
    with Simulator(seed=0) as sim:
        sim.load_scene(1)
        truth = true_surface_centroids(sim, sim.object_names())
        cmap = perceived_map(sim, truth["soap2"])
        executor = PickPlaceExecutor(sim, planning_budget_s=None)     # tests do not time the planner
        monitor = executor._grip_monitor

        body = sim._body_models["soap2"][0]
        friction = p.getDynamicsInfo(body, -1, physicsClientId=sim.client)[1]

        def slippery(arm):        # once the grip is watched (the lift) the object slides out, and stops once out
            p.changeDynamics(body, -1, lateralFriction=0.0, physicsClientId=sim.client)
            lost = monitor(arm)

            def watch():
                why = lost()
                if why:
                    p.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=sim.client)
                return why
            return watch
        executor._grip_monitor = slippery
        try:
            out = executor.execute("soap2", "left", tuple(truth["soap2"]), LEFT_BOX, cmap)
        finally:
            executor.close()
        assert out.grasped and not out.success and not out.dropped
        assert out.failure == "grasp" and "slipped" in out.message
        states = sim.object_states()
        assert np.hypot(*np.subtract(states["soap2"].position[:2], truth["soap2"][:2])) < 0.1   # on the table
        _arm_home(sim, "left")


@contextlib.contextmanager
def _soap2_beside_soap():
    """soap2 with a soap 1.9 cm off its side: one grasp's fingers come down clear of the soap, the other's on it.
    (the simulator, soap2's true surface centroid, the collision map)"""
    spec = dataclasses.replace(SceneSpec.load(1), objects=(
        Placement(name="soap2", model="soap2", position=(0.46, 0.22, 0.6125), yaw=0.0),
        Placement(name="soap", model="soap", position=(0.46, 0.095, 0.61), yaw=0.0)))
    with Simulator(seed=0) as sim:
        sim.load_scene(spec)
        truth = true_surface_centroids(sim, sim.object_names())
        yield sim, tuple(truth["soap2"]), perceived_map(sim, truth["soap2"])


def _never_holding(executor):
    """Every close of the fingers reads as holding nothing; the openings they closed to, as they come."""
    closes = []
    executor._holding = lambda arm, opening: bool(closes.append(opening)) and False
    return closes


def _planned_grasps(executor, fails):
    """Record the grasps the executor plans motions for; those `fails` picks fail as having no motion."""
    planned, plan_motion = [], executor._plan_motion

    def recording(arm, grasp, *args, **kwargs):
        planned.append(grasp)
        if fails(grasp):
            raise _Abort("no collision-free motion (told so)", "no path")
        return plan_motion(arm, grasp, *args, **kwargs)
    executor._plan_motion = recording
    return planned


def test_a_grasp_that_would_push_a_neighbour_is_not_planned_when_a_clear_one_has_no_motion():
    """The clear grasp having no motion (here: told so), the pick fails with that reason, for the session to try
    again once the neighbour is gone, instead of bringing the other grasp's jaws down on the soap."""
    with _soap2_beside_soap() as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        planned = _planned_grasps(executor, lambda grasp: grasp.collisions == 0)
        out = _execute_once(sim, "soap2", "left", target, LEFT_BOX, cmap, executor=executor)
        assert not out.success and out.failure == "no path" and not out.grasped
        assert "the other grasp would push a neighbour" in out.message, out.message
        assert [g.collisions for g in planned] == [0]
        _arm_home(sim, "left")


def test_a_retry_after_a_skipped_grasp_goes_on_to_the_next_one():
    """The first grasp without a motion, the second tried closes on nothing: the retry does not try the second
    again (no grasp is left)."""
    with _alone("soap2", seed=0) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        first = []
        planned = _planned_grasps(executor, lambda grasp: not first and not first.append(grasp))
        closes = _never_holding(executor)
        out = _execute_once(sim, "soap2", "left", target, LEFT_BOX, cmap, executor=executor)
        assert not out.success and out.failure == "grasp", out.message
        assert len(planned) == 2 and planned[0] is not planned[1] and len(closes) == 1
        _arm_home(sim, "left")


def test_a_retry_grasp_that_would_push_a_neighbour_is_not_tried():
    """When the clear grasp closes on nothing (here: the fingers are told so), the pick fails as a grasp failure,
    for the session to try again later, instead of pushing the soap with the other grasp; the arm goes home."""
    with _soap2_beside_soap() as (sim, target, cmap):
        before = sim.object_states()["soap"].position
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        closes = _never_holding(executor)
        out = _execute_once(sim, "soap2", "left", target, LEFT_BOX, cmap, executor=executor)
        assert not out.success and out.failure == "grasp" and not out.grasped
        assert "the other grasp would push a neighbour" in out.message, out.message
        assert len(closes) == 1 and out.attempts == 1
        assert np.hypot(*np.subtract(sim.object_states()["soap"].position[:2], before[:2])) < 0.005
        _arm_home(sim, "left")


def test_a_held_objects_sweep_reaches_its_corners():
    """A snack box's footprint (0.122 x 0.161 m) held with the tool over its middle: a point 1 mm inside a corner is
    in the sweep of half its span round the tool, not of half its length (which had let it push a book aside)."""
    snacks = SimpleNamespace(width=0.122, length=0.161)
    assert _held_span(snacks) == pytest.approx(math.hypot(0.122, 0.161))
    corner = [[0.0805 - 0.001, 0.061 - 0.001, 0.75]]
    tool = [(0.0, 0.0, 0.9)]
    assert G.held_object_hits(tool, 0.2, 0.5 * _held_span(snacks), corner) == 1
    assert G.held_object_hits(tool, 0.2, 0.5 * snacks.length, corner) == 0
    assert _held_span(SimpleNamespace(width=0.005, length=0.01)) == 0.03      # never a needle


def test_a_release_is_blocked_where_the_held_object_or_the_opening_fingers_meet_a_wall():
    """The release check sees the box's walls in the map: an object let down beside a wall, or fingers opening
    against it, are blocked; the same release in the middle of the box is not."""
    from pr2_perception.sim.pick_place_executor import PickPlaceExecutor as E
    wall = np.array([(0.10, y, z) for y in np.arange(-0.2, 0.2, 0.01) for z in np.arange(0.6, 0.8, 0.01)])
    hang, footprint = 0.08, (0.03, 0.03)               # half across and along the closing direction
    full = 2 * G.FINGER_TRAVEL
    # the object's side 2 cm from the wall (fingers closing along the wall: they open away from nothing)
    assert not E._release_blocked(wall, (0.05, 0.0), math.pi / 2, footprint, full, 0.76, hang, 0.9)
    # the fingers closing towards the wall open into it (0.094 m from the tool each way), not when they open
    # only as far as it takes to let go
    assert E._release_blocked(wall, (0.05, 0.0), 0.0, footprint, full, 0.76, hang, 0.9)
    thin = (0.03, 0.015)
    assert E._release_blocked(wall, (0.01, 0.0), 0.0, thin, full, 0.76, hang, 0.9)
    assert not E._release_blocked(wall, (0.01, 0.0), 0.0, thin, G.opening_for("narrow", 0.03), 0.76, hang, 0.9)
    # the object itself overlaps the wall
    assert E._release_blocked(wall, (0.08, 0.0), math.pi / 2, footprint, full, 0.76, hang, 0.9)
    # above the wall's top everything opens
    assert not E._release_blocked(wall, (0.05, 0.0), 0.0, footprint, full, 0.90, hang, 0.95)
    assert not E._release_blocked(wall, (-0.05, 0.0), 0.0, footprint, full, 0.76, hang, 0.9)
    # a wall the map has only the rim of (its inner face hidden from the camera): the object let down 5.5 cm from
    # it is clear of it, the jaw outside the object comes down on it; not once the object is further in
    rim = wall[wall[:, 2] >= 0.79 - 1e-9]
    narrow = G.opening_for("narrow", 0.03)
    assert E._release_blocked(rim, (0.03, 0.0), 0.0, thin, narrow, 0.70, hang, 0.9)
    assert not E._release_blocked(rim, (0.03, 0.0), math.pi / 2, thin[::-1], narrow, 0.70, hang, 0.9)
    assert not E._release_blocked(rim, (-0.02, 0.0), 0.0, thin, narrow, 0.70, hang, 0.9)


def test_an_object_that_touches_down_on_something_unknown_goes_to_another_slot():
    """Something in the box the executor neither saw nor remembers (an item that toppled after it was let go):
    the biscuit box, lowered into the slot it would take first, touches down on it 14 cm above the box's floor,
    its middle above the rim there; the arm backs up, another slot is planned, and it ends in the box beside it."""
    with _alone("biscuits", seed=2) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        first = _first_plan(executor, sim, cmap, target, "right", RIGHT_BOX)
        assert first.support_z == first.box.inner_floor_z            # planned onto the empty box's floor
        top = first.box.inner_floor_z + 0.14          # the middle 2 cm over the rim (0.12: level with it)
        half_z = (top - first.box.floor_z) / 2
        _unseen_block(sim, (0.05, 0.05, half_z), (*first.box.point_at(*first.slot[:2]), first.box.floor_z + half_z))
        try:
            out = executor.execute("biscuits", "right", target, RIGHT_BOX, cmap)
        finally:
            executor.close()
        assert out.success, out.message
        biscuits = sim.object_states()["biscuits"]
        assert biscuits.aabb_min[2] < top - 0.03                      # not on the block
        remembered = executor._placed[(round(RIGHT_BOX[0], 2), round(RIGHT_BOX[1], 2))]
        assert len(remembered) == 2 and remembered[0][4] > 0.1         # the block, then the biscuits
        _arm_home(sim, "right")


def _record_touches(executor):
    """Wraps the executor's touch monitor: the list it returns gets the tool's height at each touch reported."""
    touch, touched_z = executor._touch_monitor, []

    def touch_monitor(arm):
        monitor = touch(arm)

        def touched():
            why = monitor()
            if why:
                touched_z.append(executor.robot.tool_pose(arm).position[2])
            return why
        return touched
    executor._touch_monitor = touch_monitor
    return touched_z


def test_an_object_that_hangs_from_one_finger_when_it_touches_is_let_go_there():
    """The unknown plate of the test below, and a grip that has failed by the time the biscuit box touches it (the
    fingers' contacts read as one finger on it: what a box held by its top and turned in the jaws gives): it is
    let go there, over the box, rather than carried to another slot or put back."""
    with _alone("biscuits", seed=2) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        box = _first_plan(executor, sim, cmap, target, "right", RIGHT_BOX).box
        _unknown_plate(sim, box)
        hold, touched_z = executor._holding, _record_touches(executor)
        executor._holding = lambda arm, opening=None: False if touched_z else hold(arm, opening)
        try:
            out = executor.execute("biscuits", "right", target, RIGHT_BOX, cmap)
        finally:
            executor.close()
        assert touched_z and "put back" not in out.message and not out.dropped, out.message
        assert len(executor._placed[(round(RIGHT_BOX[0], 2), round(RIGHT_BOX[1], 2))]) == 1   # no other slot
        end = sim.object_states()["biscuits"]
        assert box.contains_xy(end.position[:2])
        _arm_home(sim, "right")


def test_an_object_that_tilts_off_one_finger_only_as_it_touches_something_high_is_not_let_go_there():
    """The unknown plate again, and a grip that reads as one finger on the biscuit box only while the arm is where
    it touched (the box tilting in the jaws as it meets the plate's top; a biscuit box on a book did that and,
    let go there, slid onto the rim), the plate 1 cm over the rim: backed up, both fingers hold it, so it is not let
    go standing out of the box but tried in other slots and put back, as with a firm grip."""
    with _alone("biscuits", seed=2) as (sim, target, cmap):
        start = sim.object_states()["biscuits"].position
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        box = _first_plan(executor, sim, cmap, target, "right", RIGHT_BOX).box
        _unknown_plate(sim, box, over_rim_m=0.01)
        hold, touched_z = executor._holding, _record_touches(executor)

        def holding(arm, opening=None):
            near = touched_z and executor.robot.tool_pose(arm).position[2] < touched_z[-1] + 0.01
            return False if near else hold(arm, opening)
        executor._holding = holding
        try:
            out = executor.execute("biscuits", "right", target, RIGHT_BOX, cmap)
        finally:
            executor.close()
        assert touched_z and not out.success and out.failure == "box full" and "put back" in out.message, out.message
        end = sim.object_states()["biscuits"]
        assert np.hypot(*np.subtract(end.position[:2], start[:2])) < 0.03 and end.aabb_min[2] < 0.63
        _arm_home(sim, "right")


def test_an_object_the_fingers_still_hold_at_the_top_of_the_release_is_let_go_lower_with_a_wider_roll():
    """Fingers that stay where they closed on the object through open_gripper's own rolls (a glue bottle wedged on a
    pad's edge: layouts_bench layout 89), all the way up the release: the arm goes back down, opens fully with the
    wrist rolled UNWEDGE_ROLL_RAD both ways, and the object is left in the box, not carried home."""
    with _alone("soap2", seed=1) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        real_open, wide = executor.mover.open_gripper, []

        def wedged(arm, opening, max_s=1.0, roll_rad=0.2, always_roll=False):
            if roll_rad < UNWEDGE_ROLL_RAD:
                yield from executor.mover.wait(max_s)
                return executor.robot.gripper_opening(arm)
            wide.append(opening)
            return (yield from real_open(arm, opening, max_s=max_s, roll_rad=roll_rad, always_roll=always_roll))
        executor.mover.open_gripper = wedged
        out = _execute_once(sim, "soap2", "left", target, LEFT_BOX, cmap, executor=executor)
        assert wide and out.success and not out.dropped, out.message
        _arm_home(sim, "left")


def test_an_object_the_box_has_no_room_for_is_put_back():
    """A plate the executor does not know of fills the box 1 cm over its rim: every slot tried, the biscuit box
    touches down on it above the rim; it is put back where it was picked, the pick fails as "box full" (not a
    drop), and the arm goes home."""
    with _alone("biscuits", seed=2) as (sim, target, cmap):
        start = sim.object_states()["biscuits"].position
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        box = _first_plan(executor, sim, cmap, target, "right", RIGHT_BOX).box
        _unknown_plate(sim, box, over_rim_m=0.01)
        try:
            out = executor.execute("biscuits", "right", target, RIGHT_BOX, cmap)
        finally:
            executor.close()
        assert not out.success and out.failure == "box full" and not out.dropped, out.message
        assert "put back" in out.message
        end = sim.object_states()["biscuits"]
        assert np.hypot(*np.subtract(end.position[:2], start[:2])) < 0.03 and end.aabb_min[2] < 0.63
        assert out.knocked == []
        _arm_home(sim, "right")


def test_an_object_that_touches_down_below_the_rim_in_every_slot_is_let_go_there_not_put_back():
    """The unknown plate 2 cm under the rim: the biscuit box touches down on it with its middle above the rim in
    every slot tried, but its bottom is inside the box's walls, so the last time it is let go there (a soap carried
    back from such a box slipped out of the jaws on the way: --course-fixtures layout 70). It ends in the box."""
    with _alone("biscuits", seed=2) as (sim, target, cmap):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        box = _first_plan(executor, sim, cmap, target, "right", RIGHT_BOX).box
        _unknown_plate(sim, box, over_rim_m=-0.02)
        touched_z = _record_touches(executor)
        try:
            out = executor.execute("biscuits", "right", target, RIGHT_BOX, cmap)
        finally:
            executor.close()
        assert len(touched_z) >= 2 and "put back" not in out.message and not out.dropped, out.message
        assert out.success, out.message
        end = sim.object_states()["biscuits"]
        assert box.contains_xy(end.position[:2]) and end.aabb_min[2] < box.rim_z
        _arm_home(sim, "right")


@pytest.mark.parametrize("hangs", [True, False])
def test_rising_after_a_release_with_the_object_still_on_a_finger_goes_back_down_to_free_it(hangs):
    """The fingers pulled down by the object's weight as the arm rises from a release (the wrist's force sensor; here
    read as the object would load it until the wrist has been rolled): the arm goes back down to where it let go,
    the wrist rolls both ways with the fingers opening, and it rises again. Nothing on the fingers: one rise, no
    roll."""
    with _alone("soap2", seed=2) as (sim, _, _):
        executor = PickPlaceExecutor(sim, planning_budget_s=None)
        try:
            q = list(REST["left"])
            flex = executor.robot.arm_joint_names("left").index("left_wrist_flex_joint")
            up = [list(q)] + [q[:flex] + [q[flex] + d] + q[flex + 1:] for d in (0.1, 0.2, 0.3)]
            rolled, targets = [], []
            executor._finger_load = lambda arm: -2.0 if hangs and not rolled else 0.0
            opener, follow = executor.mover.open_gripper, executor._follow

            def open_gripper(side, opening, **kwargs):
                rolled.append(kwargs.get("always_roll", False))
                return (yield from opener(side, opening, **kwargs))

            def recording_follow(arm, qs, speed, monitor=None, free=False):
                targets.append(qs[-1])
                return (yield from follow(arm, qs, speed, monitor=monitor, free=free))
            executor.mover.open_gripper, executor._follow = open_gripper, recording_follow
            run_steps(executor._rise_letting_go("left", up, 0, 0.06))
        finally:
            executor.close()
        end = executor.robot.arm_joint_values("left")
        assert np.max(np.abs(np.subtract(end, up[-1]))) < 0.02
        if hangs:
            assert rolled == [True] and targets == [up[-1], up[0], up[-1]]
        else:
            assert rolled == [] and targets == [up[-1]]
