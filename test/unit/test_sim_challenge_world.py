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
