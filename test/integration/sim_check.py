#!/usr/bin/env python3
"""rostest node for pr2_sim: cloud fields/frame/size, image, joint states, and turning through the world joint."""
import math
import sys
import unittest

import rospy
import rostest
import tf2_ros
from sensor_msgs.msg import Image, JointState, PointCloud2
from std_msgs.msg import Float64


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class SimScene1(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tf_buffer = tf2_ros.Buffer()
        cls.tf_listener = tf2_ros.TransformListener(cls.tf_buffer)

    def camera_yaw(self):
        t = self.tf_buffer.lookup_transform("world", "head_camera_link", rospy.Time(0), rospy.Duration(30))
        return yaw_of(t.transform.rotation)

    def test_1_cloud(self):
        from pr2_perception.perception.cloud import cloud_msg_to_array
        msg = rospy.wait_for_message("/pr2/world/points", PointCloud2, timeout=120)
        self.assertEqual(msg.header.frame_id, "world")
        self.assertEqual([f.name for f in msg.fields], ["x", "y", "z", "rgb"])
        points = cloud_msg_to_array(msg)
        self.assertGreater(len(points), 100000)
        # the table top is in front of the robot at z 0.61: many points there
        on_table = points[(abs(points[:, 2] - 0.61) < 0.01) & (points[:, 0] > 0.35) & (points[:, 0] < 0.85)]
        self.assertGreater(len(on_table), 10000)

    def test_2_image_and_joints(self):
        img = rospy.wait_for_message("/camera/rgb/image_raw", Image, timeout=60)
        self.assertEqual((img.width, img.height, img.encoding), (640, 480, "rgb8"))
        joints = rospy.wait_for_message("/joint_states", JointState, timeout=60)
        self.assertIn("world_joint", joints.name)

    def test_3_turns_on_world_joint_command(self):
        self.assertAlmostEqual(self.camera_yaw(), 0.0, delta=0.02)
        pub = rospy.Publisher("/pr2/world_joint_controller/command", Float64, queue_size=1, latch=True)
        pub.publish(Float64(1.0))
        deadline = rospy.Time.now() + rospy.Duration(90)
        yaw = self.camera_yaw()
        while abs(yaw - 1.0) > 0.02 and rospy.Time.now() < deadline:
            rospy.sleep(0.5)
            yaw = self.camera_yaw()
        self.assertAlmostEqual(yaw, 1.0, delta=0.02)
        pub.publish(Float64(0.0))


if __name__ == "__main__":
    rospy.init_node("sim_check")
    rostest.rosrun("pr2_perception", "sim_scene1", SimScene1, sys.argv)
