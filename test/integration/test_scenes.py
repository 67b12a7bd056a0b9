"""The whole flow, one rostest per scene: pr2_sim + perception_node with a model trained by the fixture, judged
against the simulator's ground truth (scene_check.py)."""
from pathlib import Path

import pytest

from ros_helpers import needs_workspace, run_rostest

LAUNCH = Path(__file__).with_name("scene_flow.launch")


@needs_workspace
@pytest.mark.parametrize("scene", [1, 2, 3])
def test_scene_flow(scene, trained_model, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    run_rostest(LAUNCH, tmp_path, [f"scene:={scene}", f"model:={trained_model}", f"output_dir:={out}"])
    assert (out / f"output_{scene}.yaml").exists()


@needs_workspace
def test_scene1_pick_and_place(trained_model, tmp_path):
    """~execute: after the YAML, pr2_mover looks around, then calls pick_place_routine, perceiving again before
    each request; all three items must end in their dropboxes with nothing knocked over."""
    out = tmp_path / "out"
    out.mkdir()
    run_rostest(LAUNCH, tmp_path, ["scene:=1", f"model:={trained_model}", f"output_dir:={out}", "execute:=true"])
    assert (out / "execution_1.yaml").exists() and (out / "executed_requests_1.yaml").exists()


# a small random layout (4 objects, both arms, two of them reached across from the other side; placed in full by
# bench/layouts_bench.py)
LAYOUT_SEED = 38


@needs_workspace
def test_random_layout_pick_and_place(trained_model, tmp_path):
    """launch layout:=SEED: pr2_sim makes the seeded layout and sets its pick list; every item must be labelled
    right and end in its dropbox, nothing knocked over."""
    out = tmp_path / "out"
    out.mkdir()
    run_rostest(LAUNCH, tmp_path, [f"layout:={LAYOUT_SEED}", f"model:={trained_model}", f"output_dir:={out}",
                                   "execute:=true"])
    scene = 100 + LAYOUT_SEED
    assert (out / f"output_{scene}.yaml").exists() and (out / f"execution_{scene}.yaml").exists()
