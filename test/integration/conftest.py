"""Fixtures for the integration tests: a private loopback master and a small trained model."""
import os
import subprocess
import sys
import time
import socket

import pytest

from ros_helpers import SCRIPTS, TEST_CAPTURES, free_port, ros_env


@pytest.fixture(scope="module")
def master(tmp_path_factory):
    """A rosmaster of our own on a free loopback port; yields the environment that points at it."""
    port = free_port()
    env = ros_env(tmp_path_factory.mktemp("master"), ROS_MASTER_URI=f"http://127.0.0.1:{port}")
    proc = subprocess.Popen(["rosmaster", "--core", "-p", str(port)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 30
    while time.time() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.2)
    else:
        proc.kill()
        pytest.fail("rosmaster did not start")
    yield env
    proc.terminate()
    proc.wait(timeout=10)


@pytest.fixture(scope="session")
def trained_model(tmp_path_factory):
    """A model trained the way users do it: feature_capture.py --in-process, then train_svm.py."""
    out = tmp_path_factory.mktemp("model")
    env = dict(os.environ, OMP_NUM_THREADS="1")
    capture = subprocess.run(
        [sys.executable, str(SCRIPTS / "feature_capture.py"), "--in-process", "--captures", str(TEST_CAPTURES),
         "--jobs", "2", "--no-progress", "--out", str(out / "training_set.npz")],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)
    assert capture.returncode == 0, capture.stdout[-3000:]
    train = subprocess.run(
        [sys.executable, str(SCRIPTS / "train_svm.py"), "--training-set", str(out / "training_set.npz"),
         "--out", str(out / "model.npz"), "--no-plots"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=600)
    assert train.returncode == 0, train.stdout[-3000:]
    return out / "model.npz"


