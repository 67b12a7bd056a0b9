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
from typing import Dict, Optional, Tuple

import numpy as np
import pybullet as p

from ..yaml_file import read_yaml
from .camera import CameraConfig, RgbdCamera, RgbdFrame
from .models import ModelLibrary, model_pose
from .robot import Pr2Standin

WORLDS_DIR = os.path.normpath(os.path.join(os.path.dirname(__file__), "..", "..", "..", "config", "worlds"))
# where a training object floats while it is captured: the middle of the table region, in front of the camera
TRAINING_POSITION = (0.55, 0.0, 0.72)
FLOOR_RGBA = (0.5, 0.5, 0.5, 1.0)


class SceneError(ValueError):
    """A scene file that cannot be read or describes an impossible scene; the message names the file/key."""


@dataclass(frozen=True)
class Placement:
    name: str
    model: str
    position: Tuple[float, float, float]
    rpy: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    on_top_of: Optional[str] = None  # fixtures only: stand on that fixture (position z is then an offset)

    @property
    def orientation(self):
        return p.getQuaternionFromEuler(self.rpy)


@dataclass(frozen=True)
class SceneSpec:
    name: str
    test_scene_num: Optional[int]
    fixtures: Tuple[Placement, ...]
    objects: Tuple[Placement, ...]
    path: Optional[str] = None

    @classmethod
    def load(cls, name_or_path):
        """A scene by name (`test1`, `1`) from config/worlds/, or by path to a YAML file."""
        path = world_path(name_or_path)
        data = read_yaml(path, SceneError, "world")
        try:
            return cls.from_dict(data, path)
        except SceneError as exc:
            raise SceneError(f"{path}: {exc}") from None

    @classmethod
    def from_dict(cls, data, path=None):
        if not isinstance(data, dict):
            raise SceneError("expected a mapping with name, fixtures and objects")
        unknown = set(data) - {"name", "test_scene_num", "fixtures", "objects"}
        if unknown:
            raise SceneError(f"unknown key {sorted(unknown)[0]}")
        fixtures = tuple(_placement(d, f"fixtures[{i}]", allow_on=True) for i, d in enumerate(data.get("fixtures") or []))
        objects = tuple(_placement(d, f"objects[{i}]") for i, d in enumerate(data.get("objects") or []))
        names = [pl.name for pl in fixtures + objects]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise SceneError(f"name {dup[0]!r} is used twice")
        fixture_names = {f.name for f in fixtures}
        for i, f in enumerate(fixtures):
            if f.on_top_of is not None and f.on_top_of not in fixture_names:
                raise SceneError(f"fixtures[{i}].on_top_of: no fixture named {f.on_top_of!r}")
        num = data.get("test_scene_num")
        if num is not None and (not isinstance(num, int) or isinstance(num, bool)):
            raise SceneError(f"test_scene_num = {num!r}: expected a whole number")
        return cls(str(data.get("name") or os.path.splitext(os.path.basename(path or "scene"))[0]), num,
                   fixtures, objects, path)


def world_path(name_or_path):
    """Resolve `test1`, `1`, `test1.yaml` (in config/worlds/) or a path to an existing scene file."""
    name = str(name_or_path)
    candidates = [name]
    if os.path.sep not in name:
        stem = f"test{name}" if name.isdigit() else name
        candidates += [os.path.join(WORLDS_DIR, stem), os.path.join(WORLDS_DIR, stem + ".yaml")]
    for c in candidates:
        if os.path.isfile(c):
            return os.path.abspath(c)
    known = sorted(os.path.splitext(f)[0] for f in os.listdir(WORLDS_DIR)) if os.path.isdir(WORLDS_DIR) else []
    raise SceneError(f"no world {name_or_path!r}: not a file, and not one of {', '.join(known)} in {WORLDS_DIR}")


def _placement(d, key, allow_on=False):
    if not isinstance(d, dict):
        raise SceneError(f"{key}: expected a mapping with name, model, position")
    allowed = {"name", "model", "position", "yaw", "roll", "pitch"} | ({"on_top_of"} if allow_on else set())
    unknown = set(d) - allowed
    if unknown:
        raise SceneError(f"{key}: unknown key {sorted(unknown)[0]}")
    model = d.get("model", d.get("name"))
    if not isinstance(model, str) or not model:
        raise SceneError(f"{key}.model: expected a model name")
    pos = d.get("position")
    if not (isinstance(pos, (list, tuple)) and len(pos) == 3 and all(_is_number(v) for v in pos)):
        raise SceneError(f"{key}.position = {pos!r}: expected [x, y, z] in metres")
    angles = []
    for a in ("roll", "pitch", "yaw"):
        v = d.get(a, 0.0)
        if not _is_number(v):
            raise SceneError(f"{key}.{a} = {v!r}: expected radians")
        angles.append(float(v))
    return Placement(str(d.get("name", model)), model, tuple(float(v) for v in pos), tuple(angles), d.get("on_top_of"))


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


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
    training orientations. Use as a context manager, or call close().
    """

    def __init__(self, models_dirs=(), camera: Optional[CameraConfig] = None, seed=0, time_step_s=1.0 / 240.0,
                 floor=True, logger=None, cache_dir=None):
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

    # --- ground truth (tests and evaluation only) ---

    def object_states(self) -> Dict[str, BodyState]:
        states = {}
        for name, (body, model) in self._body_models.items():
            pos, orn = model_pose(self.client, body)  # the model origin, not pybullet's centre of mass
            lo, hi = p.getAABB(body, physicsClientId=self.client)
            states[name] = BodyState(name, model, body, tuple(pos), tuple(orn), tuple(lo), tuple(hi))
        return states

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

    def capture(self, noise: Optional[bool] = None) -> RgbdFrame:
        """A frame from the robot's head camera (world frame), with noise per the camera config unless overridden."""
        pose = self.robot.camera_pose()
        camera = self.camera
        if noise is not None and noise != camera.config.noise:
            camera = RgbdCamera(dataclasses.replace(camera.config, noise=noise))
        return camera.render(self.client, pose.position, pose.orientation, rng=self.rng)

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
        return body

    def capture_sample(self, noise: Optional[bool] = None) -> RgbdFrame:
        if self.training_body is None:
            raise RuntimeError("capture_sample: spawn_model first")
        return self.capture(noise)

    def delete_model(self):
        if self.training_body is not None:
            p.removeBody(self.training_body, physicsClientId=self.client)
            self.training_body = None
