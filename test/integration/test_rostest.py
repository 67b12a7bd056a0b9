"""Run every self-contained rostest file (*.test) in this folder under pytest, so its results count in pytest's
summary line. Launch files that need arguments (*.launch here, e.g. a trained model) have their own pytest files."""
import glob
import os

import pytest

from ros_helpers import needs_workspace, run_rostest

HERE = os.path.dirname(os.path.abspath(__file__))
TEST_FILES = sorted(glob.glob(os.path.join(HERE, "*.test")))


@needs_workspace
@pytest.mark.parametrize("test_file", TEST_FILES, ids=[os.path.basename(t) for t in TEST_FILES])
def test_rostest(test_file, tmp_path):
    run_rostest(test_file, tmp_path)
