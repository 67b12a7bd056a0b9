"""Judging output YAML against ground truth: correct, wrong label, missing, arm/place checks."""
import numpy as np

from pr2_perception.manipulation.pick_list import Dropbox, PickItem
from pr2_perception.manipulation.pick_place import PickPlaceRequestData, make_yaml_dict, send_to_yaml
from pr2_perception.evaluation.scenes import judge_output

BOXES = [Dropbox("left", "red", (0.0, 0.71, 0.605)), Dropbox("right", "green", (0.0, -0.71, 0.605))]
TRUTH = {"soap": np.array([0.55, 0.0, 0.68]), "glue": np.array([0.62, 0.13, 0.70]),
         "book": np.array([0.59, 0.28, 0.72])}
PICKS = [PickItem("soap", "green"), PickItem("glue", "red"), PickItem("book", "red")]


def write(tmp_path, entries):
    return send_to_yaml(tmp_path / "output_2.yaml", [make_yaml_dict(PickPlaceRequestData(2, *e)) for e in entries])


def test_correct_wrong_and_missing(tmp_path):
    path = write(tmp_path, [
        ("soap", "right", (0.556, 0.004, 0.682), (0.0, -0.71, 0.605)),   # 7 mm off: correct
        ("glue", "left", (0.59, 0.279, 0.72), (0.0, 0.71, 0.605)),        # at the book: wrong label
    ])
    score = judge_output(path, 2, PICKS, BOXES, TRUTH)
    soap, glue, book = score.items
    assert soap.correct and soap.arm_ok and soap.place_ok and abs(soap.centroid_error_m - 0.0075) < 1e-3
    assert glue.wrong_label and glue.nearest_object == "book" and not glue.correct
    assert not book.in_yaml
    assert score.n_correct == 1 and score.n_wrong == 1
    assert score.summary()["missing"] == 1


def test_far_pose_wrong_arm_or_box_is_not_correct(tmp_path):
    path = write(tmp_path, [
        ("soap", "right", (0.55, 0.0, 0.74), (0.0, -0.71, 0.605)),    # 6 cm above: nearest soap, but too far
        ("glue", "right", (0.62, 0.13, 0.70), (0.0, 0.71, 0.605)),    # wrong arm
        ("book", "left", (0.59, 0.28, 0.72), (0.0, -0.71, 0.605)),    # wrong dropbox
    ])
    score = judge_output(path, 2, PICKS, BOXES, TRUTH)
    assert not score.items[0].correct and not score.items[0].wrong_label
    assert score.items[1].correct and not score.items[1].arm_ok
    assert score.items[2].correct and not score.items[2].place_ok
    assert score.n_correct == 0


def test_missing_file_scores_nothing(tmp_path):
    score = judge_output(tmp_path / "none.yaml", 2, PICKS, BOXES, TRUTH)
    assert score.n_correct == 0 and not any(i.in_yaml for i in score.items)
