"""Nodes started with bad parameters stop with one clear fatal message (exit 1), not a traceback; --help works
without a master."""
import os
import shutil
import socket
import subprocess
import time

import pytest

pytestmark = pytest.mark.skipif(
    shutil.which("rosrun") is None or "ROS_PACKAGE_PATH" not in os.environ,
    reason="needs the built workspace: run through `make test` (tools/run_tests.sh sources .ws/devel)")


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def master(tmp_path_factory):
    port = _free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_IP="127.0.0.1",
               ROS_HOME=str(tmp_path_factory.mktemp("ros_home")))
    env.pop("ROS_HOSTNAME", None)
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


def _run(env, *args, timeout=90):
    return subprocess.run(["rosrun", "pr2_perception", *args], env=env, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=timeout)


@pytest.mark.parametrize("params, expected", [
    (["_world:=no_such_world"], "no world 'no_such_world'"),
    (["_models_dir:=/no/such/folder"], "is not a folder"),
    (["_rate:=0"], "~rate must be > 0"),
])
def test_pr2_sim_bad_params_are_fatal_and_clear(master, params, expected):
    proc = _run(master, "pr2_sim", *params)
    assert proc.returncode == 1, proc.stdout
    assert "cannot start" in proc.stdout and expected in proc.stdout, proc.stdout
    assert "Traceback" not in proc.stdout, proc.stdout


@pytest.mark.parametrize("script", ["pr2_sim", "synthetic_camera", "run_pipeline", "render_scene"])
def test_help_without_master(script):
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:9")  # nothing listens there
    proc = _run(env, script, "--help", timeout=60)
    assert proc.returncode == 0, proc.stdout
    assert "usage" in proc.stdout.lower()
