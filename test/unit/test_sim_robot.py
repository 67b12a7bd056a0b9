"""Tests for pr2_perception.sim.robot (the PR2 stand-in URDF and its pybullet wrapper)."""
import math

import numpy as np
import pybullet as p
import pytest

from pr2_perception.manipulation.grasp import GRIPPER_DOWN  # noqa: E402
from pr2_perception.sim.robot import (
    ARM_JOINTS, REST, SIDES, Pr2Standin,
)

CAMERA_XYZ = (0.015, 0.022, 1.38)
CAMERA_PITCH = 0.75
HFOV, WIDTH, HEIGHT = 1.5, 640, 480
TABLE_TOP_Z = 0.61
DROPBOX_Y = {"left": 0.71, "right": -0.71}


@pytest.fixture
def client():
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


@pytest.fixture
def robot(client):
    return Pr2Standin(client)


def _rot(orientation):
    return np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)


def _render_from_camera(robot, client, hfov=HFOV):
    """640x480 segmentation (body, link) from the robot's camera, as the world camera renders it."""
    pose = robot.camera_pose()
    rot = _rot(pose.orientation)
    eye = np.asarray(pose.position)
    view = p.computeViewMatrix(eye.tolist(), (eye + rot[:, 0]).tolist(), rot[:, 2].tolist())
    vfov = 2.0 * math.atan(math.tan(hfov / 2.0) * HEIGHT / WIDTH)
    proj = p.computeProjectionMatrixFOV(math.degrees(vfov), WIDTH / HEIGHT, 0.01, 10.0)
    _, _, _, _, seg = p.getCameraImage(WIDTH, HEIGHT, viewMatrix=view, projectionMatrix=proj,
                                       renderer=p.ER_TINY_RENDERER,
                                       flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX, physicsClientId=client)
    seg = np.asarray(seg, dtype=np.int64).reshape(HEIGHT, WIDTH)
    body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
    link = np.where(seg >= 0, (seg >> 24) - 1, -2)
    return body, link


def _arm_link_indices(robot, side):
    return {i for name, i in robot.links.items() if name.startswith(side + "_")}


# --- URDF structure ------------------------------------------------------------------------------------------
def test_urdf_loads_with_world_root_and_joint_types(robot, client):
    assert p.getBodyInfo(robot.body, physicsClientId=client)[0].decode() == "world"
    assert robot.links["world"] == -1
    wj = robot.joints["world_joint"]
    assert wj.type == "continuous" and wj.child_link == "base_footprint"
    info = p.getJointInfo(robot.body, wj.index, physicsClientId=client)
    assert info[16] == -1 and tuple(info[13]) == (0.0, 0.0, 1.0)          # child of the root, about z
    for name in ("base_link", "torso_lift_link", "head_pan_link", "head_tilt_link", "head_camera_link",
                 "head_camera_optical_frame"):
        assert name in robot.links

    movable = [j for j in robot.joints.values() if j.type != "fixed"]
    assert len(movable) == 1 + 1 + 2 * (7 + 2)                            # world + torso + 2 x (arm + fingers)
    torso = robot.joints["torso_lift_joint"]
    assert torso.type == "prismatic" and torso.lower == 0.0 and 0.1 <= torso.upper <= 0.31     # PR2: 0.31 m
    assert robot.torso_height() == pytest.approx(0.0)
    for side in SIDES:
        names = robot.arm_joint_names(side)
        assert names == [f"{side}_{j}_joint" for j in ARM_JOINTS]
        types = [robot.joints[n].type for n in names]
        assert types == ["revolute", "revolute", "revolute", "revolute", "continuous", "revolute", "continuous"]
        for n in names:
            j = robot.joints[n]
            if j.type == "revolute":
                assert -math.pi * 1.3 < j.lower < j.upper < math.pi * 1.3
            else:
                assert j.lower == -math.inf and j.upper == math.inf
        # a real serial chain: each arm joint's link is the parent of the next joint's link (or of a fixed link
        # that is)
        for a, b in zip(names, names[1:]):
            parent = p.getJointInfo(robot.body, robot.joints[b].index, physicsClientId=client)[16]
            while parent != robot.joints[a].index:
                assert parent >= 0, f"{b} is not downstream of {a}"
                pj = p.getJointInfo(robot.body, parent, physicsClientId=client)
                assert pj[2] == p.JOINT_FIXED, f"{b} and {a} separated by a movable joint"
                parent = pj[16]
        for finger in ("l", "r"):
            j = robot.joints[f"{side}_gripper_{finger}_finger_joint"]
            assert j.type == "prismatic" and j.lower == 0.0 and j.upper == pytest.approx(0.045)
            assert p.getCollisionShapeData(robot.body, j.index, physicsClientId=client), "finger pad collides"
        assert f"{side}_gripper_palm_link" in robot.links and f"{side}_gripper_tool_frame" in robot.links


def test_pr2_like_elbow_and_shoulder_limits(robot):
    for side in SIDES:
        assert robot.joints[f"{side}_elbow_flex_joint"].upper == pytest.approx(0.0)
        assert robot.joints[f"{side}_elbow_flex_joint"].lower < -2.0
        assert robot.joints[f"{side}_shoulder_lift_joint"].lower < 0 < robot.joints[f"{side}_shoulder_lift_joint"].upper
    # the pan ranges mirror each other; each arm swings further outward than inward
    lp, rp = robot.joints["left_shoulder_pan_joint"], robot.joints["right_shoulder_pan_joint"]
    assert lp.lower == pytest.approx(-rp.upper) and lp.upper == pytest.approx(-rp.lower)
    assert lp.upper > 2.0 and lp.lower > -1.0


def test_shoulders_and_link_lengths(robot):
    for side, sign in (("left", 1), ("right", -1)):
        robot.set_arm_joints(side, [0.0] * 7)
        pan = np.asarray(robot.link_pose(f"{side}_shoulder_pan_link").position)
        assert abs(pan[0]) < 0.06 and pan[1] == pytest.approx(sign * 0.188, abs=1e-6) and 0.75 <= pan[2] <= 0.8
        elbow = np.asarray(robot.link_pose(f"{side}_elbow_flex_link").position)
        wrist = np.asarray(robot.link_pose(f"{side}_wrist_flex_link").position)
        tool = np.asarray(robot.link_pose(f"{side}_gripper_tool_frame").position)
        lift = np.asarray(robot.link_pose(f"{side}_shoulder_lift_link").position)
        assert np.linalg.norm(elbow - lift) == pytest.approx(0.4, abs=1e-6)
        assert np.linalg.norm(wrist - elbow) == pytest.approx(0.321, abs=1e-6)
        assert np.linalg.norm(tool - wrist) == pytest.approx(0.18, abs=1e-6)


def test_masses_and_inertias_plausible(robot, client):
    total = p.getDynamicsInfo(robot.body, -1, physicsClientId=client)[0]
    for name, idx in robot.links.items():
        if idx < 0:
            continue
        mass, _, inertia = p.getDynamicsInfo(robot.body, idx, physicsClientId=client)[:3]
        assert mass > 0 and all(v > 0 for v in inertia), name
        total += mass
        if p.getCollisionShapeData(robot.body, idx, physicsClientId=client):
            assert mass >= 0.05, name
    assert 150 < total < 300                                          # the real PR2 is ~220 kg


# --- camera ----------------------------------------------------------------------------------------------------
def test_camera_pose_at_yaw_zero(robot):
    pose = robot.camera_pose()
    np.testing.assert_allclose(pose.position, CAMERA_XYZ, atol=1e-3)
    rot = _rot(pose.orientation)
    np.testing.assert_allclose(rot[:, 0], (math.cos(CAMERA_PITCH), 0.0, -math.sin(CAMERA_PITCH)), atol=1e-3)
    np.testing.assert_allclose(rot[:, 1], (0.0, 1.0, 0.0), atol=1e-3)          # no roll: y stays horizontal


def test_optical_frame_convention(robot):
    cam = _rot(robot.camera_pose().orientation)
    opt = _rot(robot.link_pose("head_camera_optical_frame").orientation)
    np.testing.assert_allclose(robot.link_pose("head_camera_optical_frame").position, CAMERA_XYZ, atol=1e-3)
    np.testing.assert_allclose(opt[:, 2], cam[:, 0], atol=1e-5)     # z forward
    np.testing.assert_allclose(opt[:, 0], -cam[:, 1], atol=1e-5)    # x right
    np.testing.assert_allclose(opt[:, 1], -cam[:, 2], atol=1e-5)    # y down


def test_world_yaw_turns_camera_about_world_z(robot):
    robot.set_world_yaw(math.pi / 2)
    assert robot.world_yaw() == pytest.approx(math.pi / 2)
    pose = robot.camera_pose()
    np.testing.assert_allclose(pose.position, (-CAMERA_XYZ[1], CAMERA_XYZ[0], CAMERA_XYZ[2]), atol=1e-3)
    np.testing.assert_allclose(_rot(pose.orientation)[:, 0],
                               (0.0, math.cos(CAMERA_PITCH), -math.sin(CAMERA_PITCH)), atol=1e-3)
    robot.set_world_yaw(-math.pi / 2)
    np.testing.assert_allclose(_rot(robot.camera_pose().orientation)[:, 0],
                               (0.0, -math.cos(CAMERA_PITCH), -math.sin(CAMERA_PITCH)), atol=1e-3)


def test_base_position_offsets_everything(client):
    robot = Pr2Standin(client, base_position=(1.0, -2.0, 0.0))
    np.testing.assert_allclose(robot.camera_pose().position, (1.015, -1.978, 1.38), atol=1e-3)


def test_command_world_yaw_turns_smoothly_and_holds_arms(robot, client):
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    robot.command_world_yaw(math.pi / 2, max_velocity=0.5)
    yaws = []
    for _ in range(240 * 5):
        p.stepSimulation(physicsClientId=client)
        yaws.append(robot.world_yaw())
    steps = np.diff(yaws) * 240.0
    assert steps.max() <= 0.5 * 1.05                                 # respects the velocity limit
    assert yaws[240] < 0.6                                           # still turning after 1 s: not a teleport
    assert robot.world_yaw() == pytest.approx(math.pi / 2, abs=0.01)
    for side in SIDES:
        np.testing.assert_allclose(robot.arm_joint_values(side), REST[side], atol=0.05)


# --- rest pose ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("hfov", [HFOV, HFOV + 0.1])               # + 0.1 rad: the arms clear the view with margin
def test_rest_pose_arms_not_in_camera_view(robot, client, hfov):
    body, link = _render_from_camera(robot, client, hfov)
    mine = body == robot.body
    arm_links = _arm_link_indices(robot, "left") | _arm_link_indices(robot, "right")
    seen = set(np.unique(link[mine]).tolist())
    assert not seen & arm_links, f"arm links in view: {sorted(seen & arm_links)}"
    # the robot's own body shows up only as a strip of the base's front edge at the bottom of the image
    assert mine.mean() < 0.12
    assert seen <= {robot.links["base_link"]}
    rows = np.nonzero(mine.any(axis=1))[0]
    assert rows.size == 0 or rows.min() > HEIGHT * 0.8


def test_rest_pose_clear_of_body_and_compact(robot, client):
    body_links = [robot.links[n] for n in ("world", "base_link", "torso_lift_link", "head_pan_link",
                                           "head_tilt_link", "head_camera_link")]
    for side in SIDES:
        np.testing.assert_allclose(robot.arm_joint_values(side), REST[side], atol=1e-9)
        for name, idx in robot.links.items():
            if not name.startswith(side + "_") or name.endswith("shoulder_pan_link"):
                continue   # the pan link is mounted on the torso: adjacent by construction
            for other in body_links + sorted(_arm_link_indices(robot, "right" if side == "left" else "left")):
                close = p.getClosestPoints(robot.body, robot.body, 0.01, linkIndexA=idx, linkIndexB=other,
                                           physicsClientId=client)
                assert not close, f"{name} within 1 cm of link {other}"
            lo, hi = p.getAABB(robot.body, idx, physicsClientId=client)
            if p.getCollisionShapeData(robot.body, idx, physicsClientId=client):
                assert lo[2] > 0.3                                        # above the base top, off the floor
                # inside the base's own turning circle (+ a little for AABB slack): turning in place can't sweep
                # the tucked arms into the side tables
                corners = [(x, y) for x in (lo[0], hi[0]) for y in (lo[1], hi[1])]
                assert max(math.hypot(x, y) for x, y in corners) < 0.55, name


def test_rest_pose_holds_under_gravity(robot, client):
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    for _ in range(240):                                           # 1 s at pybullet's default 240 Hz
        p.stepSimulation(physicsClientId=client)
    for side in SIDES:
        np.testing.assert_allclose(robot.arm_joint_values(side), REST[side], atol=0.05)
        assert robot.gripper_opening(side) == pytest.approx(0.0, abs=1e-3)
    assert robot.world_yaw() == pytest.approx(0.0, abs=1e-3)


def test_set_arm_rest_after_moving(robot):
    robot.set_arm_joints("left", [0.1] * 7)
    robot.set_arm_rest()
    np.testing.assert_allclose(robot.arm_joint_values("left"), REST["left"], atol=1e-9)


# --- gripper ------------------------------------------------------------------------------------------------------
def test_gripper_opening_and_pads(robot):
    for side in SIDES:
        robot.set_gripper(side, 0.09)
        assert robot.gripper_opening(side) == pytest.approx(0.09)
        lpad = np.asarray(robot.link_pose(f"{side}_gripper_l_finger_link").position)
        rpad = np.asarray(robot.link_pose(f"{side}_gripper_r_finger_link").position)
        assert np.linalg.norm(lpad - rpad) == pytest.approx(0.09, abs=1e-6)
        tool = np.asarray(robot.link_pose(f"{side}_gripper_tool_frame").position)
        assert np.linalg.norm(tool - (lpad + rpad) / 2) == pytest.approx(0.04, abs=1e-6)  # between the pads
        robot.set_gripper(side, 0.5)
        assert robot.gripper_opening(side) == pytest.approx(0.09)       # clamped
        robot.set_gripper(side, 0.0)
        assert robot.gripper_opening(side) == pytest.approx(0.0)


def test_joint_positions_cover_every_movable_joint(robot):
    pos = robot.joint_positions()
    assert set(pos) == {n for n, j in robot.joints.items() if j.type != "fixed"}
    assert pos["world_joint"] == pytest.approx(0.0)
    assert [pos[n] for n in robot.arm_joint_names("right")] == pytest.approx(list(REST["right"]))


def test_bad_side_rejected(robot):
    with pytest.raises(ValueError):
        robot.arm_joint_names("middle")
    with pytest.raises(ValueError):
        robot.set_arm_joints("left", [0.0] * 6)


# --- inverse kinematics ---------------------------------------------------------------------------------------------
TABLE_POINTS = [(0.40, 0.10, 0.70), (0.50, 0.30, 0.65), (0.60, 0.00, 0.75), (0.70, 0.20, 0.70),
                (0.45, 0.40, 0.72), (0.55, -0.10, 0.68)]          # left arm; y mirrored for the right


def _check_solution(robot, side, q, target, down=True):
    assert q is not None, f"{side} arm: no IK solution for {target}"
    assert len(q) == 7
    for n, v in zip(robot.arm_joint_names(side), q):
        j = robot.joints[n]
        assert j.lower - 1e-9 <= v <= j.upper + 1e-9, n
    robot.set_arm_joints(side, q)
    tool = robot.link_pose(f"{side}_gripper_tool_frame")
    err = np.linalg.norm(np.subtract(tool.position, target))
    assert err < 0.01, f"{side} arm: {err * 1000:.1f} mm from {target}"
    if down:
        np.testing.assert_allclose(_rot(tool.orientation)[:, 0], (0, 0, -1), atol=0.05)   # approach axis down
    return err


@pytest.mark.parametrize("side", SIDES)
def test_ik_reaches_over_table_pointing_down(robot, side):
    sign = 1.0 if side == "left" else -1.0
    rest = robot.arm_joint_values(side)
    for x, y, z in TABLE_POINTS:
        target = (x, sign * y, z)
        assert 0.33 <= x <= 0.87 and abs(y) <= 0.455 and z > TABLE_TOP_Z
        q = robot.solve_ik(side, target, GRIPPER_DOWN)
        _check_solution(robot, side, q, target)
        robot.set_arm_joints(side, rest)


@pytest.mark.parametrize("side", SIDES)
@pytest.mark.parametrize("z", [0.8, 0.9])
def test_ik_reaches_above_own_dropbox(robot, side, z):
    target = (0.0, DROPBOX_Y[side], z)
    _check_solution(robot, side, robot.solve_ik(side, target, GRIPPER_DOWN), target)
    robot.set_arm_rest()
    _check_solution(robot, side, robot.solve_ik(side, target), target, down=False)     # position only


def test_ik_unreachable_returns_none(robot):
    for side in SIDES:
        assert robot.solve_ik(side, (3.0, 0.0, 0.7)) is None
        assert robot.solve_ik(side, (3.0, 0.0, 0.7), GRIPPER_DOWN) is None
    # within the raw reach radius but not with the gripper pointing down (far table corner, other side)
    assert robot.solve_ik("left", (0.87, -0.455, 0.65), GRIPPER_DOWN) is None


def test_ik_leaves_robot_state_untouched(robot):
    before = robot.joint_positions()
    assert robot.solve_ik("left", (0.5, 0.1, 0.7), GRIPPER_DOWN) is not None
    assert robot.solve_ik("right", (5.0, 0.0, 0.0)) is None
    assert robot.joint_positions() == pytest.approx(before, abs=1e-12)


def test_commanded_ik_solution_is_reached_under_gravity(robot, client):
    """The motors are strong enough to carry an outstretched arm (no counterbalance spring in the sim)."""
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    target = (0.7, -0.05, 0.7)
    q = robot.solve_ik("right", target, GRIPPER_DOWN)
    assert q is not None
    robot.command_arm_joints("right", q)
    for _ in range(240 * 3):
        p.stepSimulation(physicsClientId=client)
    np.testing.assert_allclose(robot.arm_joint_values("right"), q, atol=0.02)
    assert np.linalg.norm(np.subtract(robot.link_pose("right_gripper_tool_frame").position, target)) < 0.01
    np.testing.assert_allclose(robot.arm_joint_values("left"), REST["left"], atol=0.05)


def test_ik_targets_are_world_frame_after_turning(client):
    """Targets are world coordinates: after moving the base and turning 90 deg, a point 0.5 m ahead is reached."""
    robot = Pr2Standin(client, base_position=(0.3, -0.2, 0.0))
    robot.set_world_yaw(math.pi / 2)
    target = (0.3 - 0.1, -0.2 + 0.5, 0.7)            # robot frame (0.5, 0.1, 0.7), robot now facing +y
    _check_solution(robot, "left", robot.solve_ik("left", target, GRIPPER_DOWN), target)
    assert robot.world_yaw() == pytest.approx(math.pi / 2)


def _self_contacts(robot, client):
    name = {i: n for n, i in robot.links.items()}
    return {(name[c[3]], name[c[4]]) for c in p.getContactPoints(robot.body, robot.body, physicsClientId=client)}


def test_self_collision_option(client):
    """Off by default; on, the tucked arms are contact-free and hold, and an arm pushed into the base collides."""
    robot = Pr2Standin(client, self_collision=True)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    for _ in range(240):
        p.stepSimulation(physicsClientId=client)
    assert _self_contacts(robot, client) == set()
    for side in SIDES:
        np.testing.assert_allclose(robot.arm_joint_values(side), REST[side], atol=0.05)
    robot.set_arm_joints("left", [0.0, 1.39, 0.0, 0.0, 0.0, 0.0, 0.0])    # hanging straight down into the base
    p.stepSimulation(physicsClientId=client)
    assert any("base_link" in pair for pair in _self_contacts(robot, client))


def test_no_self_collision_by_default(robot, client):
    robot.set_arm_joints("left", [0.0, 1.39, 0.0, 0.0, 0.0, 0.0, 0.0])
    p.stepSimulation(physicsClientId=client)
    assert _self_contacts(robot, client) == set()


# --- the torso lift, and the rest pose among the course's fixtures ---------------------------------------------------
def test_torso_lifts_holds_and_comes_back(robot, client):
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    camera = np.asarray(robot.camera_pose().position)
    robot.command_torso(0.15)
    for _ in range(240):
        p.stepSimulation(physicsClientId=client)
    assert 0.02 < robot.torso_height() < 0.15                       # rising at its velocity limit, not a jump
    for _ in range(240 * 4):
        p.stepSimulation(physicsClientId=client)
    assert robot.torso_height() == pytest.approx(0.15, abs=0.003)
    np.testing.assert_allclose(np.asarray(robot.camera_pose().position) - camera, (0, 0, 0.15), atol=0.004)
    for side in SIDES:
        np.testing.assert_allclose(robot.arm_joint_values(side), REST[side], atol=0.05)
    robot.set_torso(0.0)
    np.testing.assert_allclose(robot.camera_pose().position, CAMERA_XYZ, atol=1e-3)


def test_rest_pose_clear_of_the_course_fixtures_turning_and_lifting():
    """Tucked, both arms stay clear of the course's tables turning in place as far as the look-around goes
    (+-1.0 rad) and with the torso lifted as far as a carry does (0.2 m)."""
    from pr2_perception.sim.world import Simulator
    with Simulator(floor=False) as sim:
        states = sim.load_scene(1)
        fixtures = [s.body for n, s in states.items() if n not in sim.object_names()]
        r = sim.robot

        def clearance():
            return min(c[8] for b in fixtures for c in p.getClosestPoints(r.body, b, 0.3, physicsClientId=sim.client))
        for yaw in np.linspace(-1.0, 1.0, 11):
            r.set_world_yaw(yaw)
            assert clearance() > 0.05, f"yaw {yaw:.2f}"
        r.set_world_yaw(0.0)
        for height in (0.1, 0.2):
            r.set_torso(height)
            assert clearance() > 0.02, f"torso {height}"
