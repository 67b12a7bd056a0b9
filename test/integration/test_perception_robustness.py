"""perception_node survives bad clouds (rostest perception_robustness.launch with the fixture's model)."""
from pathlib import Path

from ros_helpers import needs_workspace, run_rostest

LAUNCH = Path(__file__).with_name("perception_robustness.launch")


@needs_workspace
def test_bad_clouds_never_kill_the_node(trained_model, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    run_rostest(LAUNCH, tmp_path, [f"model:={trained_model}", f"output_dir:={out}"])
