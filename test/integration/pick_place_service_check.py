#!/usr/bin/env python3
"""rostest node for pr2_sim's pick_place_routine: bad requests (no map, an empty or stale map, an unknown arm, NaN
poses, an empty name, an object perception does not know there, the wrong name for the object there, a dropbox out
of reach) answer success false with the reason and leave the arm at rest; a second request while a pick runs is
refused; clouds keep coming during the pick; the node serves on. This node stands in for perception_node and
pr2_mover: it segments a cloud with the pipeline, names each cluster after the nearest object of the world file
(test input, not the system under test) and publishes /detected_objects and the collision map."""
import math
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import Pose
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64, Int32, String

from pr2_perception.manipulation.collision_map import LOOK_AROUND_YAWS, CollisionMap
from pr2_perception.perception.cloud import array_to_cloud_msg, cloud_msg_to_array
from pr2_perception.perception.pipeline import PerceptionPipeline
from pr2_perception.sim.robot import REST
from pr2_perception.sim.world import SceneSpec

LEFT_BOX = (0.0, 0.71, 0.605)


def _pose(xyz):
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = xyz
    return pose


class PickPlaceService(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        from pr2_perception.msg import DetectedObject, DetectedObjectsArray
        from pr2_perception.srv import PickPlace
        cls.joints = {}
        cls.clouds = []
        rospy.Subscriber("/joint_states", JointState, cls._on_joints, queue_size=1)
        rospy.Subscriber("/pr2/world/points", PointCloud2, lambda m: cls.clouds.append(time.time()), queue_size=1)
        cls.map_pub = rospy.Publisher("/pr2/3d_map/points", PointCloud2, queue_size=1, latch=True)
        cls.detected_pub = rospy.Publisher("/detected_objects", DetectedObjectsArray, queue_size=1, latch=True)
        cls.turn_pub = rospy.Publisher("/pr2/world_joint_controller/command", Float64, queue_size=1, latch=True)
        rospy.wait_for_service("pick_place_routine", timeout=120)
        cls.call = rospy.ServiceProxy("pick_place_routine", PickPlace)
        # what perception and pr2_mover would give: the clusters named, the map from a look around
        cmap = CollisionMap()
        for yaw in LOOK_AROUND_YAWS:
            cmap.add_surroundings(cls._cloud_at(yaw), yaw)
        points = cls._cloud_at(0.0)
        result = PerceptionPipeline().run(points)
        truth = {o.name: np.asarray(o.position[:2]) for o in SceneSpec.load(1).objects}
        cls.centroids, objects = {}, []
        for cluster in result.full_clusters:
            c = cluster[:, :3].mean(axis=0)
            name = min(truth, key=lambda n: np.linalg.norm(truth[n] - c[:2]))
            cls.centroids[name] = tuple(float(v) for v in c)
            objects.append(DetectedObject(label=name, cloud=array_to_cloud_msg(cluster, "world", rospy.Time.now())))
        cls.detected_pub.publish(DetectedObjectsArray(objects=objects))
        cls.recognition = type("R", (), {"pipeline": result, "objects": [
            type("O", (), {"label": o.label, "confidence": 1.0, "full_cluster": cloud_msg_to_array(o.cloud)})()
            for o in objects]})()
        cmap.set_scene(cls.recognition)
        cls.cmap = cmap

    @classmethod
    def _on_joints(cls, msg):
        cls.joints = dict(zip(msg.name, msg.position))

    @classmethod
    def _cloud_at(cls, yaw):
        cls.turn_pub.publish(Float64(yaw))
        deadline = time.time() + 60
        while time.time() < deadline and abs(cls.joints.get("world_joint", 99) - yaw) > 0.01:
            time.sleep(0.1)
        since = rospy.Time.now()
        while True:
            msg = rospy.wait_for_message("/pr2/world/points", PointCloud2, timeout=30)
            if msg.header.stamp > since:
                return cloud_msg_to_array(msg)

    def request(self, name="soap2", arm="left", pick=None, place=LEFT_BOX):
        pick = self.centroids["soap2"] if pick is None else pick
        return self.call(Int32(1), String(name), String(arm), _pose(pick), _pose(place))

    def publish_map(self, points=None, age_s=0.0, target="soap2"):
        points = self.cmap.without(target) if points is None else points
        self.map_pub.publish(array_to_cloud_msg(points, "world", rospy.Time.now() - rospy.Duration(age_s)))
        time.sleep(0.5)

    def assert_at_rest(self):
        for side in ("left", "right"):
            now = [self.joints[f"{side}_{j}_joint"] for j in ("shoulder_pan", "shoulder_lift", "upper_arm_roll",
                                                              "elbow_flex", "forearm_roll", "wrist_flex",
                                                              "wrist_roll")]
            np.testing.assert_allclose(now, REST[side], atol=0.03)
        self.assertLess(abs(self.joints["world_joint"]), 0.01)

    def refused(self, why, **request):
        started = time.time()
        resp = self.request(**request)
        self.assertFalse(resp.success, resp.message)
        self.assertIn(why, resp.message)
        self.assertLess(time.time() - started, 15.0)
        self.assert_at_rest()
        return resp

    def test_1_no_map_yet(self):
        self.refused("no collision map")

    def test_2_empty_and_stale_maps(self):
        self.publish_map(np.zeros((0, 3), np.float32))
        self.refused("collision map is empty")
        self.publish_map(age_s=1000.0)
        self.refused("stale")

    def test_3_bad_requests(self):
        self.publish_map()
        self.refused("arm_name = 'middle'", arm="middle")
        self.refused("not finite", pick=(0.5, math.nan, 0.7))
        self.refused("not finite", place=(0.0, math.inf, 0.6))
        self.refused("object_name is empty", name=" ")
        self.refused("'book' is not among the objects perception detected", name="book")
        self.refused("the object there is 'soap2'", name="soap")
        self.refused("no dropbox seen at the place position", place=(10.0, 10.0, 0.605))
        # the other arm's box: refused by planning (on the planner thread, within the budget), clouds flowing
        # (or the budget ran out first on a busy machine: refused all the same, in bounded time)
        n_clouds = len(self.clouds)
        resp = self.refused("failed", arm="right")
        self.assertRegex(resp.message, r"out of reach of the right arm|budget")
        self.assertGreater(len(self.clouds), n_clouds, "no cloud while the request was planned")

    def test_4_a_second_request_while_picking_is_refused_and_clouds_keep_flowing(self):
        self.publish_map()
        answers = {}
        first = threading.Thread(target=lambda: answers.update(first=self.request()))
        n_clouds = len(self.clouds)
        first.start()
        time.sleep(2.0)
        second = self.request()
        self.assertFalse(second.success)
        self.assertIn("busy", second.message)
        first.join(timeout=240)
        self.assertFalse(first.is_alive(), "the first pick never answered")
        self.assertTrue(answers["first"].success, answers["first"].message)
        self.assertIn("placed soap2", answers["first"].message)
        self.assertGreater(len(self.clouds) - n_clouds, 20, "clouds stopped while the arm moved")
        self.assert_at_rest()

    def test_5_still_serving(self):
        """After all that the node answers at once, and still from perception only: soap2 is in the box now, and
        the detections published before say it stood on the table; a pose near nothing is refused."""
        self.publish_map(target="soap")
        self.refused("arm_name", arm="")
        self.refused("the pick pose is", name="soap", pick=(0.7, 0.3, 0.7))


if __name__ == "__main__":
    rospy.init_node("pick_place_service_check")
    rostest.rosrun("pr2_perception", "pick_place_service", PickPlaceService, sys.argv)
