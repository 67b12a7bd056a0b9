#!/usr/bin/env python3
"""rostest node for feature_capture over the pr2_sim training services (training_services.test)."""
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np
import rospy
import rostest

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.join(HERE, "..", "..", "scripts", "feature_capture.py")


class TrainingServices(unittest.TestCase):
    def test_1_feature_capture_script(self):
        from pr2_perception.training.training_set import TrainingSet
        with tempfile.TemporaryDirectory() as tmp:
            out = os.path.join(tmp, "training_set.npz")
            proc = subprocess.run([sys.executable, SCRIPT, "--models", "soap", "glue", "--captures", "2",
                                   "--out", out, "--no-progress", "--timeout", "40"],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=50)
            self.assertEqual(proc.returncode, 0, proc.stdout)
            self.assertIn("4 samples of 2 models", proc.stdout)
            data = TrainingSet.load(out)
        self.assertEqual(data.labels.tolist(), ["soap", "soap", "glue", "glue"])
        self.assertEqual(data.settings["source"], "ros")
        self.assertEqual(data.model_counts.tolist(), [2, 2])
        self.assertEqual(data.failed_captures.tolist(), [0, 0])
        self.assertTrue(np.isfinite(data.features).all())
        self.assertEqual(data.features.shape[1], data.feature_config.n_features)
        self.assertTrue(all(len(c) >= 30 for c in data.clusters))

    def test_2_unknown_model_is_refused(self):
        from pr2_perception.ros.training_client import RosServiceSource
        from pr2_perception.training.capture import CaptureError, CaptureSettings, capture_training_set
        source = RosServiceSource(timeout_s=40)
        with self.assertRaises(CaptureError) as caught:
            capture_training_set(CaptureSettings(models=("no_such_model",), captures=1), source=source,
                                 progress=False)
        self.assertIn("no_such_model", str(caught.exception))


if __name__ == "__main__":
    rospy.init_node("training_check")
    rostest.rosrun("pr2_perception", "training_services", TrainingServices, sys.argv)
