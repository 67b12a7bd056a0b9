"""scripts/run_challenge: the two-tier challenge world, seen from both sides, merged into output_challenge.yaml, then
picked facing each side into the dropboxes in front."""
import json
import subprocess
import sys

import yaml

from ros_helpers import SCRIPTS


def test_challenge_world_from_both_sides(trained_model, tmp_path):
    proc = subprocess.run([sys.executable, str(SCRIPTS / "run_challenge"), "--model", str(trained_model),
                           "--results", str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert "heading +90 deg" in proc.stdout and "heading -90 deg" in proc.stdout
    entries = yaml.safe_load((tmp_path / "output_challenge.yaml").read_text())["object_list"]
    summary = json.loads((tmp_path / "challenge_summary.json").read_text())
    assert summary["wrong_labels"] == 0 and summary["knocked_by_turning"] == []
    # objects on both sides and both tiers (measured: 8 of 8 with make demo's model; 7 of 8 before half the
    # training views were relit, the book unknown: see README)
    assert summary["correctly_labelled"] >= 7, proc.stdout[-3000:]
    by_name = {e["object_name"]: e for e in entries}
    assert {e["test_scene_num"] for e in entries} == {4}
    lefts = [n for n in ("biscuits", "book", "eraser", "glue") if n in by_name]
    rights = [n for n in ("snacks", "soap", "soap2", "sticky_notes") if n in by_name]
    assert lefts and rights
    # facing the left wing the right arm has the boxes on its side, facing the right wing the left arm
    assert all(by_name[n]["arm_name"] == "right" and by_name[n]["pick_pose"]["position"]["y"] > 0.4 for n in lefts)
    assert all(by_name[n]["arm_name"] == "left" and by_name[n]["pick_pose"]["position"]["y"] < -0.4 for n in rights)
    assert any(by_name[n]["pick_pose"]["position"]["z"] > 0.85 for n in by_name)    # something on the upper tier
    # picking: every request ran and is in executed_requests_challenge.yaml; what was placed is really in its box
    # (the upper tier is out of reach with the gripper down: README)
    picks = summary["picks"]
    executed = yaml.safe_load((tmp_path / "executed_requests_challenge.yaml").read_text())["object_list"]
    assert {e["object_name"] for e in executed} == set(picks["placed"]) | set(picks["failed"])
    assert set(picks["in_correct_box"]) <= set(picks["placed"]) and picks["knocked_by_picking"] == []
    assert len(picks["in_correct_box"]) >= 2, proc.stdout[-3000:]


def test_a_missing_world_is_one_clear_line(trained_model, tmp_path):
    proc = subprocess.run([sys.executable, str(SCRIPTS / "run_challenge"), "--model", str(trained_model),
                           "--world", "no_such_world", "--results", str(tmp_path)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=120)
    assert proc.returncode == 2
    assert "no world 'no_such_world'" in proc.stdout and "Traceback" not in proc.stdout
    assert not (tmp_path / "output_challenge.yaml").exists()
