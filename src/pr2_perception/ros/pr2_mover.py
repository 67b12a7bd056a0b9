"""pr2_mover, the ROS side of pick and place: from stable recognitions to output_<scene>.yaml and, with ~execute,
to pick_place_routine requests (the seed's pr2_mover, without its shortcuts).

The perception node hands every recognition to update(). Once the labels have been the same for ~stable_frames
clouds the YAML of the scene is written (atomically, once); with ~execute the robot looks at the side tables for
the collision map (/pr2/3d_map/points) and the requests are sent in pick-list order.
"""
import rospy
from geometry_msgs.msg import Pose
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64, Int32, String

from ..manipulation.collision_map import CollisionMap
from ..manipulation.pick_list import PickListError, parse_dropboxes, parse_pick_list
from ..manipulation.pick_place import Detection, checked_scene_num, plan_pick_place, write_output_yaml
from ..manipulation.stabilizer import ResultStabilizer
from ..perception.cloud import CloudFormatError, array_to_cloud_msg, cloud_msg_to_array

# Look at the left, then the right side table. Not the full +-pi/2: turning in place, the stand-in's tucked arm
# sweeps into the main table's front edge at ~1.44 rad (measured); at 1.2 rad the side table and its dropbox fill
# the view (~25k dropbox points) and nothing is touched.
SIDE_TABLE_YAWS = (1.2, -1.2)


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

    def update(self, recognition):
        """Called with every recognition the node makes (the node's worker thread)."""
        self.last_recognition = recognition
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
        if self.config.execute:
            self._execute(plan)

    # --- collision map and looking around (the original's optional challenge) ---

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
        for yaw in SIDE_TABLE_YAWS:
            if self._turn_to(yaw):
                points = self._cloud_after(rospy.Time.now())
                if points is not None:
                    self.collision_map.add_surroundings(points)
                    rospy.loginfo("perception_node: collision map: side table at %.2f rad added (%d points)",
                                  yaw, len(points))
        self._turn_to(0.0)

    def _publish_map(self, target_name):
        cloud = self.collision_map.without(target_name)
        self.map_pub.publish(array_to_cloud_msg(cloud, self.config.frame_id, rospy.Time.now()))

    def _execute(self, plan):
        from ..srv import PickPlace
        try:
            rospy.wait_for_service("pick_place_routine", timeout=5.0)
        except rospy.ROSException:
            rospy.logwarn("perception_node: ~execute is on but pick_place_routine is not available; not executing")
            return
        self.collision_map.set_scene(self.last_recognition)
        if self.config.look_around:
            self.look_around()
        call = rospy.ServiceProxy("pick_place_routine", PickPlace)
        for req in plan.requests:
            self._publish_map(req.object_name)  # the planner must not avoid the object it is about to grasp
            try:
                resp = call(Int32(req.test_scene_num), String(req.object_name), String(req.arm_name),
                            _pose(req.pick_position), _pose(req.place_position))
                rospy.loginfo("perception_node: pick_place_routine %s -> %s", req.object_name, resp.success)
            except rospy.ServiceException as exc:
                rospy.logerr(f"perception_node: pick_place_routine {req.object_name} failed: {exc}")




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
