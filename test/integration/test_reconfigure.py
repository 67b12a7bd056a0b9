"""perception_node's live tuning (rostest reconfigure.launch with the fixture's model)."""
from pathlib import Path

from ros_helpers import needs_workspace, run_rostest

LAUNCH = Path(__file__).with_name("reconfigure.launch")


@needs_workspace
def test_live_tuning(trained_model, tmp_path):
    run_rostest(LAUNCH, tmp_path, [f"model:={trained_model}"])
