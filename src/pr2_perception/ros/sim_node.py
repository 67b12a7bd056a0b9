"""pr2_sim node: the pybullet world as a ROS node (the Gazebo side of the RoboND project).

Publishes /pr2/world/points (world frame), /camera/rgb/image_raw, TF (world -> base_footprint -> camera frames) and
/joint_states; turns the robot on /pr2/world_joint_controller/command; serves the training services
(~spawn_model, ~capture_sample, ~delete_model) that feature_capture uses, and pick_place_routine in pick-and-place
worlds. pybullet is not thread-safe, so every call into the simulator holds one lock; callbacks only store what
they received.

pick_place_routine plans against the collision map pr2_mover publishes on /pr2/3d_map/points (latched) and the
request, never against the world file's fixtures. The pick runs as a job that the main loop steps a cloud period at a
time, so clouds, TF and joint states keep flowing while the arm moves; its planning runs in a thread of its own, in
the planner's own pybullet world, within ~planning_budget_s of wall time. One request at a time: a second one while
a pick runs is refused with a reason.
"""
import math
import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Optional

import numpy as np

import rospy
import tf2_ros
import yaml
from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import Image, JointState, PointCloud2
from std_msgs.msg import Float64

from ..atomic import atomic_write_text
from ..manipulation.pick_list import PickListError, absent_items, parse_pick_list
from ..perception.cloud import CloudFormatError, array_to_cloud_msg, cloud_msg_to_array
from ..perception.config import ConfigError
from ..sim.camera_config import CameraConfig
from ..sim.layouts import layout_from_name
from ..sim.models import ModelLibrary
from ..sim.pick_place_executor import DEFAULT_PLANNING_BUDGET_S, PickPlaceOutcome, PlanCall
from ..sim.world import SceneSpec, Simulator
from ..validation import Checked, InputError, spec

USAGE = f"""usage: rosrun pr2_perception pr2_sim [_world:=test1] [_models_dir:=DIR] [_rate:=2.0] [_noise:=true]
                                    [_width:=640] [_height:=480] [_seed:=0]
                                    [_planning_budget_s:={DEFAULT_PLANNING_BUDGET_S}] [_map_max_age_s:=120]
                                    [_report_dir:=DIR]

The pybullet world (DIRECT, TinyRenderer). Publishes /pr2/world/points, /camera/rgb/image_raw, /joint_states, TF;
subscribes /pr2/world_joint_controller/command (std_msgs/Float64, radians); serves ~spawn_model, ~capture_sample,
~delete_model for feature capture. ~world is a scene name from config/worlds (test1, test2, test3, training), a
path to a scene YAML, or layout_<seed> (a seeded random layout; its pick list is set as /object_list); ~models_dir
a model library searched before the built-in models. In pick-and-place worlds it serves pick_place_routine
(PickPlace.srv), planning against /pr2/3d_map/points (no older than ~map_max_age_s) and the objects on
/detected_objects, within ~planning_budget_s of wall time per request."""


@dataclass(frozen=True)
class SimNodeConfig(Checked):
    error = ConfigError

    world: str = spec("test1", nonempty=True)
    models_dir: Optional[str] = None
    rate: float = spec(2.0, gt=0)   # clouds per second (wall clock); physics advances 1/rate s per cloud
    noise: bool = True
    width: int = spec(640, ge=1)
    height: int = spec(480, ge=1)
    seed: int = spec(0, ge=0)
    report_dir: Optional[str] = None   # evaluation: pick outcomes + an overhead PNG after each pick go here
    planning_budget_s: float = spec(DEFAULT_PLANNING_BUDGET_S, gt=0)   # wall time a request may spend planning
    map_max_age_s: float = spec(120.0, gt=0)   # an older collision map is stale: the request fails
    target_radius_m: float = spec(0.05, gt=0)  # the pick pose must lie this close to a detected object by its name

    def check(self):
        if self.models_dir and not os.path.isdir(self.models_dir):
            raise ConfigError(f"models_dir = {self.models_dir!r}: is not a folder")

    @classmethod
    def from_params(cls, private):
        """From rospy.get_param("~"); an empty models_dir or report_dir (a launch default) means none."""
        private = {k: (None if k in ("models_dir", "report_dir") and v == "" else v)
                   for k, v in dict(private or {}).items()}
        return cls.from_dict(private, "~")


class PickJob:
    """One pick_place_routine request being executed: the executor's generator, stepped by the main loop (advance)
    a cloud period at a time; its planning calls run on the planner thread while the world keeps stepping."""

    def __init__(self, steps, planner_pool, logger):
        self.steps = steps
        self.pool = planner_pool
        self.log = logger
        self.pending = None                  # a Future of a PlanCall running on the planner thread
        self.reply = None                    # what to send into the generator next
        self.outcome: Optional[PickPlaceOutcome] = None
        self.done = threading.Event()

    def advance(self, sim, dt_s):
        """Step the world by dt_s seconds, as far as the job goes; the rest plain (the job waits, or has ended)."""
        stepped = 0.0
        try:
            while stepped < dt_s - 1e-9 and not self.done.is_set():
                if self.pending is not None:
                    if not self.pending.done():
                        break                                     # still planning: the world goes on meanwhile
                    self.reply, self.pending = self.pending.result(), None
                item = self.steps.send(self.reply) if self.reply is not None else next(self.steps)
                self.reply = None
                if isinstance(item, PlanCall):
                    self.pending = self.pool.submit(item)
                else:
                    stepped += float(item)
        except StopIteration as finished:
            self.outcome = finished.value
            self.done.set()
        except Exception as exc:  # a bug must not take the node down: the request fails, the node serves on
            self.log(f"pr2_sim: pick_place_routine failed inside: {type(exc).__name__}: {exc}")
            self.outcome = PickPlaceOutcome(False, f"internal error: {type(exc).__name__}: {exc}", 0.0,
                                            failure="internal error")
            self.done.set()
        if stepped < dt_s - 1e-9:
            sim.step(dt_s - stepped)


class SimNode:
    def __init__(self, config: SimNodeConfig):
        from ..srv import (CaptureSample, CaptureSampleResponse, DeleteModel, DeleteModelResponse, SpawnModel,
                           SpawnModelResponse)
        self._responses = (SpawnModelResponse, CaptureSampleResponse, DeleteModelResponse)
        self.config = config
        self.lock = threading.Lock()
        camera = CameraConfig(width=config.width, height=config.height, noise=config.noise)
        models_dirs = [config.models_dir] if config.models_dir else []
        layout = layout_from_name(config.world, ModelLibrary(models_dirs))   # its objects' sizes: this library's
        spec = layout.scene if layout is not None else SceneSpec.load(config.world)  # SceneError: main() reports
        self.sim = Simulator(models_dirs=models_dirs, camera=camera, seed=config.seed, floor=bool(spec.fixtures))
        self.sim.load_scene(spec)
        if layout is not None:
            self._publish_layout(layout)
        self.yaw_command: Optional[float] = None

        self.cloud_pub = rospy.Publisher("/pr2/world/points", PointCloud2, queue_size=1)
        self.image_pub = rospy.Publisher("/camera/rgb/image_raw", Image, queue_size=1)
        self.joint_pub = rospy.Publisher("/joint_states", JointState, queue_size=1)
        self.tf = tf2_ros.TransformBroadcaster()
        rospy.Subscriber("/pr2/world_joint_controller/command", Float64, self._on_world_command, queue_size=1)
        rospy.Service("~spawn_model", SpawnModel, self._spawn_model)
        rospy.Service("~capture_sample", CaptureSample, self._capture_sample)
        rospy.Service("~delete_model", DeleteModel, self._delete_model)
        self._executor = None
        self._outcomes = []
        self._job: Optional[PickJob] = None
        self._job_lock = threading.Lock()          # guards _job (one request at a time)
        self._planner = ThreadPoolExecutor(max_workers=1, thread_name_prefix="pr2_sim_planner")
        self._map_msg = None                       # the latest /pr2/3d_map/points
        self._detected_msg = None                  # the latest /detected_objects
        if self.sim.scene is not None and self.sim.scene.fixtures:  # a pick-and-place world, not the training one
            from ..msg import DetectedObjectsArray
            from ..srv import PickPlace
            rospy.Subscriber("/pr2/3d_map/points", PointCloud2, self._on_map, queue_size=1, buff_size=2 ** 24)
            rospy.Subscriber("/detected_objects", DetectedObjectsArray, self._on_detected, queue_size=1,
                             buff_size=2 ** 24)
            rospy.Service("pick_place_routine", PickPlace, self._pick_place)
            self._check_pick_list(spec)

    @staticmethod
    def _check_pick_list(spec):
        """Say once which pick-list items this world does not hold (pr2_mover can only report them undetected);
        a malformed or missing pick list is pr2_mover's to report."""
        try:
            pick_list = parse_pick_list(rospy.get_param("/object_list"))
        except (KeyError, PickListError):
            return
        absent = absent_items(pick_list, [pl.name for pl in spec.objects] + [pl.model for pl in spec.objects])
        if absent:
            rospy.logwarn("pr2_sim: the pick list (/object_list) names %s, which world %r does not hold: "
                          "they will not be found", ", ".join(repr(n) for n in absent), spec.path or spec.name)

    def _publish_layout(self, layout):
        """A random layout's pick list goes to /object_list (and its files to ~report_dir, for the record)."""
        rospy.set_param("/object_list", layout.pick_list_dict()["object_list"])
        rospy.set_param("/test_scene_num", int(layout.scene.test_scene_num))
        if self.config.report_dir:
            layout.write(self.config.report_dir)
        rospy.loginfo("pr2_sim: random layout %d: %s", layout.seed,
                      ", ".join(f"{n} ({g})" for n, g in layout.pick_list))

    # --- callbacks: store, never touch pybullet outside the lock ---

    def _on_world_command(self, msg):
        if not math.isfinite(msg.data):
            rospy.logwarn_throttle(5.0, "pr2_sim: ignoring non-finite world joint command %r", msg.data)
            return
        self.yaw_command = float(msg.data)

    def _on_map(self, msg):
        self._map_msg = msg

    def _on_detected(self, msg):
        self._detected_msg = msg

    def _spawn_model(self, req):
        ok_type = self._responses[0]
        try:
            with self.lock:
                self.sim.spawn_model(req.model_name)
        except InputError as exc:  # an unknown or broken model
            rospy.logwarn("pr2_sim: spawn_model %r: %s", req.model_name, exc)
            return ok_type(False, str(exc))
        return ok_type(True, f"spawned {req.model_name}")

    def _capture_sample(self, _req):
        resp = self._responses[1]
        with self.lock:
            if self.sim.training_body is None:
                return resp(PointCloud2(), False, "no training model: call spawn_model first")
            frame = self.sim.capture_sample()
        return resp(array_to_cloud_msg(frame.points, "world", rospy.Time.now()), True, f"{len(frame.points)} points")

    # --- pick_place_routine ---

    def _pick_place(self, req):
        """PickPlace.srv: the arm really moves in the simulation; success = the named object ended in its box.

        Everything the pick knows comes from the request, the collision map and perception's detections; the
        simulator's truth decides the outcome only. A bad request, a missing or stale map, an object perception
        does not know there, or a request while another runs: success false, with the reason, nothing moved."""
        from ..srv import PickPlaceResponse
        name, arm = req.object_name.data, req.arm_name.data
        pick = (req.pick_pose.position.x, req.pick_pose.position.y, req.pick_pose.position.z)
        place = (req.place_pose.position.x, req.place_pose.position.y, req.place_pose.position.z)
        try:
            cmap, target = self._checked_request(name, arm, pick, place)
        except InputError as exc:
            rospy.logwarn("pr2_sim: pick_place_routine %r (%s arm) refused: %s", name, arm, exc)
            return PickPlaceResponse(False, str(exc))
        with self._job_lock:
            if self._job is not None:
                why = f"busy: the pick of {self._job_name!r} is still running; one request at a time, send it again"
                rospy.logwarn("pr2_sim: pick_place_routine %r refused: %s", name, why)
                return PickPlaceResponse(False, why)
            with self.lock:
                if self._executor is None:
                    from ..sim.pick_place_executor import PickPlaceExecutor
                    self._executor = PickPlaceExecutor(self.sim, planning_budget_s=self.config.planning_budget_s)
            job = PickJob(self._executor.steps(name, arm, pick, place, cmap, target_points=target), self._planner,
                          rospy.logerr)
            self._job, self._job_name = job, name
        while not job.done.wait(0.5):
            if rospy.is_shutdown():
                return PickPlaceResponse(False, "pr2_sim is shutting down")
        with self._job_lock:
            self._job = None
        outcome = job.outcome
        if self.config.report_dir and outcome.failure not in ("bad request", "internal error"):
            self._report(outcome)
        (rospy.loginfo if outcome.success else rospy.logwarn)(
            "pr2_sim: pick_place_routine %s (%s arm): %s, %.1f s simulated, %.2f s planning%s", name, arm,
            "placed" if outcome.success else f"failed: {outcome.message}", outcome.sim_time_s,
            outcome.planning_wall_s, f"; knocked {outcome.knocked}" if outcome.knocked else "")
        if not outcome.success and outcome.rejections:
            rospy.logwarn("pr2_sim: pick_place_routine %s: planning candidates rejected: %s", name,
                          outcome.rejections_text())
        message = outcome.message if outcome.success else f"failed ({outcome.failure}): {outcome.message}"
        return PickPlaceResponse(bool(outcome.success), message)

    def _checked_request(self, name, arm, pick, place):
        """(collision map points, the target's detected cluster) for a request, or InputError with the reason."""
        if not name.strip():
            raise InputError("object_name is empty: name the object to pick")
        if arm not in ("left", "right"):
            raise InputError(f"arm_name = {arm!r}: must be 'left' or 'right'")
        for what, pose in (("pick_pose", pick), ("place_pose", place)):
            if not all(math.isfinite(v) for v in pose):
                raise InputError(f"{what}.position = {pose}: not finite")
        msg = self._map_msg
        if msg is None:
            raise InputError("no collision map on /pr2/3d_map/points yet: nothing perceived to plan in")
        age = (rospy.Time.now() - msg.header.stamp).to_sec()
        if age > self.config.map_max_age_s:
            raise InputError(f"the collision map is stale ({age:.0f} s old, ~map_max_age_s = "
                             f"{self.config.map_max_age_s:.0f}): publish a fresh one")
        try:
            cmap = cloud_msg_to_array(msg)[:, :3].astype(np.float64)
        except CloudFormatError as exc:
            raise InputError(f"unreadable collision map: {exc}") from None
        if not len(cmap):
            raise InputError("the collision map is empty: nothing perceived to plan in")
        return cmap, self._detected_target(name, pick)

    def _detected_target(self, name, pick):
        """The cluster perception last labelled `name` at the pick pose; InputError when it knows none there."""
        msg = self._detected_msg
        if msg is None:
            raise InputError(f"nothing on /detected_objects: perception has not reported {name!r}")
        labels = sorted({o.label for o in msg.objects})
        best, best_d, nearest = None, math.inf, (math.inf, None)
        for obj in msg.objects:
            try:
                pts = cloud_msg_to_array(obj.cloud)[:, :3].astype(np.float64)
            except CloudFormatError:
                continue
            if not len(pts):
                continue
            d = float(np.linalg.norm(pts.mean(axis=0) - np.asarray(pick)))
            nearest = min(nearest, (d, obj.label), key=lambda x: x[0])
            if obj.label == name and d < best_d:
                best, best_d = pts, d
        if best is None:
            raise InputError(f"{name!r} is not among the objects perception detected last "
                             f"({', '.join(labels) or 'none'})")
        if best_d > self.config.target_radius_m:
            there = f"; the object there is {nearest[1]!r}" if nearest[0] <= self.config.target_radius_m else ""
            raise InputError(f"the pick pose is {best_d:.2f} m from the {name!r} perception detected{there}")
        return best

    def _report(self, outcome):
        """Evaluation output (simulator truth, for make demo and tests): execution_<n>.yaml and an overhead PNG."""
        from ..sim.snapshot import render_overhead
        scene = self.sim.scene.test_scene_num or 0
        entry = {"object_name": outcome.object_name, "arm": outcome.arm, "success": bool(outcome.success),
                 "grasped": bool(outcome.grasped), "dropped": bool(outcome.dropped),
                 "knocked": list(outcome.knocked), "sim_time_s": float(outcome.sim_time_s),
                 "planning_wall_s": float(outcome.planning_wall_s), "failure": str(outcome.failure),
                 "message": str(outcome.message)}
        self._outcomes.append(entry)
        path = os.path.join(self.config.report_dir, f"execution_{scene}.yaml")
        atomic_write_text(path, yaml.safe_dump({"picks": self._outcomes}, sort_keys=False))
        with self.lock:
            render_overhead(self.sim, os.path.join(self.config.report_dir, f"scene_{scene}_after.png"))

    def _delete_model(self, _req):
        with self.lock:
            self.sim.delete_model()
        return self._responses[2](True, "deleted")

    # --- main loop ---

    def spin(self):
        rate = rospy.Rate(self.config.rate)
        rospy.loginfo("pr2_sim: world %s loaded (%d objects); publishing /pr2/world/points at %.1f Hz",
                      self.sim.scene.name, len(self.sim.object_names()), self.config.rate)
        while not rospy.is_shutdown():
            self.tick(1.0 / self.config.rate)
            try:
                rate.sleep()
            except rospy.ROSInterruptException:
                break
        self._planner.shutdown(wait=False)

    def tick(self, dt_s):
        job = self._job
        with self.lock:
            if job is None:
                if self.yaw_command is not None:
                    self.sim.robot.command_world_yaw(self.yaw_command)
                self.sim.step(dt_s)
            else:                       # the pick turns the robot itself: world-joint commands wait for it
                job.advance(self.sim, dt_s)
                self.yaw_command = None
            frame = self.sim.capture()
            joints = self.sim.robot.joint_positions()
            base = self.sim.robot.link_pose("base_footprint")
            camera = self.sim.robot.camera_pose()
            optical = self.sim.robot.link_pose("head_camera_optical_frame")
        stamp = rospy.Time.now()
        self.cloud_pub.publish(array_to_cloud_msg(frame.points, "world", stamp))
        self.image_pub.publish(_image_msg(frame.rgb, "head_camera_optical_frame", stamp))
        joint_state = JointState(name=list(joints), position=list(joints.values()))
        joint_state.header.stamp = stamp
        self.joint_pub.publish(joint_state)
        self.tf.sendTransform([
            _transform("world", "base_footprint", base, stamp),
            _transform("world", "head_camera_link", camera, stamp),
            _transform("world", "head_camera_optical_frame", optical, stamp)])


def _transform(parent, child, pose, stamp):
    t = TransformStamped()
    t.header.frame_id, t.header.stamp, t.child_frame_id = parent, stamp, child
    t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = pose.position
    (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z,
     t.transform.rotation.w) = pose.orientation
    return t


def _image_msg(rgb, frame_id, stamp):
    msg = Image()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.height, msg.width = rgb.shape[:2]
    msg.encoding, msg.is_bigendian, msg.step = "rgb8", 0, rgb.shape[1] * 3
    msg.data = rgb.tobytes()
    return msg


def main(argv=None):
    argv = rospy.myargv(argv if argv is not None else sys.argv)
    if any(a in ("-h", "--help") for a in argv[1:]):
        print(USAGE)
        return 0
    rospy.init_node("pr2_sim")
    try:
        node = SimNode(SimNodeConfig.from_params(rospy.get_param("~", {})))
    except InputError as exc:
        rospy.logfatal("pr2_sim: cannot start: %s", exc)
        return 1
    try:
        node.spin()
    finally:
        node.sim.close()
    return 0
