"""Run every rostest file in this folder under pytest, so its results count in pytest's summary line.

Each .test file is launched with `rostest` (its own master on a free loopback port) and its JUnit results are read
back: the pytest case fails when rostest reports an error or failure, or ran no test at all.
"""
import glob
import os
import shutil
import subprocess
import xml.etree.ElementTree as ET

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
TEST_FILES = sorted(glob.glob(os.path.join(HERE, "*.test")))

pytestmark = pytest.mark.skipif(
    shutil.which("rostest") is None or "ROS_PACKAGE_PATH" not in os.environ,
    reason="rostest needs the built workspace: run through `make test` (tools/run_tests.sh sources .ws/devel)")


@pytest.mark.parametrize("test_file", TEST_FILES, ids=[os.path.basename(t) for t in TEST_FILES])
def test_rostest(test_file, tmp_path):
    env = dict(os.environ, ROS_IP="127.0.0.1", ROS_HOME=str(tmp_path / "ros_home"))
    env.pop("ROS_HOSTNAME", None)
    proc = subprocess.run(
        ["rostest", "--results-base-dir", str(tmp_path / "results"), "pr2_perception", os.path.basename(test_file)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=900)
    output = proc.stdout[-6000:]
    reports = glob.glob(str(tmp_path / "results" / "**" / "*.xml"), recursive=True)
    assert reports, f"rostest wrote no results (exit {proc.returncode}):\n{output}"
    tests = failures = errors = 0
    for report in reports:
        root = ET.parse(report).getroot()
        suites = [root] if root.tag == "testsuite" else root.iter("testsuite")
        for suite in suites:
            tests += int(suite.get("tests", 0))
            failures += int(suite.get("failures", 0))
            errors += int(suite.get("errors", 0))
    assert tests > 0, f"rostest ran no test:\n{output}"
    assert failures == 0 and errors == 0 and proc.returncode == 0, (
        f"rostest: {tests} tests, {failures} failures, {errors} errors (exit {proc.returncode}):\n{output}")
