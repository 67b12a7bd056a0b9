"""pr2_mover, the ROS side of pick and place: from stable recognitions to output_<scene>.yaml and, with ~execute,
to pick_place_routine requests (the seed's pr2_mover, without its shortcuts).

The perception node hands every recognition to update(). Once the labels have been the same for ~stable_frames
clouds the YAML of the scene is written (atomically, once: the course's deliverable is that first stable result).
With ~execute a thread of its own (never perception's worker: perception keeps publishing while the arm moves) then
looks at the side tables for the collision map (/pr2/3d_map/points), and works through the pick list one request
at a time (manipulation.pick_session): before each request it waits for a fresh stable recognition, made only of
clouds taken after the robot was back at rest (not turned, the arm out of view: clouds stamped after the last turn
or pick ended), publishes the map without the target and calls pick_place_routine. Every request sent and its
answer go to executed_requests_<scene>.yaml.
"""
import threading

import rospy
from geometry_msgs.msg import Pose
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64, Int32, String

from ..atomic import atomic_write_text
from ..manipulation.collision_map import LOOK_AROUND_YAWS, CollisionMap
from ..manipulation.pick_list import PickListError, parse_dropboxes, parse_pick_list
from ..manipulation.pick_place import Detection, checked_scene_num, plan_pick_place, write_output_yaml
from ..manipulation.pick_session import PickSession
from ..manipulation.stabilizer import ResultStabilizer
from ..perception.cloud import CloudFormatError, array_to_cloud_msg, cloud_msg_to_array

STABLE_RECOGNITION_TIMEOUT_S = 60.0      # waiting for a fresh stable result between picks


class Pr2Mover:
    """config: the PerceptionNodeConfig; node: the PerceptionNode (its inbox of clouds and the world_yaw it reads
    from /joint_states, for looking around)."""

    def __init__(self, config, node):
        self.config = config
        self.node = node
        self.stabilizer = ResultStabilizer(frames_required=config.stable_frames)
        self.scene_num = None
        self.written = None            # path of the YAML written for the current scene
        self.last_recognition = None
        self.collision_map = CollisionMap()
        self.map_pub = rospy.Publisher("/pr2/3d_map/points", PointCloud2, queue_size=1, latch=True)
        self.turn_pub = rospy.Publisher("/pr2/world_joint_controller/command", Float64, queue_size=1)
        self._fresh = threading.Condition()
        self._fresh_after = None       # recognitions of clouds stamped before this are not used for decisions
        self._fresh_queue = []         # (recognition, stamp) of fresh clouds since the session last looked
        self._busy = False             # a request is in flight: the arm moves
        self._session_thread = None

    def update(self, recognition, stamp=None):
        """Called with every recognition the node makes (the node's worker thread); stamp: its cloud's."""
        stamp = stamp if stamp is not None else rospy.Time.now()
        self.last_recognition = recognition
        with self._fresh:
            if not self._busy and (self._fresh_after is None or stamp > self._fresh_after):
                self._fresh_queue = (self._fresh_queue + [(recognition, stamp)])[-10:]
                self._fresh.notify_all()
        if self.config.test_scene_num is not None:
            scene = self.config.test_scene_num
        else:
            try:  # a bool, float or string is refused, never coerced: it would overwrite another scene's result
                scene = checked_scene_num(rospy.get_param("/test_scene_num"), "/test_scene_num")
            except KeyError:
                rospy.logwarn_throttle(self.config.warn_period_s, "perception_node: no /test_scene_num; no YAML "
                                       "written (waiting for it)")
                return
            except PickListError as exc:
                rospy.logwarn_throttle(self.config.warn_period_s, f"perception_node: {exc}; no YAML written "
                                       "(retrying with every cloud)")
                return
        if scene != self.scene_num:  # a new scene: start over
            self.scene_num, self.written = scene, None
            self.stabilizer.reset()
        if self._session_thread is not None:     # executing: the first stable result is written already
            return
        detections = [Detection(o.label, o.full_cluster, o.confidence) for o in recognition.objects]
        if not self.stabilizer.update(detections):
            return
        self.pr2_mover(list(self.stabilizer.result.detections), scene)

    def pr2_mover(self, detections, scene):
        try:
            dropboxes = parse_dropboxes(_required_param("/dropbox"))
            pick_list = parse_pick_list(_required_param("/object_list"), dropboxes)
            plan = plan_pick_place(scene, pick_list, dropboxes, detections)
        except PickListError as exc:
            rospy.logerr_throttle(self.config.warn_period_s, f"perception_node: cannot plan scene {scene}: {exc} "
                                  "(retrying: the params may still arrive)")
            self.stabilizer.reset()
            return
        try:
            path = write_output_yaml(scene, self.config.output_dir, plan.yaml_dicts())
        except (PickListError, OSError) as exc:
            rospy.logerr_throttle(self.config.warn_period_s, f"perception_node: {exc}")
            return
        self.written = path
        rospy.loginfo("perception_node: wrote %s: %d of %d pick-list items%s", path, len(plan.requests),
                      len(pick_list), f" (missing: {[m.name for m in plan.missing]})" if plan.missing else "")
        if self.config.execute and self._session_thread is None:
            self._session_thread = threading.Thread(target=self._execute, args=(scene, pick_list, dropboxes),
                                                    name="pr2_mover", daemon=True)
            self._session_thread.start()

    # --- looking around (the original's optional challenge): the side tables for the collision map ---

    def _turn_to(self, yaw):
        """Command the world joint and wait until /joint_states says the robot is there."""
        self.turn_pub.publish(Float64(yaw))
        deadline = rospy.Time.now() + rospy.Duration(self.config.turn_timeout_s)
        last, still_since = None, rospy.Time.now()
        while not rospy.is_shutdown() and rospy.Time.now() < deadline:
            current = self.node.world_yaw
            if current is not None and abs(current - yaw) < self.config.turn_tolerance_rad:
                return True
            if current is not None and last is not None and abs(current - last) > 0.002:
                still_since = rospy.Time.now()
            elif (rospy.Time.now() - still_since).to_sec() > 5.0 and current is not None:
                rospy.logwarn(f"perception_node: the robot stopped at world_joint {current:.2f} rad on its way to "
                              f"{yaw:.2f} rad (blocked?)")
                return False
            last = current if current is not None else last
            rospy.sleep(0.1)
        rospy.logwarn(f"perception_node: the robot did not reach world_joint {yaw:.2f} rad in "
                      f"{self.config.turn_timeout_s:.0f} s")
        return False

    def _cloud_after(self, since):
        """The first cloud stamped after `since` (clouds taken during the turn are discarded)."""
        deadline = rospy.Time.now() + rospy.Duration(self.config.turn_timeout_s)
        while not rospy.is_shutdown() and rospy.Time.now() < deadline:
            msg = self.node.inbox.take(timeout=0.5)
            if msg is not None and msg.header.stamp > since:
                try:
                    return cloud_msg_to_array(msg)
                except CloudFormatError as exc:
                    rospy.logwarn_throttle(self.config.warn_period_s, f"perception_node: bad cloud: {exc}")
        return None

    def look_around(self):
        """Turn to each side table, add what the camera sees there to the collision map, and turn back."""
        for yaw in LOOK_AROUND_YAWS:
            if self._turn_to(yaw):
                points = self._cloud_after(rospy.Time.now())
                if points is not None:
                    self.collision_map.add_surroundings(points, yaw)
                    rospy.loginfo("perception_node: collision map: side table at %.2f rad added (%d points)",
                                  yaw, len(points))
        self._turn_to(0.0)

    def _publish_map(self, target_name):
        cloud = self.collision_map.without(target_name)
        self.map_pub.publish(array_to_cloud_msg(cloud, self.config.frame_id, rospy.Time.now()))

    # --- execution: one request at a time, a fresh stable recognition before each ---

    def _mark_fresh(self):
        """From now on only clouds taken after this moment count (the robot is back at rest)."""
        with self._fresh:
            self._fresh_after, self._fresh_queue = rospy.Time.now(), []

    def _stable_recognition(self, timeout_s=STABLE_RECOGNITION_TIMEOUT_S):
        """The recognition that completes ~stable_frames matching fresh ones (or the last of ~stable_frames in a row
        that show no object at all: the table is cleared, nothing left to pick), or None (timeout, shutdown)."""
        stabilizer = ResultStabilizer(frames_required=self.config.stable_frames)
        deadline = rospy.Time.now() + rospy.Duration(timeout_s)
        empty = 0                      # fresh recognitions in a row with no object: the table is cleared
        while not rospy.is_shutdown() and rospy.Time.now() < deadline:
            with self._fresh:
                if not self._fresh_queue:
                    self._fresh.wait(0.5)
                queue, self._fresh_queue = self._fresh_queue, []
            for recognition, _ in queue:
                detections = [Detection(o.label, o.full_cluster, o.confidence) for o in recognition.objects]
                empty = 0 if detections else empty + 1
                if stabilizer.update(detections) or empty >= self.config.stable_frames:
                    return recognition
        return None

    def _execute(self, scene, pick_list, dropboxes):
        from ..srv import PickPlace
        try:
            rospy.wait_for_service("pick_place_routine", timeout=5.0)
        except rospy.ROSException:
            rospy.logwarn("perception_node: ~execute is on but pick_place_routine is not available; not executing")
            return
        if self.config.look_around:
            self.look_around()
        self._mark_fresh()
        call = rospy.ServiceProxy("pick_place_routine", PickPlace)
        session = PickSession(scene, pick_list, dropboxes, order=self.config.pick_order)
        while not session.finished and not rospy.is_shutdown():
            recognition = self._stable_recognition()
            if recognition is None:
                rospy.logwarn("perception_node: no fresh stable recognition in %.0f s; stopping the pick list",
                              STABLE_RECOGNITION_TIMEOUT_S)
                break
            detections = [Detection(o.label, o.full_cluster, o.confidence) for o in recognition.objects]
            req = session.next_request(detections)
            if req is None:
                rospy.loginfo("perception_node: nothing left on the pick list is in view (%s)",
                              ", ".join(i.name for i in session.pending))
                break
            self.collision_map.set_scene(recognition)
            self._publish_map(req.object_name)  # the planner must not avoid the object it is about to grasp
            with self._fresh:
                self._busy = True
            try:
                resp = call(Int32(req.test_scene_num), String(req.object_name), String(req.arm_name),
                            _pose(req.pick_position), _pose(req.place_position))
                success, message = bool(resp.success), str(resp.message)
            except rospy.ServiceException as exc:
                success, message = False, f"service call failed: {exc}"
            finally:
                with self._fresh:
                    self._busy = False
                self._mark_fresh()
            (rospy.loginfo if success else rospy.logwarn)("perception_node: pick_place_routine %s -> %s: %s",
                                                          req.object_name, success, message)
            session.record(req, success, message)
            self._write_executed(scene, session)
        rospy.loginfo("perception_node: pick list done: %s", session.summary())

    def _write_executed(self, scene, session):
        import yaml
        path = f"{self.config.output_dir}/executed_requests_{checked_scene_num(scene)}.yaml"
        try:
            atomic_write_text(path, yaml.safe_dump({"requests": session.executed}, sort_keys=False))
        except OSError as exc:
            rospy.logerr_throttle(self.config.warn_period_s, f"perception_node: cannot write {path}: {exc}")


def _required_param(name):
    try:
        return rospy.get_param(name)
    except KeyError:
        raise PickListError(f"param {name} is not set (load config/dropbox.yaml and a pick list, as "
                            "pick_place_project.launch does)") from None


def _pose(position):
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = position
    return pose
