"""The pybullet world: a Simulator that owns its client, the PR2 stand-in, the model library and the RGBD camera,
loads scene descriptions (config/worlds/*.yaml) and captures clouds.

Ground truth (which body each point came from, object poses) is exposed for tests and evaluation only; nothing in
the perception path reads it.
"""
import dataclasses
import logging
import math
import os
from dataclasses import dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np
import pybullet as p

from ..head_camera import TRAINING_POSITION
from ..resources import worlds_dir
from ..validation import Checked, InputError, spec
from ..yaml_file import read_yaml
from .camera import RgbdCamera, RgbdFrame, random_light_direction
from .camera_config import CameraConfig
from .models import ModelLibrary, model_pose
from .robot import Pr2Standin

FLOOR_RGBA = (0.5, 0.5, 0.5, 1.0)
# Half the training views lit from a random side: the world's light is fixed, so a robot that turns (the challenge
# world) sees faces lit as no view from the front ever was (measured: the book 2x the colour novelty threshold).
TRAINING_LIGHT_FRACTION = 0.5


class SceneError(InputError):
    """A scene file that cannot be read or describes an impossible scene; the message names the file/key."""


@dataclass(frozen=True)
class Placement(Checked):
    """A model placed in the world: its model origin at `position`, turned by roll, pitch, yaw (radians)."""
    error = SceneError

    name: str = spec(nonempty=True)
    model: str = spec(nonempty=True)
    position: Tuple[float, float, float] = spec()
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    on_top_of: Optional[str] = None  # fixtures only: stand on that fixture (position z is then an offset)

    @property
    def rpy(self):
        return (self.roll, self.pitch, self.yaw)

    @property
    def orientation(self):
        return p.getQuaternionFromEuler(self.rpy)

    @classmethod
    def from_dict(cls, data, key="", complete=False):
        """The model defaults to the name (`{name: soap, position: [...]}`); `name` to the model."""
        if isinstance(data, dict) and ("model" in data) != ("name" in data):
            data = dict(data, **{"name" if "model" in data else "model": data.get("model", data.get("name"))})
        return super().from_dict(data, key, complete)


@dataclass(frozen=True)
class SceneSpec(Checked):
    error = SceneError

    name: str = spec(nonempty=True)
    test_scene_num: Optional[int] = spec(None, ge=1)
    fixtures: Tuple[Placement, ...] = ()
    objects: Tuple[Placement, ...] = ()
    path: Optional[str] = None

    def check(self):
        names = [pl.name for pl in self.fixtures + self.objects]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SceneError(f"name {dup[0]!r} is used twice")
        fixture_names = {f.name for f in self.fixtures}
        for i, f in enumerate(self.fixtures):
            if f.on_top_of is not None and f.on_top_of not in fixture_names:
                raise SceneError(f"fixtures[{i}].on_top_of = {f.on_top_of!r}: no fixture of that name")
        for i, o in enumerate(self.objects):
            if o.on_top_of is not None:
                raise SceneError(f"objects[{i}].on_top_of = {o.on_top_of!r}: only fixtures stand on fixtures")

    @classmethod
    def load(cls, name_or_path):
        """A scene by name (`test1`, `1`) from config/worlds/, by path to a YAML file, or `layout_<seed>`: that
        seed's random layout (sim.layouts, built-in object sizes)."""
        from .layouts import layout_from_name   # here: layouts builds on this module
        layout = layout_from_name(name_or_path)
        if layout is not None:
            return layout.scene
        path = world_path(name_or_path)
        data = read_yaml(path, SceneError, "world")
        try:
            if not isinstance(data, dict):
                raise SceneError("expected a mapping with name, fixtures and objects")
            if "path" in data:
                raise SceneError("unknown key path")
            data = dict(data, path=path)
            data.setdefault("name", os.path.splitext(os.path.basename(path))[0])
            for key in ("fixtures", "objects"):   # `objects:` with nothing under it is an empty list
                if data.get(key) is None:
                    data[key] = ()
            return cls.from_dict(data)
        except SceneError as exc:
            raise SceneError(f"{path}: {exc}") from None


def world_path(name_or_path):
    """Resolve `test1`, `1`, `test1.yaml` (in config/worlds/) or a path to an existing scene file."""
    name = str(name_or_path)
    candidates = [name]
    folder = worlds_dir()
    if os.path.sep not in name:
        stem = f"test{name}" if name.isdigit() else name
        candidates += [os.path.join(folder, stem), os.path.join(folder, stem + ".yaml")]
    for c in candidates:
        if os.path.isfile(c):
            return os.path.abspath(c)
    known = sorted(os.path.splitext(f)[0] for f in os.listdir(folder)) if os.path.isdir(folder) else []
    raise SceneError(f"no world {name_or_path!r}: not a file, and not one of {', '.join(known)} in {folder}")


@dataclass(frozen=True)
class BodyState:
    name: str
    model: str
    body: int
    position: Tuple[float, float, float]
    orientation: Tuple[float, float, float, float]
    aabb_min: Tuple[float, float, float]
    aabb_max: Tuple[float, float, float]


class Simulator:
    """One pybullet DIRECT client with gravity, a floor, the robot, and whatever scene is loaded.

    models_dirs: user model libraries searched before the built-in one. seed: drives the sensor noise and the
    training orientations. training_light_fraction: the share of training views (spawn_model) lit from a random
    side instead of the world's light. Use as a context manager, or call close().
    """

    def __init__(self, models_dirs=(), camera: Optional[CameraConfig] = None, seed=0, time_step_s=1.0 / 240.0,
                 floor=True, logger=None, cache_dir=None, training_light_fraction=TRAINING_LIGHT_FRACTION):
        self.log = logger or logging.getLogger(__name__)
        self.client = p.connect(p.DIRECT)
        try:
            p.setGravity(0, 0, -9.81, physicsClientId=self.client)
            p.setTimeStep(time_step_s, physicsClientId=self.client)
            self.time_step_s = time_step_s
            self.sim_time_s = 0.0
            self.rng = np.random.default_rng(seed)
            self.library = ModelLibrary(models_dirs, cache_dir=cache_dir, logger=self.log)
            self.camera = RgbdCamera(camera)
            self.floor = self._make_floor() if floor else None
            self.robot = Pr2Standin(self.client)
            self.bodies: Dict[str, BodyState] = {}
            self._body_models: Dict[str, Tuple[int, str]] = {}
            self.scene: Optional[SceneSpec] = None
            self.training_body: Optional[int] = None
            self.training_light_fraction = float(training_light_fraction)
            self._training_light = None
            self.step_listeners: List = []      # called after every step(): evaluation watching the world
        except Exception:
            p.disconnect(self.client)
            raise

    # --- lifecycle ---

    def close(self):
        if self.client is not None:
            p.disconnect(self.client)
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _make_floor(self):
        half = [5.0, 5.0, 0.05]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=FLOOR_RGBA, physicsClientId=self.client)
        return p.createMultiBody(0, col, vis, basePosition=[0, 0, -0.05], physicsClientId=self.client)

    # --- scenes ---

    def load_scene(self, scene, settle=True) -> Dict[str, BodyState]:
        """Spawn a scene (SceneSpec, name or path): fixtures fixed, objects dynamic, then let them settle."""
        spec = scene if isinstance(scene, SceneSpec) else SceneSpec.load(scene)
        missing = sorted({pl.model for pl in spec.fixtures + spec.objects} - set(self.library.names()))
        if missing:
            raise SceneError(f"{spec.path or spec.name}: model {missing[0]!r} is in no model library "
                             f"({', '.join(self.library.paths)})")
        for pl in spec.fixtures:
            position = pl.position
            if pl.on_top_of is not None:  # stand on the support's top face, wherever its model puts it
                top = p.getAABB(self._body_models[pl.on_top_of][0], physicsClientId=self.client)[1][2]
                position = (position[0], position[1], top + position[2])
            self._spawn(pl.name, pl.model, position, pl.orientation, fixed=True)
        for pl in spec.objects:
            self._spawn(pl.name, pl.model, pl.position, pl.orientation, fixed=False)
        self.scene = spec
        if settle:
            self.settle()
        return self.object_states()

    def _spawn(self, name, model, position, orientation, fixed):
        body = self.library.spawn(self.client, model, position, orientation, fixed=fixed)
        self._body_models[name] = (body, model)
        return body

    def settle(self, max_time_s=3.0, linear_tol=2e-3, angular_tol=2e-2):
        """Step until every dynamic object is at rest (or max_time_s); returns the simulated seconds used."""
        dynamic = [b for name, (b, _) in self._body_models.items()
                   if p.getBodyInfo(b, physicsClientId=self.client) and self._is_dynamic(b)]
        used = 0.0
        # at least a short while: bodies start at rest, so zero velocity at t=0 says nothing
        while used < max_time_s:
            self.step(0.05)
            used += 0.05
            if used >= 0.3 and all(self._at_rest(b, linear_tol, angular_tol) for b in dynamic):
                break
        return used

    def _is_dynamic(self, body):
        return p.getDynamicsInfo(body, -1, physicsClientId=self.client)[0] > 0

    def _at_rest(self, body, linear_tol, angular_tol):
        lin, ang = p.getBaseVelocity(body, physicsClientId=self.client)
        return np.linalg.norm(lin) < linear_tol and np.linalg.norm(ang) < angular_tol

    def step(self, seconds):
        steps = max(1, int(round(seconds / self.time_step_s)))
        for _ in range(steps):
            p.stepSimulation(physicsClientId=self.client)
        self.sim_time_s += steps * self.time_step_s
        for listener in self.step_listeners:
            listener()

    # --- ground truth (tests and evaluation only) ---

    def object_states(self) -> Dict[str, BodyState]:
        states = {}
        for name, (body, model) in self._body_models.items():
            pos, orn = model_pose(self.client, body)  # the model origin, not pybullet's centre of mass
            lo, hi = p.getAABB(body, physicsClientId=self.client)
            states[name] = BodyState(name, model, body, tuple(pos), tuple(orn), tuple(lo), tuple(hi))
        return states

    def robot_links_touching(self, name) -> set:
        """Names of the robot's links in contact with scene object `name` now."""
        body = self._body_models[name][0]
        index = {i: n for n, i in self.robot.links.items()}
        return {index.get(c[3], "base") for c in p.getContactPoints(bodyA=self.robot.body, bodyB=body,
                                                                      physicsClientId=self.client)}

    def object_names(self):
        """Names of the scene's objects (not fixtures), in scene order."""
        return [pl.name for pl in self.scene.objects] if self.scene else []

    def body_names(self) -> Dict[int, str]:
        """pybullet body id -> scene name (robot: 'robot', floor: 'floor'), to read RgbdFrame.body."""
        names = {body: name for name, (body, _) in self._body_models.items()}
        names[self.robot.body] = "robot"
        if self.floor is not None:
            names[self.floor] = "floor"
        if self.training_body is not None:
            names[self.training_body] = "training_model"
        return names

    # --- sensing and moving ---

    def capture(self, noise: Optional[bool] = None, light_direction=None) -> RgbdFrame:
        """A frame from the robot's head camera (world frame), with noise per the camera config unless overridden,
        lit by the world's light unless light_direction is given."""
        pose = self.robot.camera_pose()
        camera = self.camera
        if noise is not None and noise != camera.config.noise:
            camera = RgbdCamera(dataclasses.replace(camera.config, noise=noise))
        return camera.render(self.client, pose.position, pose.orientation, rng=self.rng,
                             light_direction=light_direction)

    def set_world_yaw(self, yaw_rad):
        self.robot.set_world_yaw(yaw_rad)

    # --- training: the sensor_stick counterpart (spawn_model / capture_sample / delete_model) ---

    def spawn_model(self, model, position=TRAINING_POSITION, rng=None):
        """Spawn one model alone in front of the camera at a random orientation (uniform roll, pitch, yaw), held
        still (no gravity on it). Replaces any previous training model."""
        self.delete_model()
        rng = rng or self.rng
        rpy = rng.uniform(-math.pi, math.pi, size=3)
        body = self.library.spawn(self.client, model, position, p.getQuaternionFromEuler(rpy.tolist()), fixed=True)
        # recentre: the model's origin is at its bottom, so put its AABB centre at `position` to keep it in view
        lo, hi = p.getAABB(body, physicsClientId=self.client)
        centre = (np.asarray(lo) + np.asarray(hi)) / 2.0
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        p.resetBasePositionAndOrientation(body, (np.asarray(pos) + np.asarray(position) - centre).tolist(), orn,
                                          physicsClientId=self.client)
        self.training_body = body
        # drawn after the orientation, so a seed gives the same orientations whatever the fraction
        relight = rng.random() < self.training_light_fraction
        self._training_light = random_light_direction(rng) if relight else None
        return body

    def capture_sample(self, noise: Optional[bool] = None) -> RgbdFrame:
        if self.training_body is None:
            raise RuntimeError("capture_sample: spawn_model first")
        return self.capture(noise, light_direction=self._training_light)

    def delete_model(self):
        if self.training_body is not None:
            p.removeBody(self.training_body, physicsClientId=self.client)
            self.training_body = None
