"""pr2_sim node: the pybullet world as a ROS node (the Gazebo side of the RoboND project).

Publishes /pr2/world/points (world frame), /camera/rgb/image_raw, TF (world -> base_footprint -> camera frames) and
/joint_states; turns the robot on /pr2/world_joint_controller/command; serves the training services
(~spawn_model, ~capture_sample, ~delete_model) that feature_capture uses. pybullet is not thread-safe, so every
call into the simulator holds one lock; callbacks only store what they received.
"""
import math
import os
import sys
import threading
from dataclasses import dataclass
from typing import Optional

import rospy
import tf2_ros
import yaml
from geometry_msgs.msg import TransformStamped
from sensor_msgs.msg import Image, JointState, PointCloud2
from std_msgs.msg import Float64

from ..atomic import atomic_write_text
from ..manipulation.pick_list import PickListError, absent_items, parse_pick_list
from ..perception.cloud import array_to_cloud_msg
from ..perception.config import ConfigError
from ..sim.camera_config import CameraConfig
from ..sim.world import SceneSpec, Simulator
from ..validation import Checked, InputError, spec

USAGE = """usage: rosrun pr2_perception pr2_sim [_world:=test1] [_models_dir:=DIR] [_rate:=2.0] [_noise:=true]
                                    [_width:=640] [_height:=480] [_seed:=0]

The pybullet world (DIRECT, TinyRenderer). Publishes /pr2/world/points, /camera/rgb/image_raw, /joint_states, TF;
subscribes /pr2/world_joint_controller/command (std_msgs/Float64, radians); serves ~spawn_model, ~capture_sample,
~delete_model for feature capture. ~world is a scene name from config/worlds (test1, test2, test3, training) or a
path to a scene YAML; ~models_dir a model library searched before the built-in models."""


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

    def check(self):
        if self.models_dir and not os.path.isdir(self.models_dir):
            raise ConfigError(f"models_dir = {self.models_dir!r}: is not a folder")

    @classmethod
    def from_params(cls, private):
        """From rospy.get_param("~"); an empty models_dir or report_dir (a launch default) means none."""
        private = {k: (None if k in ("models_dir", "report_dir") and v == "" else v)
                   for k, v in dict(private or {}).items()}
        return cls.from_dict(private, "~")


class SimNode:
    def __init__(self, config: SimNodeConfig):
        from ..srv import (CaptureSample, CaptureSampleResponse, DeleteModel, DeleteModelResponse, SpawnModel,
                           SpawnModelResponse)
        self._responses = (SpawnModelResponse, CaptureSampleResponse, DeleteModelResponse)
        self.config = config
        self.lock = threading.Lock()
        camera = CameraConfig(width=config.width, height=config.height, noise=config.noise)
        spec = SceneSpec.load(config.world)  # SceneError: reported by main() before anything starts
        self.sim = Simulator(models_dirs=[config.models_dir] if config.models_dir else [], camera=camera,
                             seed=config.seed, floor=bool(spec.fixtures))
        self.sim.load_scene(spec)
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
        if self.sim.scene is not None and self.sim.scene.fixtures:  # a pick-and-place world, not the training one
            from ..srv import PickPlace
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

    # --- callbacks: store, never touch pybullet outside the lock ---

    def _on_world_command(self, msg):
        if not math.isfinite(msg.data):
            rospy.logwarn_throttle(5.0, "pr2_sim: ignoring non-finite world joint command %r", msg.data)
            return
        self.yaw_command = float(msg.data)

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

    def _pick_place(self, req):
        """PickPlace.srv: the arm really moves in the simulation; success = the object ended in the right box.

        The pick position is the request's (perception's), never the simulator's truth. The whole motion runs under
        the lock (pybullet is single-threaded), so clouds pause while the arm moves.
        """
        from ..sim.pick_place_executor import PickPlaceExecutor
        from ..srv import PickPlaceResponse
        pick = (req.pick_pose.position.x, req.pick_pose.position.y, req.pick_pose.position.z)
        place = (req.place_pose.position.x, req.place_pose.position.y, req.place_pose.position.z)
        if not all(math.isfinite(v) for v in pick + place) or req.arm_name.data not in ("left", "right"):
            rospy.logwarn("pr2_sim: pick_place_routine: bad request for %r (arm %r, pick %s, place %s)",
                          req.object_name.data, req.arm_name.data, pick, place)
            return PickPlaceResponse(False)
        with self.lock:
            if self._executor is None:
                self._executor = PickPlaceExecutor(self.sim)
            outcome = self._executor.execute(req.object_name.data, req.arm_name.data, pick, place)
        if self.config.report_dir:
            self._report(outcome)
        (rospy.loginfo if outcome.success else rospy.logwarn)(
            "pr2_sim: pick_place_routine %s (%s arm): %s, %.1f s simulated%s", req.object_name.data,
            req.arm_name.data, "placed" if outcome.success else f"failed: {outcome.message}", outcome.sim_time_s,
            f"; knocked {outcome.knocked}" if outcome.knocked else "")
        return PickPlaceResponse(bool(outcome.success))

    def _report(self, outcome):
        """Evaluation output (simulator truth, for make demo and tests): execution_<n>.yaml and an overhead PNG."""
        from ..sim.snapshot import render_overhead
        scene = self.sim.scene.test_scene_num or 0
        entry = {"object_name": outcome.object_name, "arm": outcome.arm, "success": bool(outcome.success),
                 "grasped": bool(outcome.grasped), "dropped": bool(outcome.dropped),
                 "knocked": list(outcome.knocked), "sim_time_s": float(outcome.sim_time_s),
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

    def tick(self, dt_s):
        with self.lock:
            if self.yaw_command is not None:
                self.sim.robot.command_world_yaw(self.yaw_command)
            self.sim.step(dt_s)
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
