"""Training views lit from a random side (Simulator.training_light_fraction): the world's light is fixed, so a
robot that turns sees faces lit as no view from the front was."""
import numpy as np
import pybullet as p

from pr2_perception.sim.camera import DEFAULT_LIGHT_DIRECTION, random_light_direction
from pr2_perception.sim.world import Simulator


def _view(fraction, seed=3):
    with Simulator(floor=False, training_light_fraction=fraction) as sim:
        rng = np.random.default_rng(seed)
        sim.rng = rng
        body = sim.spawn_model("book", rng=rng)
        orientation = p.getBasePositionAndOrientation(body, physicsClientId=sim.client)[1]
        return orientation, sim._training_light, sim.capture_sample(noise=False)


def test_the_default_light_is_the_renderers_own():
    with Simulator(floor=False) as sim:
        sim.load_scene(1)
        implicit = sim.capture(noise=False).rgb
        explicit = sim.capture(noise=False, light_direction=DEFAULT_LIGHT_DIRECTION).rgb
    assert np.array_equal(implicit, explicit)


def test_a_relit_view_has_the_same_orientation_and_other_colours():
    orientation, light, relit = _view(1.0)
    same_orientation, no_light, plain = _view(0.0)
    assert no_light is None and light is not None
    np.testing.assert_allclose(orientation, same_orientation)
    assert np.array_equal(relit.pixel, plain.pixel)             # the same surface seen
    assert not np.array_equal(relit.rgb, plain.rgb)             # lit otherwise


def test_random_lights_come_from_every_side_and_from_above():
    rng = np.random.default_rng(0)
    lights = np.array([random_light_direction(rng) for _ in range(400)])
    np.testing.assert_allclose(np.linalg.norm(lights, axis=1), 1.0)
    assert (lights[:, 2] > 0.5).all()
    azimuth = np.arctan2(lights[:, 1], lights[:, 0])
    assert np.histogram(azimuth, bins=4, range=(-np.pi, np.pi))[0].min() > 60
