#!/usr/bin/env python3
"""rostest node: wait for output_<scene>.yaml, then check every pick-list item against the simulator's truth:
present, right label (pick pose at that object), right arm and place pose, pick pose within 3 cm of the object's
visible-surface centroid. The truth comes from an in-process copy of the same world (~world: test<n> or a random
layout's layout_<seed>; evaluation only). With ~execute, every item must end in its dropbox, nothing knocked."""
import os
import sys
import time
import unittest

import rospy
import rostest

from pr2_perception.manipulation.pick_list import parse_dropboxes, parse_pick_list
from pr2_perception.manipulation.pick_place import output_filename
from pr2_perception.evaluation.scenes import judge_output, true_surface_centroids
from pr2_perception.sim.camera import CameraConfig
from pr2_perception.sim.world import Simulator


class SceneFlow(unittest.TestCase):
    def test_output_yaml_matches_ground_truth(self):
        scene = int(rospy.get_param("~scene"))
        path = output_filename(scene, rospy.get_param("~output_dir"))
        deadline = time.time() + 180
        while not os.path.exists(path) and time.time() < deadline and not rospy.is_shutdown():
            time.sleep(0.5)
        self.assertTrue(os.path.exists(path), f"{path} not written within 180 s")
        dropboxes = parse_dropboxes(rospy.get_param("/dropbox"))
        pick_list = parse_pick_list(rospy.get_param("/object_list"), dropboxes)
        with Simulator(camera=CameraConfig(noise=False)) as sim:
            sim.load_scene(rospy.get_param("~world", scene))
            truth = true_surface_centroids(sim, sim.object_names())
        score = judge_output(path, scene, pick_list, dropboxes, truth, match_radius_m=0.03)
        for item in score.items:
            with self.subTest(item=item.name):
                self.assertTrue(item.in_yaml, f"{item.name} missing from {path}")
                self.assertFalse(item.wrong_label, f"{item.name}: pick pose is at {item.nearest_object}")
                self.assertTrue(item.correct, f"{item.name}: pick pose not within 3 cm of its centroid")
                self.assertTrue(item.arm_ok and item.place_ok, f"{item.name}: wrong arm or place pose")
        self.assertEqual(score.n_correct, len(pick_list))
        if rospy.get_param("~execute", False):
            self.check_execution(scene, pick_list)

    def check_execution(self, scene, pick_list):
        """With ~execute, every pick-list item must end in its dropbox (pr2_sim's outcome report: simulator truth),
        whatever retries pr2_mover needed, and no pick may knock anything over."""
        import yaml
        path = os.path.join(rospy.get_param("~output_dir"), f"execution_{scene}.yaml")
        deadline = time.time() + float(rospy.get_param("~execution_timeout_s", 400))
        picks, names = [], [item.name for item in pick_list]
        while time.time() < deadline and not rospy.is_shutdown():
            if os.path.exists(path):
                with open(path) as f:
                    picks = (yaml.safe_load(f) or {}).get("picks") or []
                if {p["object_name"] for p in picks if p["success"]} >= set(names):
                    break
            time.sleep(1.0)
        placed = {p["object_name"] for p in picks if p["success"]}
        for name in names:
            with self.subTest(item=name):
                tries = [p["message"] for p in picks if p["object_name"] == name]
                self.assertIn(name, placed, f"{name} not placed; attempts: {tries}")
        for pick in picks:
            with self.subTest(pick=pick["object_name"]):
                self.assertEqual(pick["knocked"], [])


if __name__ == "__main__":
    rospy.init_node("scene_check")
    rostest.rosrun("pr2_perception", "scene_flow", SceneFlow, sys.argv)
