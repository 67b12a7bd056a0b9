#!/usr/bin/env python3
"""rostest node for perception_node's dynamic_reconfigure server (reconfigure.launch)."""
import sys
import threading
import time
import unittest

import rospy
import rostest
from dynamic_reconfigure import DynamicReconfigureParameterException
from dynamic_reconfigure.client import Client
from rosgraph_msgs.msg import Log
from sensor_msgs.msg import PointCloud2


class Reconfigure(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.lock = threading.Lock()
        cls.clouds, cls.logs = [], []
        rospy.Subscriber("/pcl_downsampled", PointCloud2, cls._on_cloud, queue_size=5)
        rospy.Subscriber("/rosout", Log, cls._on_log, queue_size=100)
        cls.client = Client("/perception_node", timeout=60)
        # the client fills its type table just after its description (a race in dynamic_reconfigure's client):
        # wait for both before the first update
        cls.client.get_parameter_descriptions(timeout=30)
        deadline = time.time() + 30
        while "voxel_grid_leaf_size_m" not in getattr(cls.client, "_param_types", {}) and time.time() < deadline:
            time.sleep(0.1)

    @classmethod
    def _on_cloud(cls, msg):
        with cls.lock:
            cls.clouds.append((time.time(), msg.width * msg.height))

    @classmethod
    def _on_log(cls, msg):
        if msg.name.endswith("perception_node"):
            with cls.lock:
                cls.logs.append((time.time(), msg.msg))

    def _points_after(self, since, timeout=30.0):
        """The point count of a /pcl_downsampled cloud that started after `since` (the second one received)."""
        deadline = time.time() + timeout
        while time.time() < deadline:
            with self.lock:
                later = [n for t, n in self.clouds if t > since]
            if len(later) >= 2:
                return later[1]
            time.sleep(0.1)
        self.fail("no /pcl_downsampled cloud")

    def _log_after(self, since, words, timeout=10.0):
        deadline = time.time() + timeout
        while time.time() < deadline:
            with self.lock:
                hits = [m for t, m in self.logs if t > since and all(w in m for w in words)]
            if hits:
                return hits[0]
            time.sleep(0.1)
        self.fail(f"no log with {words}")

    def test_1_leaf_size_changes_live(self):
        start = self.client.get_configuration(timeout=30)
        self.assertAlmostEqual(start["voxel_grid_leaf_size_m"], 0.01)   # from config/perception.yaml
        before = self._points_after(time.time())
        self.client.update_configuration({"voxel_grid_leaf_size_m": 0.02})
        after = self._points_after(time.time())
        self.assertLess(after, 0.5 * before, f"{before} points at 1 cm, {after} at 2 cm")
        self.client.update_configuration({"voxel_grid_leaf_size_m": 0.01})
        self.assertGreater(self._points_after(time.time()), 0.8 * before)

    def test_2_invalid_values_are_refused_and_the_old_ones_stay(self):
        for change, words in (({"voxel_grid_leaf_size_m": -0.01}, ["voxel_grid_leaf_size_m = -0.01: must be > 0"]),
                              ({"clustering_min_cluster_size": 30000}, ["clustering_min_cluster_size = 30000"]),
                              ({"filter_stages": "passthrough,median"}, ["filter_stages = 'median'"]),
                              ({"backend": "cuda"}, ["backend = 'cuda'"])):
            with self.subTest(change=change):
                since = time.time()
                kept = self.client.update_configuration(change)
                self.assertIn("reconfigure refused", self._log_after(since, words))
                self.assertAlmostEqual(kept["voxel_grid_leaf_size_m"], 0.01)
                self.assertEqual(kept["clustering_min_cluster_size"], 8)
                self.assertEqual(self.client.get_configuration(timeout=10)["backend"], "auto")
        with self.assertRaises(DynamicReconfigureParameterException):   # a wrong type never reaches the node
            self.client.update_configuration({"voxel_grid_min_points_per_voxel": "many"})
        self.assertGreater(self._points_after(time.time()), 100)   # still serving


if __name__ == "__main__":
    rospy.init_node("reconfigure_check")
    rostest.rosrun("pr2_perception", "reconfigure", Reconfigure, sys.argv)
