"""The pybullet world: scenes load and settle, every object is seen and rests on the table, the table comes out
flat at 0.61 m, the noise model adds what it should, and the training spawn/capture works."""
import math

import numpy as np
import pytest

p = pytest.importorskip("pybullet")

from pr2_perception.sim.camera import NOISE_BODY, CameraConfig  # noqa: E402
from pr2_perception.sim.world import SceneError, SceneSpec, Simulator, world_path  # noqa: E402

SCENE_OBJECTS = {
    1: ["biscuits", "soap", "soap2"],
    2: ["biscuits", "soap", "book", "soap2", "glue"],
    3: ["sticky_notes", "book", "snacks", "biscuits", "eraser", "soap2", "soap", "glue"],
}
TABLE_TOP_Z = 0.61


@pytest.fixture(scope="module", params=[1, 2, 3], ids=lambda n: f"scene{n}")
def scene(request):
    sim = Simulator(seed=request.param)
    states = sim.load_scene(request.param)
    clean = sim.capture(noise=False)
    yield request.param, sim, states, clean
    sim.close()


def test_scene_has_the_reference_objects(scene):
    num, sim, states, _ = scene
    assert sim.scene.test_scene_num == num
    assert sim.object_names() == SCENE_OBJECTS[num]
    for name in ("table", "side_table_left", "side_table_right", "dropbox_left", "dropbox_right"):
        assert name in states


def test_objects_rest_on_the_table(scene):
    num, sim, states, _ = scene
    sim.step(1.0)  # a further second changes nothing: they are really at rest, not falling slowly
    later = sim.object_states()
    for name in SCENE_OBJECTS[num]:
        bottom = states[name].aabb_min[2]
        assert abs(bottom - TABLE_TOP_Z) < 0.005, f"{name}: bottom at {bottom:.4f}"
        moved = np.linalg.norm(np.subtract(later[name].position, states[name].position))
        assert moved < 0.002, f"{name} still moving ({moved * 1000:.1f} mm in 1 s)"


def test_objects_stay_near_their_reference_pose(scene):
    num, sim, states, _ = scene
    spec = SceneSpec.load(num)
    for pl in spec.objects:
        xy = np.asarray(states[pl.name].position[:2])
        assert np.linalg.norm(xy - pl.position[:2]) < 0.01, f"{pl.name} slid to {xy}"


def test_every_object_is_visible(scene):
    num, sim, states, clean = scene
    counts = {name: int((clean.body == states[name].body).sum()) for name in SCENE_OBJECTS[num]}
    assert all(c > 0 for c in counts.values()), counts


def test_table_top_is_flat_at_0_61(scene):
    _, sim, states, clean = scene
    table = clean.points[clean.body == states["table"].body]
    # the top face only: the front face starts at x = 0.33 and its first rows lie just below the edge
    top = table[(table[:, 2] > TABLE_TOP_Z - 0.01) & (table[:, 0] > 0.335)]
    assert len(top) > 10000
    assert np.median(top[:, 2]) == pytest.approx(TABLE_TOP_Z, abs=0.002)
    assert np.abs(top[:, 2] - TABLE_TOP_Z).max() < 0.002


def test_noise_model_adds_one_point_per_occupied_voxel(scene):
    _, sim, _, _ = scene
    clean = sim.capture(noise=False)  # now: earlier tests stepped the physics, and the robot settles by microns
    noisy = sim.capture(noise=True)
    n_noise = int((noisy.body == NOISE_BODY).sum())
    voxels = np.unique(np.floor(clean.points[:, :3].astype(np.float64) / 0.02).astype(np.int64), axis=0)
    assert n_noise == len(voxels)
    assert len(noisy.points) == len(clean.points) + n_noise
    # the same scene rendered again without stepping: the clean part is identical (deterministic renderer)
    np.testing.assert_array_equal(noisy.points[n_noise:], clean.points)


def test_camera_sees_the_table_from_the_robot_head(scene):
    _, sim, _, clean = scene
    pose = sim.robot.camera_pose()
    np.testing.assert_allclose(pose.position, (0.015, 0.022, 1.38), atol=1e-3)
    assert 0.5 <= np.nanmin(clean.depth_m) and np.nanmax(clean.depth_m) <= 4.5


def test_turning_moves_the_view():
    with Simulator(camera=CameraConfig(width=160, height=120, noise=False)) as sim:
        sim.load_scene(1)
        ahead = sim.capture()
        sim.set_world_yaw(math.pi / 2)
        left = sim.capture()
        box = sim.object_states()["dropbox_left"].body
        # ahead the left dropbox is at the image's left edge; turned left it is in the middle of the image
        ahead_cols = np.nonzero(ahead.segmentation == box)[1]
        left_cols = np.nonzero(left.segmentation == box)[1]
        assert ahead_cols.mean() < 0.15 * 160
        assert abs(left_cols.mean() - 80) < 0.1 * 160
        assert np.median(left.points[:, 1]) > 0.3 > np.median(ahead.points[:, 1])


def test_step_listeners_see_which_robot_links_touch_an_object():
    """Evaluation watching the world (layouts_bench: which arm links touched a dropped object): every step() calls
    the listeners; robot_links_touching names the robot's links in contact with an object, none when apart."""
    with Simulator(camera=CameraConfig(width=160, height=120, noise=False)) as sim:
        sim.load_scene(1)
        calls, seen = [], set()
        sim.step_listeners.append(lambda: (calls.append(1), seen.update(sim.robot_links_touching("soap"))))
        sim.step(0.05)
        assert calls and not seen                       # on the table, away from the robot
        body = sim.object_states()["soap"].body
        elbow = sim.robot.link_pose("left_elbow_flex_link").position
        p.resetBasePositionAndOrientation(body, elbow, (0, 0, 0, 1), physicsClientId=sim.client)
        sim.step(1.0 / 240)
        assert any(name.startswith("left_") for name in seen)
        assert all(name in sim.robot.links or name == "base" for name in seen)


def test_training_spawn_capture_delete():
    with Simulator(floor=False, camera=CameraConfig(width=320, height=240), seed=5) as sim:
        sizes = []
        for _ in range(3):
            body = sim.spawn_model("soap")
            frame = sim.capture_sample()
            on_model = frame.body == body
            assert on_model.sum() > 300
            # alone in view (the robot's base edge aside): nothing else in the object's region
            others = frame.points[(frame.body != body) & (frame.body != NOISE_BODY) & (frame.points[:, 2] > 0.4)]
            assert len(others) == 0
            sizes.append(int(on_model.sum()))
        assert len(set(sizes)) > 1  # random orientations: different views
        sim.delete_model()
        assert sim.training_body is None
        with pytest.raises(RuntimeError):
            sim.capture_sample()


def test_training_orientations_are_seeded():
    def orientations(seed):
        with Simulator(floor=False, camera=CameraConfig(width=64, height=48), seed=seed) as sim:
            out = []
            for _ in range(2):
                sim.spawn_model("glue")
                out.append(p.getBasePositionAndOrientation(sim.training_body, physicsClientId=sim.client)[1])
            return np.array(out)
    np.testing.assert_array_equal(orientations(1), orientations(1))
    assert not np.allclose(orientations(1), orientations(2))


def test_bad_worlds_are_clear_errors(tmp_path):
    with pytest.raises(SceneError, match="no world 'nope'"):
        world_path("nope")
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nobjects:\n  - {name: a, model: soap, position: [0, 0]}\n")
    with pytest.raises(SceneError, match=r"objects\[0\]\.position"):
        SceneSpec.load(str(bad))
    bad.write_text("name: x\nobjects: [{name: a, model: no_such_model, position: [0.6, 0, 0.7]}]\n")
    with Simulator(camera=CameraConfig(width=32, height=24)) as sim:
        with pytest.raises(SceneError, match="no_such_model"):
            sim.load_scene(str(bad))
    bad.write_text("name: [unclosed\n")
    with pytest.raises(SceneError, match="not valid YAML"):
        SceneSpec.load(str(bad))


def test_fixtures_as_the_courses_worlds_have_them(scene):
    """The side tables are the main table's model (top at 0.61), each dropbox stands on one at model yaw 0, as in
    the course's test<n>.world: the boxes' long sides run along x, their rims at 0.805."""
    num, _, states, _ = scene
    spec = SceneSpec.load(num)
    fixtures = {f.name: f for f in spec.fixtures}
    assert {fixtures[n].model for n in ("table", "side_table_left", "side_table_right")} == {"table"}
    for side, y in (("left", 0.71), ("right", -0.71)):
        box = fixtures[f"dropbox_{side}"]
        assert box.model == "dropbox" and box.yaw == 0.0 and box.position == (0.0, y, 0.605) and not box.on_top_of
        lo, hi = states[f"dropbox_{side}"].aabb_min, states[f"dropbox_{side}"].aabb_max
        np.testing.assert_allclose((lo[0], hi[0], hi[2]), (-0.30, 0.30, 0.805), atol=2e-3)
        assert abs(hi[1] - lo[1] - 0.30) < 2e-3 and abs((hi[1] + lo[1]) / 2 - y) < 2e-3
        side_table = states[f"side_table_{side}"]
        assert side_table.aabb_max[2] == pytest.approx(TABLE_TOP_Z, abs=1e-3)
        assert side_table.aabb_max[2] - 0.01 < lo[2] < side_table.aabb_max[2]     # standing on it
