#!/usr/bin/env python3
"""rostest node: messages and services import and serialise; a published cloud converts and yields the objects."""
import io
import sys
import unittest

import rospy
import rostest
from sensor_msgs.msg import PointCloud2


class CatkinWiring(unittest.TestCase):
    def test_messages_import_and_round_trip(self):
        from pr2_perception.msg import DetectedObject, DetectedObjectsArray
        from pr2_perception.srv import PickPlace, PickPlaceRequest, PickPlaceResponse
        from pr2_perception.perception.cloud import array_to_cloud_msg, make_points
        obj = DetectedObject(label="soap", cloud=array_to_cloud_msg(make_points([[0.5, 0.0, 0.7]])))
        buf = io.BytesIO()
        DetectedObjectsArray(objects=[obj]).serialize(buf)
        back = DetectedObjectsArray().deserialize(buf.getvalue())
        self.assertEqual(back.objects[0].label, "soap")
        self.assertEqual(back.objects[0].cloud.width, 1)
        req = PickPlaceRequest()
        self.assertEqual(req.__slots__, ["test_scene_num", "object_name", "arm_name", "pick_pose", "place_pose"])
        self.assertEqual(PickPlaceResponse.__slots__, ["success", "message"])
        self.assertIs(PickPlace._request_class, PickPlaceRequest)

    def test_cloud_from_node_goes_through_pipeline(self):
        from pr2_perception.perception.cloud import cloud_msg_to_array
        from pr2_perception.perception.pipeline import PerceptionPipeline
        msg = rospy.wait_for_message("/pr2/world/points", PointCloud2, timeout=60)
        self.assertEqual(msg.header.frame_id, "world")
        self.assertEqual([f.name for f in msg.fields], ["x", "y", "z", "rgb"])
        points = cloud_msg_to_array(msg)
        self.assertGreater(len(points), 200000)
        result = PerceptionPipeline().run(points)
        self.assertIsNone(result.reason)
        self.assertEqual(len(result.clusters), 5)


if __name__ == "__main__":
    rospy.init_node("catkin_wiring_check")
    rostest.rosrun("pr2_perception", "catkin_wiring", CatkinWiring, sys.argv)
