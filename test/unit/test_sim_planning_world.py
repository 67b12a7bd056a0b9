"""sim.planning_world: the planner's own pybullet world, the collision map's points as voxels."""
import numpy as np
import pybullet as p
import pytest

from pr2_perception.sim.motion import ARM_CAPSULES, ArmPlanner
from pr2_perception.sim.planning_world import PlanningWorld
from pr2_perception.sim.robot import REST


@pytest.fixture
def world():
    w = PlanningWorld()
    yield w
    w.close()


def test_its_own_client_and_robot(world):
    from pr2_perception.sim.world import Simulator
    with Simulator(floor=False) as sim:
        assert world.client != sim.client and world.robot.client == world.client


def test_every_voxel_counts_however_many(world):
    """pybullet's compound shapes keep only 16 children (measured): each voxel must stand on its own."""
    xs = np.arange(0.4, 2.4, 0.05)                      # 40 voxels in a row, far from the robot
    world.set_map(np.column_stack([xs, np.full(len(xs), 1.5), np.full(len(xs), 0.8)]))
    assert len(world.voxels) == 40
    probe = p.createMultiBody(0, p.createCollisionShape(p.GEOM_SPHERE, radius=0.005,
                                                        physicsClientId=world.client),
                              basePosition=[xs[-1], 1.5, 0.8], physicsClientId=world.client)
    touching = [b for b in world.obstacles if p.getClosestPoints(b, probe, 0.0, physicsClientId=world.client)]
    assert len(touching) == 1


def test_hits_a_link_in_a_voxel_and_not_one_clear_of_it(world):
    tool = np.asarray(world.robot.tool_pose("left").position)
    world.set_map([tool + (0.5, 0.0, 0.0)])
    assert world.robot_hits() is None
    link = world.robot.links["left_gripper_palm_link"]
    palm = np.asarray(p.getLinkState(world.robot.body, link, physicsClientId=world.client)[0])
    world.set_map([tool + (0.5, 0.0, 0.0)], key="same")
    world.set_map([palm + (0.0, 0.0, 0.3)], key="new")   # above the tucked arm, near nothing
    assert world.robot_hits(margin_m=0.0) is None
    # turned so that the left arm meets a voxel placed where its palm will be
    planner = ArmPlanner(world.robot, world.client)
    with planner.at_yaw(0.6):
        turned = np.asarray(p.getLinkState(world.robot.body, link, computeForwardKinematics=True,
                                           physicsClientId=world.client)[0])
    world.set_map([turned], key="turned")
    assert world.robot_hits() is None                     # not where the robot stands now
    with planner.at_yaw(0.6):
        assert world.robot_hits() is not None


def test_self_filter_drops_what_the_robot_stands_in(world):
    """Voxels on the robot (its arm in the map, sensor shadow) and in the base's turning circle are no obstacles."""
    world.sync({n: v for n, v in zip(world.robot.arm_joint_names("left"), REST["left"])})
    elbow = np.asarray(world.robot.link_pose("left_elbow_flex_link").position)
    base_edge = (0.34, 0.0, 0.28)                        # the base's front edge, seen by the camera
    table = (0.5, 0.0, 0.61)
    world.set_map([elbow, base_edge, table])
    assert world.removed_by_self_filter == 2 and len(world.voxels) == 1
    np.testing.assert_allclose(world.voxels[0], table)


def test_points_share_a_voxel_and_bad_points_are_ignored(world):
    world.set_map([[1.0, 1.0, 0.8], [1.005, 1.002, 0.801], [np.nan, 1.0, 0.8], [np.inf, 0, 0]])
    assert len(world.voxels) == 1
    world.set_map(np.zeros((0, 3)))
    assert len(world.voxels) == 0 and len(world.obstacles) == 0


def test_unused_voxels_wait_apart_far_below_the_world(world):
    """Voxel bodies not in the current map are parked far below, each on its own spot: piled on one point, their
    identical boxes make pybullet's broadphase degenerate (creating 8000 took 25 times as long; the challenge
    world's first map, 42 s)."""
    rng = np.random.default_rng(0)
    world.set_map(np.column_stack([rng.uniform(-1, 1, 600), rng.uniform(0.6, 1.5, 600), rng.uniform(0.5, 1, 600)]))
    assert len(world.voxels) > 500
    world.set_map([(1.0, 1.0, 0.8)])
    parked = np.array([p.getBasePositionAndOrientation(b, physicsClientId=world.client)[0]
                       for b in world._bodies[1:]])
    assert (parked[:, 2] < -50).all()
    assert len(np.unique(np.round(parked[:, :2], 3), axis=0)) == len(parked)


def test_open_fingers_meet_what_closed_ones_clear(world):
    """ArmPlanner.at_opening: the planner tests the arm with its fingers open (each 4.5 cm beside the tool when fully
    open), then puts the fingers back as they were."""
    world.sync({n: 0.0 for n in world.robot.arm_joint_names("left")})       # the arm straight ahead
    pose = world.robot.tool_pose("left")
    beside = np.asarray(p.getMatrixFromQuaternion(pose.orientation)).reshape(3, 3)[:, 1]   # the fingers' axis
    world.set_map([np.asarray(pose.position) + 0.065 * beside])
    assert len(world.voxels) == 1                        # not taken for the robot itself
    planner = ArmPlanner(world.robot, world.client)
    assert world.robot_hits() is None
    with planner.at_opening("left", 0.09):
        assert world.robot_hits() is not None
    assert world.robot.gripper_opening("left") == pytest.approx(0.0, abs=1e-6)
    assert world.robot_hits() is None


def test_a_path_of_one_configuration_is_that_configuration(world):
    """ArmPlanner.path_clear on [q] tests q, against the voxels and against a cloud (capsules by choice): one
    configuration had always come out clear."""
    planner = ArmPlanner(world.robot, world.client)
    rest = list(REST["left"])
    elbow = np.asarray(world.robot.link_pose("left_elbow_flex_link").position)
    assert planner.path_clear("left", [rest], cloud=np.tile(elbow, (3, 1)))[0] is False
    assert planner.path_clear("left", [rest], cloud=np.tile(elbow + (0.0, 0.0, 1.0), (3, 1)))[0] is True
    # the elbow lies on the upper arm's and the forearm's capsules, not on the palm's
    assert planner.path_clear("left", [rest], cloud=np.tile(elbow, (3, 1)), capsules=ARM_CAPSULES[2:])[0] is True
