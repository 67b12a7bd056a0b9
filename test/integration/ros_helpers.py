"""Helpers for the integration tests: the workspace check, a loopback ROS environment, and a runner that executes
a rostest launch file and reads its JUnit results back (so rostests count in pytest's summary)."""
import glob
import os
import shutil
import socket
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = ROOT / "scripts"
HAVE_WORKSPACE = shutil.which("rostest") is not None and "ROS_PACKAGE_PATH" in os.environ
needs_workspace = pytest.mark.skipif(
    not HAVE_WORKSPACE, reason="needs the built workspace: run through `make test` (tools/run_tests.sh)")
# captures per object for the test model: the default. Measured: with 15, scene 3's sticky_notes and eraser fall
# below the node's 0.6 confidence and are left out; 50 take ~7 s to capture here.
TEST_CAPTURES = 50


def ros_env(tmp_path, **extra):
    env = dict(os.environ, ROS_IP="127.0.0.1", ROS_HOME=str(tmp_path / "ros_home"), **extra)
    env.pop("ROS_HOSTNAME", None)
    return env


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_rostest(launch_file, tmp_path, args=(), timeout=900):
    """Run `rostest` on a launch file (its own master on a free port) and assert on its JUnit results."""
    proc = subprocess.run(
        ["rostest", "--results-base-dir", str(tmp_path / "results"), str(launch_file), *args],
        env=ros_env(tmp_path), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=timeout)
    output = proc.stdout[-8000:]
    reports = glob.glob(str(tmp_path / "results" / "**" / "*.xml"), recursive=True)
    assert reports, f"rostest wrote no results (exit {proc.returncode}):\n{output}"
    tests = failures = errors = 0
    for report in reports:
        root = ET.parse(report).getroot()
        for suite in ([root] if root.tag == "testsuite" else root.iter("testsuite")):
            tests += int(suite.get("tests", 0))
            failures += int(suite.get("failures", 0))
            errors += int(suite.get("errors", 0))
    assert tests > 0, f"rostest ran no test:\n{output}"
    assert failures == 0 and errors == 0 and proc.returncode == 0, (
        f"rostest: {tests} tests, {failures} failures, {errors} errors (exit {proc.returncode}):\n{output}")
