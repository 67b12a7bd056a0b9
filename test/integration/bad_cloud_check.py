#!/usr/bin/env python3
"""rostest node: feed perception_node bad clouds, then a good one; the good one must still be processed."""
import sys
import threading
import unittest

import numpy as np
import rospy
import rostest
from sensor_msgs.msg import PointCloud2, PointField

from pr2_perception.perception.cloud import array_to_cloud_msg
from pr2_perception.msg import DetectedObjectsArray
from pr2_perception.sim.synthetic import render_tabletop


def bad_clouds():
    good = render_tabletop(seed=1).points
    empty = array_to_cloud_msg(np.zeros((0, 4), np.float32))
    nan = array_to_cloud_msg(np.full((1000, 4), np.nan, np.float32))
    no_z = array_to_cloud_msg(good[:1000])
    no_z.fields = [f for f in no_z.fields if f.name != "z"]
    truncated = array_to_cloud_msg(good[:1000])
    truncated.data = truncated.data[:100]
    wrong_frame = array_to_cloud_msg(good, frame_id="camera_link")
    huge = array_to_cloud_msg(np.tile(good, (2, 1)))            # 636k points > max_input_points 400k
    odd_type = array_to_cloud_msg(good[:1000])
    odd_type.fields[0] = PointField(name="x", offset=0, datatype=42, count=1)
    return {"empty": empty, "all_nan": nan, "no_z": no_z, "truncated": truncated, "wrong_frame": wrong_frame,
            "huge": huge, "unknown_datatype": odd_type}, array_to_cloud_msg(good)


class Robustness(unittest.TestCase):
    def test_bad_clouds_then_a_good_one(self):
        got = threading.Event()
        received = []

        def on_detected(msg):
            received.append(msg)
            if len(msg.objects) >= 5:
                got.set()

        rospy.Subscriber("/detected_objects", DetectedObjectsArray, on_detected)
        pub = rospy.Publisher("/pr2/world/points", PointCloud2, queue_size=10)
        deadline = rospy.Time.now() + rospy.Duration(60)
        while pub.get_num_connections() == 0 and rospy.Time.now() < deadline:
            rospy.sleep(0.1)
        bad, good = bad_clouds()
        for msg in bad.values():
            pub.publish(msg)
            rospy.sleep(1.0)  # one at a time: the node keeps only the newest cloud
        # none of the bad clouds may produce a detection with objects
        self.assertFalse(any(len(m.objects) for m in received), "a bad cloud produced detections")
        for _ in range(60):
            pub.publish(good)
            if got.wait(2.0):
                break
        self.assertTrue(got.is_set(), "perception_node stopped processing after the bad clouds")


if __name__ == "__main__":
    rospy.init_node("bad_cloud_check")
    rostest.rosrun("pr2_perception", "perception_robustness", Robustness, sys.argv)
