"""The challenge world: the built-in twin_table holds the course's objects on its two tiers, and turning to each
side shows that side's four objects (and none of the other side's)."""
import math

import pytest

from pr2_perception.sim.procedural import TWIN_TIERS_Z
from pr2_perception.sim.world import SceneSpec, Simulator

LEFT = {"biscuits", "book", "eraser", "glue"}
RIGHT = {"snacks", "soap", "soap2", "sticky_notes"}


@pytest.fixture(scope="module")
def challenge():
    sim = Simulator(seed=0)
    states = sim.load_scene("challenge")
    yield sim, states
    sim.close()


def test_objects_rest_on_the_tier_the_course_puts_them_on(challenge):
    _, states = challenge
    spec = SceneSpec.load("challenge")
    for placed in spec.objects:
        tier = min(TWIN_TIERS_Z, key=lambda z: abs(z - placed.position[2]))
        assert states[placed.name].position[2] == pytest.approx(tier, abs=0.01), placed.name
        assert math.dist(states[placed.name].position[:2], placed.position[:2]) < 0.01, placed.name


@pytest.mark.parametrize("yaw, side, other", [(math.pi / 2, LEFT, RIGHT), (-math.pi / 2, RIGHT, LEFT)])
def test_turning_shows_one_side(challenge, yaw, side, other):
    sim, _ = challenge
    sim.set_world_yaw(yaw)
    frame = sim.capture(noise=False)
    states = sim.object_states()
    seen = {name for name in side | other if (frame.body == states[name].body).sum() >= 300}
    assert seen == side
    sim.set_world_yaw(0.0)


def test_facing_one_wing_an_arm_leaves_rest_with_the_other_wing_behind_it_in_the_map(challenge):
    """Both wings in the map (each seen from its heading, as run_challenge keeps them), the robot at home facing the
    left wing: the right arm's usual way out of rest swings its upper arm backwards, into the right wing; it
    unfolds with the robot turned a quarter round more, where the floor behind is open, and every turn and sweep
    of it stays clear of the map."""
    from pr2_perception.manipulation.collision_map import CollisionMap
    from pr2_perception.perception.views import to_heading_frame
    from pr2_perception.sim.motion import _UNFOLDS, ArmPlanner
    from pr2_perception.sim.planning_world import PlanningWorld
    from pr2_perception.sim.robot import REST
    sim, _ = challenge
    cmap = CollisionMap()
    for yaw in (math.pi / 2, -math.pi / 2):
        sim.set_world_yaw(yaw)
        cmap.add_surroundings(sim.capture(noise=False).points, yaw)
    home = math.pi / 2
    sim.set_world_yaw(home)
    state = sim.robot.joint_positions()
    state["world_joint"] = 0.0                  # planned in the home frame, as the executor plans
    world = PlanningWorld()
    try:
        world.sync(state)
        world.set_map(to_heading_frame(cmap.without("nothing")[:, :3], home))
        planner = ArmPlanner(world.robot, world.client)
        unfold = planner.unfold("right", list(REST["right"]), world.obstacles)
        assert unfold is not None
        usual = {-turn for turn, _, _ in _UNFOLDS}
        assert min(abs(unfold.turn - t) for t in usual) > 1.0, unfold.turn
        assert planner.unfold_clear("right", unfold, list(REST["right"]), world.obstacles)
    finally:
        world.close()
        sim.set_world_yaw(0.0)
