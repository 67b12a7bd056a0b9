"""Tests for pr2_perception.sim.motion.ArmMover.open_gripper, on a stand-in robot whose fingers jam: a real jam (a
mesh edge wedged on the pads' edges) is a contact-solver state that no small scene reproduces on demand; and for
ArmMover.follow_turning (the arm moving as the robot turns), on one whose joints and base go where they are told."""
import numpy as np
import pytest

from pr2_perception.sim.motion import WRIST_UNJAM_ROLL_RAD, ArmMover, run_steps, turn_schedule
from pr2_perception.sim.robot import ARM_JOINTS

ROLL = ARM_JOINTS.index("wrist_roll")


class FingersRobot:
    """Arm joints that go where they are told; fingers that open at 0.1 m/s up to `block_at` (a neighbour in the
    way), or not at all while jammed. Jammed fingers come free once the wrist has rolled `frees_at_rad` (signed)
    from where it was (None: never)."""

    def __init__(self, opening=0.04, jammed=False, frees_at_rad=0.15, block_at=1.0):
        self.q = [0.1 * k for k in range(len(ARM_JOINTS))]
        self.roll0 = self.q[ROLL]
        self.opening, self.target = opening, opening
        self.jammed, self.frees_at_rad, self.block_at = jammed, frees_at_rad, block_at
        self._max_velocity = {n: 1.0 for n in self.arm_joint_names("left")}
        self.rolls = []

    def arm_joint_names(self, side):
        return [f"{side}_{j}_joint" for j in ARM_JOINTS]

    def arm_joint_values(self, side):
        return list(self.q)

    def command_arm_joints(self, side, values):
        self.q = list(values)
        self.rolls.append(self.q[ROLL] - self.roll0)

    def command_gripper(self, side, opening):
        self.target = opening

    def gripper_opening(self, side):
        return self.opening

    def step(self, seconds):
        if self.jammed and self.frees_at_rad is not None and (self.q[ROLL] - self.roll0) / self.frees_at_rad >= 1.0:
            self.jammed = False
        if not self.jammed:
            self.opening = min(self.target, self.block_at, self.opening + 0.1 * seconds)


class Sim:
    def __init__(self, robot):
        self.robot = robot

    def step(self, seconds):
        self.robot.step(seconds)


def _open(robot, opening=0.07):
    return run_steps(ArmMover(Sim(robot)).open_gripper("left", opening, max_s=0.6))


def test_fingers_that_open_leave_the_wrist_alone():
    robot = FingersRobot()
    assert _open(robot) == pytest.approx(0.07, abs=0.002)
    assert robot.rolls == []


def test_jammed_fingers_are_freed_by_rolling_the_wrist():
    robot = FingersRobot(jammed=True)
    assert _open(robot) == pytest.approx(0.07, abs=0.002)
    assert max(robot.rolls) == pytest.approx(WRIST_UNJAM_ROLL_RAD)
    assert min(robot.rolls) >= 0.0                      # freed by the first roll: no second one


def test_fingers_freed_only_by_the_other_roll_get_it():
    robot = FingersRobot(jammed=True, frees_at_rad=-0.15)
    assert _open(robot) == pytest.approx(0.07, abs=0.002)
    assert min(robot.rolls) == pytest.approx(-WRIST_UNJAM_ROLL_RAD)


def test_fingers_that_stay_jammed_give_the_opening_they_have():
    robot = FingersRobot(jammed=True, frees_at_rad=None)
    assert _open(robot) == pytest.approx(0.04)
    assert max(robot.rolls) == pytest.approx(WRIST_UNJAM_ROLL_RAD)
    assert min(robot.rolls) == pytest.approx(-WRIST_UNJAM_ROLL_RAD)


def test_fingers_stopped_by_a_neighbour_are_not_jammed():
    """Fingers that opened some way and then met something (an item already in the box) are the caller's to
    handle (it lets go higher up): rolling there would sweep the neighbour."""
    robot = FingersRobot(block_at=0.05)
    assert _open(robot) == pytest.approx(0.05)
    assert robot.rolls == []


class TurningRobot(FingersRobot):
    """Joints and base that are where they were last told to be (each tick's commands recorded)."""

    def __init__(self):
        super().__init__()
        self.yaw, self.ticks = 0.0, []

    def command_world_yaw(self, yaw_rad, max_velocity=0.5):
        self.yaw = yaw_rad

    def world_yaw(self):
        return self.yaw

    def step(self, seconds):
        self.ticks.append((list(self.q), self.yaw))


def test_a_turn_is_spread_over_an_arm_motion_in_proportion_to_each_segments_time():
    vmax = np.array([1.0, 2.0])
    # 0.2 s (joint 0 at 1 rad/s), then 0.6 s (joint 1: 1.2 rad at 2 rad/s), then no time at all
    qs = [[0.0, 0.0], [0.2, 0.1], [0.2, 1.3], [0.2, 1.3]]
    assert turn_schedule(qs, vmax, 1.0, 0.2) == pytest.approx([1.0, 0.8, 0.2, 0.2])
    assert turn_schedule([[0.0, 0.0], [0.0, 0.0]], vmax, 1.0, 0.2) == pytest.approx([1.0, 0.2])


def test_following_while_turning_ends_both_together_and_turns_no_faster_than_asked():
    robot = TurningRobot()
    start = list(robot.q)
    end = [q + 0.3 for q in start]                    # 0.3 s at 1 rad/s: the 0.9 rad turn takes longer
    mover = ArmMover(Sim(robot), speed_fraction=1.0)
    assert run_steps(mover.follow_turning("left", [start, end], 0.9, 0.0, max_turn_rad_s=1.0))
    assert robot.q == pytest.approx(end) and robot.yaw == pytest.approx(0.0)
    yaws = np.array([yaw for _, yaw in robot.ticks])
    rate = np.abs(np.diff(np.concatenate([[0.9], yaws]))) / ArmMover.CONTROL_DT
    assert rate.max() <= 1.0 + 1e-6 and len(robot.ticks) * ArmMover.CONTROL_DT == pytest.approx(0.9, abs=0.05)
    # the arm's joints and the base move in step: halfway through the turn, the arm is halfway
    q, yaw = robot.ticks[len(robot.ticks) // 2 - 1]
    assert (q[0] - start[0]) / 0.3 == pytest.approx((0.9 - yaw) / 0.9, abs=0.05)
