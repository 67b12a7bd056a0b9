#!/usr/bin/env python3
"""rostest node, the hostile-input suite against a running perception_node (perception_robustness.launch):

- bad clouds, one at a time: each must give its one clear warning on /rosout and no detection;
- /test_scene_num of the wrong type (true, 2.9, 'abc'): refused by name, retried at a limited rate, no YAML written,
  and an output file of another scene is never replaced;
- afterwards, a good cloud of scene 2 still gives the right objects, and the right scene number writes its YAML.
"""
import os
import sys
import threading
import time
import unittest

import numpy as np
import rospy
import rostest
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import PointCloud2, PointField

from pr2_perception.msg import DetectedObjectsArray
from pr2_perception.perception.cloud import array_to_cloud_msg
from pr2_perception.sim.camera_config import CameraConfig
from pr2_perception.sim.world import Simulator

SCENE = 2


def scene_cloud():
    with Simulator(camera=CameraConfig(), seed=3) as sim:
        sim.load_scene(SCENE)
        return sim.capture().points, set(sim.object_names())


def _field(msg, name, **changes):
    msg.fields = [PointField(f.name, changes.get("offset", f.offset), changes.get("datatype", f.datatype),
                             changes.get("count", f.count)) if f.name == name else f for f in msg.fields]
    return msg


def bad_clouds(good):
    """name -> (message, words its warning must contain)."""
    small = good[:1000]
    no_z = array_to_cloud_msg(small)
    no_z.fields = [f for f in no_z.fields if f.name != "z"]
    truncated = array_to_cloud_msg(small)
    truncated.data = truncated.data[:100]
    lying_endian = array_to_cloud_msg(small)
    lying_endian.is_bigendian = sys.byteorder == "little"
    rng = np.random.default_rng(0)
    return {
        "empty": (array_to_cloud_msg(np.zeros((0, 4), np.float32)), ["nothing found", "empty cloud"]),
        "all_nan": (array_to_cloud_msg(np.full((1000, 4), np.nan, np.float32)), ["empty cloud (no finite points)"]),
        "no_z": (no_z, ["unreadable cloud", "no z field"]),
        "truncated": (truncated, ["unreadable cloud", "does not hold"]),
        "wrong_frame": (array_to_cloud_msg(good, frame_id="camera_link"), ["frame 'camera_link'", "skipped"]),
        "too_many_points": (array_to_cloud_msg(np.tile(good, (2, 1))), ["exceeds max_input_points"]),
        "unknown_datatype": (_field(array_to_cloud_msg(small), "x", datatype=42), ["unknown datatype 42"]),
        "rgb_uint8": (_field(array_to_cloud_msg(small), "rgb", datatype=PointField.UINT8),
                      ["'rgb' has datatype 2", "FLOAT32 (7) or UINT32"]),
        "rgb_uint16": (_field(array_to_cloud_msg(small), "rgb", datatype=PointField.UINT16),
                       ["'rgb' has datatype 4"]),
        "x_count_3": (_field(array_to_cloud_msg(small), "x", count=3), ["field 'x' has count 3"]),
        "big_endian_flag_lies": (lying_endian, ["is_bigendian", "not a sensor's cloud"]),
        "random_300k": (array_to_cloud_msg(np.column_stack([rng.uniform(-2, 2, (300_000, 3)),
                                                            np.zeros(300_000)]).astype(np.float32)),
                        ["nothing found"]),
    }


class Hostile(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.logs, cls.detections, cls.lock = [], [], threading.Lock()
        rospy.Subscriber("/rosout", Log, cls._on_log, queue_size=200)
        rospy.Subscriber("/detected_objects", DetectedObjectsArray, cls._on_detected, queue_size=10)
        cls.pub = rospy.Publisher("/pr2/world/points", PointCloud2, queue_size=1)
        deadline = time.time() + 60
        while cls.pub.get_num_connections() == 0 and time.time() < deadline:
            time.sleep(0.1)
        cls.good_points, cls.scene_objects = scene_cloud()
        cls.good = array_to_cloud_msg(cls.good_points)
        cls.out = rospy.get_param("~output_dir")

    @classmethod
    def _on_log(cls, msg):
        if msg.name.endswith("perception_node"):
            with cls.lock:
                cls.logs.append((time.time(), msg.msg))

    @classmethod
    def _on_detected(cls, msg):
        with cls.lock:
            cls.detections.append((time.time(), sorted(o.label for o in msg.objects)))

    def _wait_for_log(self, since, words, timeout=15.0):
        deadline = time.time() + timeout
        while time.time() < deadline:
            with self.lock:
                hits = [m for t, m in self.logs if t >= since and all(w in m for w in words)]
            if hits:
                return hits
            time.sleep(0.05)
        with self.lock:
            recent = [m for t, m in self.logs if t >= since]
        self.fail(f"no perception_node log with {words} in {timeout} s; got {recent[-5:]}")

    def _detections_since(self, since):
        with self.lock:
            return [labels for t, labels in self.detections if t >= since]

    def _good_cloud_gives_the_scene(self, timeout=60.0):
        deadline = time.time() + timeout
        while time.time() < deadline:
            since = time.time()
            self.pub.publish(self.good)
            time.sleep(1.0)
            for labels in self._detections_since(since):
                if set(labels) >= self.scene_objects and "unknown" not in labels:
                    return labels
        self.fail(f"perception_node does not give {sorted(self.scene_objects)} for a good cloud any more")

    def test_1_bad_clouds_each_refused_clearly_then_a_good_one(self):
        rospy.set_param("/test_scene_num", "not yet")   # no YAML while the clouds are bad
        for name, (msg, words) in bad_clouds(self.good_points).items():
            with self.subTest(cloud=name):
                since = time.time()
                self.pub.publish(msg)
                self._wait_for_log(since, words)
                time.sleep(0.3)
                self.assertFalse([d for d in self._detections_since(since) if d], f"{name} gave detections")
        self._good_cloud_gives_the_scene()

    def test_2_wrong_scene_numbers_are_refused_and_retried(self):
        path = os.path.join(self.out, f"output_{SCENE}.yaml")
        other = os.path.join(self.out, "output_1.yaml")
        with open(other, "w") as f:   # another scene's result, which `true` (= 1) must never overwrite
            f.write("object_list:\n- {test_scene_num: 7, object_name: keep_me}\n")
        for bad, words in ((True, ["/test_scene_num = True", "expected a whole number"]),
                           (2.9, ["/test_scene_num = 2.9", "expected a whole number"]),
                           ("abc", ["/test_scene_num = 'abc'", "expected a whole number"]),
                           (0, ["/test_scene_num = 0", "must be >= 1"])):
            with self.subTest(scene=bad):
                rospy.set_param("/test_scene_num", bad)
                since = time.time()
                for _ in range(4):
                    self.pub.publish(self.good)
                    time.sleep(0.5)
                hits = self._wait_for_log(since, words)
                self.assertGreaterEqual(len(hits), 2, "refused once, then quiet: it must keep saying so")
                self.assertFalse(os.path.exists(path))
        with open(other) as f:
            self.assertIn("keep_me", f.read())
        rospy.set_param("/test_scene_num", 1)   # the right type, but output_1.yaml holds scene 7's result
        since = time.time()
        for _ in range(6):
            self.pub.publish(self.good)
            time.sleep(0.5)
        self._wait_for_log(since, ["holds the result of scene 7", "not replaced"])
        with open(other) as f:
            self.assertIn("keep_me", f.read())
        rospy.set_param("/test_scene_num", SCENE)
        deadline = time.time() + 60
        while not os.path.exists(path) and time.time() < deadline:
            self.pub.publish(self.good)
            time.sleep(0.5)
        self.assertTrue(os.path.exists(path), "the right scene number never wrote its YAML")


if __name__ == "__main__":
    rospy.init_node("bad_cloud_check")
    rostest.rosrun("pr2_perception", "perception_robustness", Hostile, sys.argv)
