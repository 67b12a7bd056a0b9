"""Splitting clusters that hold several objects (perception.splitting), against the synthetic frames' per-point truth.

The classifier is trained on each box alone (several yaws, places and noise seeds, plus partly hidden views, as
feature_capture does); the tests then put boxes next to each other, closer than the cluster tolerance.
"""
import dataclasses

import numpy as np
import pytest

from pr2_perception.labels import UNKNOWN_LABEL
from pr2_perception.perception.classifier import ObjectClassifier
from pr2_perception.perception.config import PipelineConfig
from pr2_perception.perception.features import FeatureConfig, extract_features
from pr2_perception.perception.pipeline import PerceptionPipeline
from pr2_perception.perception.recognition import ObjectRecognizer
from pr2_perception.perception.splitting import concavity
from pr2_perception.sim.synthetic import Box, object_surface_centroid, render_tabletop
from pr2_perception.training.capture import partial_view

FEATURES = FeatureConfig(include_shape=True)
RED = dict(size=(0.08, 0.10, 0.12), color=(200, 40, 40), color2=(250, 250, 250))
BLUE = dict(size=(0.12, 0.07, 0.07), color=(40, 90, 200), color2=(250, 250, 250))
GREEN = dict(size=(0.06, 0.06, 0.18), color=(30, 140, 60), color2=(240, 210, 40))
KINDS = {"red": RED, "blue": BLUE, "green": GREEN}


@pytest.fixture(scope="module")
def recognizer():
    return trained_recognizer()


def trained_recognizer():
    pipe = PerceptionPipeline(PipelineConfig(), backend="auto")
    rng = np.random.default_rng(0)
    X, y = [], []
    for name, kind in KINDS.items():
        for k, yaw in enumerate(np.linspace(0, np.pi, 6, endpoint=False)):
            for x, yy in ((0.5, -0.15), (0.65, 0.15)):
                frame = render_tabletop([Box(name, x, yy, yaw=yaw, **kind)], seed=k)
                clusters = pipe.run(frame.points).clusters
                assert len(clusters) == 1
                for cluster in (clusters[0], partial_view(clusters[0], rng)):
                    if cluster is not None:
                        X.append(extract_features(cluster, FEATURES, pipe.backend))
                        y.append(name)
    classifier = ObjectClassifier(FEATURES).fit(np.array(X), np.array(y))
    return ObjectRecognizer(pipe, classifier, min_confidence=0.6)


def side_by_side(first, second, gap_m, yaw, behind=False, x=0.58, y=0.0):
    """Two boxes `gap_m` apart face to face, both turned by `yaw`: beside each other across the camera's view
    (along their own y axes), or the second behind the first (along their x axes, away from the camera)."""
    a, b = KINDS[first], KINDS[second]
    axis = 0 if behind else 1
    direction = np.array([np.cos(yaw), np.sin(yaw)]) if behind else np.array([-np.sin(yaw), np.cos(yaw)])
    offset = (a["size"][axis] + b["size"][axis]) / 2 + gap_m
    return [Box(first, x, y, yaw=yaw, **a),
            Box(second + "_2" if second == first else second, *(np.array([x, y]) + offset * direction), yaw=yaw, **b)]


def truth_of(frame, obj):
    labels = frame.labels[obj.members]
    labels = labels[labels > 0]
    counts = np.bincount(labels, minlength=len(frame.objects) + 1)
    return int(counts.argmax()), counts.max() / max(len(labels), 1)


@pytest.mark.parametrize("first, second, behind", [("red", "blue", False), ("green", "red", False),
                                                   ("blue", "green", False), ("blue", "green", True),
                                                   ("red", "green", True)])
@pytest.mark.parametrize("gap_m", [0.001, 0.01])
@pytest.mark.parametrize("yaw", [-0.4, 0.0, 0.35])
def test_near_and_touching_boxes_of_different_colours_are_split(recognizer, first, second, behind, gap_m, yaw):
    """Beside each other, or the second (taller) behind the first, so its face rises above the first's top."""
    frame = render_tabletop(side_by_side(first, second, gap_m, yaw, behind), seed=3)
    merged = len(recognizer.pipeline.run(frame.points).clusters) == 1
    assert merged or gap_m > 0.005, "the premise: touching, they are one cluster"
    objects = recognizer.recognize(frame.points).objects
    assert sorted(o.label for o in objects) == sorted([first, second])
    for obj in objects:
        label, purity = truth_of(frame, obj)
        assert frame.objects[label - 1].name == obj.label and purity > 0.9 and obj.split == merged
        error = np.linalg.norm(np.subtract(obj.centroid, object_surface_centroid(frame, label)))
        assert error < 0.015, f"{obj.label}: centroid {error * 1000:.1f} mm off"


def test_without_splitting_the_merged_pair_is_no_object(recognizer):
    frame = render_tabletop(side_by_side("red", "blue", 0.001, 0.0), seed=3)
    config = dataclasses.replace(recognizer.pipeline.config, splitting=dataclasses.replace(
        recognizer.pipeline.config.splitting, enabled=False))
    plain = ObjectRecognizer(PerceptionPipeline(config, backend="auto"), recognizer.classifier, 0.6)
    assert [o.label for o in plain.recognize(frame.points).objects] == [UNKNOWN_LABEL]


@pytest.mark.parametrize("yaw", [-0.4, 0.0, 0.35])
def test_touching_boxes_of_one_kind_are_reported_honestly(recognizer, yaw):
    """Two red boxes face to face: either two red objects, each one box, or unknown; never one confident red whose
    centroid lies between them, and never another label."""
    frame = render_tabletop(side_by_side("red", "red", 0.001, yaw), seed=3)
    objects = recognizer.recognize(frame.points).objects
    assert {o.label for o in objects} <= {"red", UNKNOWN_LABEL}
    for obj in objects:
        if obj.label == "red":
            _, purity = truth_of(frame, obj)
            assert purity > 0.9, f"a red cluster holding both boxes ({purity:.2f} one of them)"


def test_one_box_is_never_split(recognizer):
    for seed, yaw in enumerate((0.0, 0.7, 1.4, 2.1)):
        frame = render_tabletop([Box("red", 0.6, 0.05, yaw=yaw, **RED), Box("blue", 0.5, -0.3, yaw=-yaw, **BLUE)],
                                seed=10 + seed)
        objects = recognizer.recognize(frame.points).objects
        assert len(objects) == 2 and not any(o.split for o in objects)
        assert {o.label for o in objects} <= {"red", "blue", UNKNOWN_LABEL}


def test_concavity_is_positive_on_creases_negative_on_edges_and_zero_on_faces():
    """A concave corner (a floor meeting a wall) and a convex box edge, with normals facing +z/-x (the camera)."""
    step = 0.004
    grid = np.arange(0, 0.1, step)
    side = np.arange(-0.05, 0.05, step)
    floor = np.array([[0.6 - a, y, 0.7] for a in grid for y in side])       # in front of the wall
    wall = np.array([[0.6, y, 0.7 + a] for a in grid for y in side])        # rising behind the floor
    up, towards = np.array([0.0, 0.0, 1.0]), np.array([-1.0, 0.0, 0.0])
    normals = np.vstack([np.tile(up, (len(floor), 1)), np.tile(towards, (len(wall), 1))])
    xyz = np.vstack([floor, wall])
    near = np.abs(xyz[:, 0] - 0.6) + np.abs(xyz[:, 2] - 0.7) < 0.006
    far = np.abs(xyz[:, 0] - 0.6) + np.abs(xyz[:, 2] - 0.7) > 0.03
    crease = concavity(xyz, normals, 0.015)
    assert crease[near].min() > 0.1 and np.abs(crease[far]).max() < 1e-9
    top = np.array([[0.6 - a, y, 0.8] for a in grid for y in side])          # a box's top and its front face
    front = np.array([[0.5, y, 0.8 - a] for a in grid for y in side])
    edge_xyz = np.vstack([top, front - [0.004, 0, 0]])
    edge_normals = np.vstack([np.tile(up, (len(top), 1)), np.tile(towards, (len(front), 1))])
    at_edge = np.abs(edge_xyz[:, 0] - 0.5) + np.abs(edge_xyz[:, 2] - 0.8) < 0.01
    assert concavity(edge_xyz, edge_normals, 0.015)[at_edge].max() < -0.05
    assert concavity(xyz, np.full_like(normals, np.nan), 0.015).tolist() == [0.0] * len(xyz)   # no normals


def _without_band(frame, centre_y, half_width_m):
    """The frame with the points of a band across the view removed (what a narrow object in front hides)."""
    keep = ~((np.abs(frame.points[:, 1] - centre_y) < half_width_m) & (frame.points[:, 2] > 0.615))
    return frame.points[keep]


def test_two_pieces_of_one_object_are_joined_two_objects_of_a_kind_are_not(recognizer):
    """A box seen on both sides of something narrow in front of it comes as two clusters with its label: one object
    (the union keeps the label). Two such boxes 3 cm apart stay two: together they are larger than any one was."""
    wide = dict(RED, size=(0.08, 0.16, 0.12))
    frame = render_tabletop([Box("red", 0.6, 0.0, yaw=0.0, **wide)], seed=4)
    points = _without_band(frame, 0.0, 0.015)
    pieces = recognizer.pipeline.run(points).clusters
    assert len(pieces) == 2, "the premise: the band cuts the box in two clusters"
    objects = recognizer.recognize(points).objects
    assert [o.label for o in objects] == ["red"]
    pair = side_by_side("red", "red", 0.03, 0.0)
    objects = recognizer.recognize(render_tabletop(pair, seed=4).points).objects
    assert [o.label for o in objects] == ["red", "red"]
