"""Hand-written detections and the project's dropboxes, shared by the pick-list, pick-place and stabiliser tests."""
from pathlib import Path

import numpy as np
import yaml

from pr2_perception.manipulation.pick_list import Dropbox, PickItem
from pr2_perception.manipulation.pick_place import Detection

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "config"

DROPBOXES = [Dropbox("left", "red", (0.0, 0.71, 0.605)), Dropbox("right", "green", (0.0, -0.71, 0.605))]
PICK_LIST_2 = [PickItem("biscuits", "green"), PickItem("soap", "green"), PickItem("book", "red"),
               PickItem("soap2", "red"), PickItem("glue", "red")]


def blob(x, y, z, n=50, spread=0.02, seed=0, rgb=True):
    """A cluster of n points around (x, y, z) whose mean is exactly (x, y, z) (symmetric offsets)."""
    rng = np.random.default_rng(seed)
    half = rng.uniform(-spread, spread, size=(n // 2, 3))
    xyz = np.vstack([half, -half]) + np.array([x, y, z])
    return np.column_stack([xyz, np.full(len(xyz), 1.0e-38)]).astype(np.float32) if rgb else xyz


def det(label, x, y, z=0.7, confidence=0.9, **kw):
    return Detection(label, blob(x, y, z, **kw), confidence)


def load_config(name):
    with open(CONFIG / name) as f:
        return yaml.safe_load(f)
