"""Hand-written detections and clusters and the project's dropboxes, shared by the pick-list, pick-place, pick-session,
stabiliser and manipulation tests."""
from pathlib import Path

import math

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


def box_cluster(size, yaw, centre=(0.55, 0.1), table_z=0.61, spacing=0.003, noise=0.0, seed=0):
    """Points a head camera sees of a box on the table: its top face and the side facing the robot (-x before
    turning), turned by yaw about its centre."""
    sx, sy, sz = size
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.arange(-sx / 2, sx / 2, spacing), np.arange(-sy / 2, sy / 2, spacing))
    top = np.stack([u.ravel(), v.ravel(), np.full(u.size, table_z + sz)], axis=1)
    w, h = np.meshgrid(np.arange(-sy / 2, sy / 2, spacing), np.arange(table_z, table_z + sz, spacing))
    front = np.stack([np.full(w.size, -sx / 2), w.ravel(), h.ravel()], axis=1)
    pts = np.concatenate([top, front])
    c, s = math.cos(yaw), math.sin(yaw)
    xy = pts[:, :2] @ np.array([[c, s], [-s, c]]) + np.asarray(centre)
    pts = np.column_stack([xy, pts[:, 2]])
    return pts + rng.normal(0.0, noise, pts.shape) if noise else pts
