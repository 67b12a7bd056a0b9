"""Nodes started with bad parameters stop with one clear fatal message (exit 1), not a traceback; --help works
without a master."""
import os
import subprocess

import pytest

from ros_helpers import needs_workspace

pytestmark = needs_workspace


def _run(env, *args, timeout=90):
    return subprocess.run(["rosrun", "pr2_perception", *args], env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=timeout)


@pytest.mark.parametrize("params, expected", [
    (["_world:=no_such_world"], "no world 'no_such_world'"),
    (["_models_dir:=/no/such/folder"], "is not a folder"),
    (["_rate:=0"], "~rate = 0.0: must be > 0"),
    (["_width:=640.5"], "~width = 640.5: expected a whole number"),
    (["_noise:=maybe"], "~noise = 'maybe': expected true or false"),
])
def test_pr2_sim_bad_params_are_fatal_and_clear(master, params, expected):
    # a node name of its own: private params stay on the (module-wide) master after the node exits
    name = "pr2_sim_" + "".join(c if c.isalnum() else "_" for c in params[0])
    proc = _run(master, "pr2_sim", *params, f"__name:={name}")
    assert proc.returncode == 1, proc.stdout
    assert "cannot start" in proc.stdout and expected in proc.stdout, proc.stdout
    assert "Traceback" not in proc.stdout, proc.stdout


@pytest.mark.parametrize("script", ["pr2_sim", "perception_node", "synthetic_camera", "run_pipeline", "render_scene",
                                    "evaluate_scenes", "feature_capture.py", "train_svm.py", "tune_pipeline.py",
                                    "run_challenge"])
def test_help_without_master(script):
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:9")  # nothing listens there
    proc = _run(env, script, "--help", timeout=60)
    assert proc.returncode == 0, proc.stdout
    assert "usage" in proc.stdout.lower()
