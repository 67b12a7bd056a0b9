"""Property-based fuzzing (Debian's python3-hypothesis) of everything that reads outside input: no input makes a
reader raise anything but the project's own error types (InputError subclasses), and a cloud that is accepted holds
exactly the points its bytes say (checked against an independent struct-per-point decoder).

Derandomised, so CI runs the same examples every time; raise FUZZ_EXAMPLES locally to search longer.
"""
import math
import os
import struct
import tempfile

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis", reason="python3-hypothesis is not installed")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

sensor_msgs_msg = pytest.importorskip("sensor_msgs.msg", reason="sensor_msgs (ROS) is not installed")

from pr2_perception.manipulation.pick_list import parse_dropboxes, parse_pick_list  # noqa: E402
from pr2_perception.perception.cloud import CloudFormatError, cloud_msg_to_array  # noqa: E402
from pr2_perception.perception.config import PipelineConfig  # noqa: E402
from pr2_perception.perception.features import FeatureConfig  # noqa: E402
from pr2_perception.sim.world import SceneSpec  # noqa: E402
from pr2_perception.validation import InputError  # noqa: E402

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "300"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

# --- clouds ---

_STRUCT = {1: "b", 2: "B", 3: "h", 4: "H", 5: "i", 6: "I", 7: "f", 8: "d"}
_NAMES = ("x", "y", "z", "rgb", "rgba", "intensity", "normal_x")


def often(usual, *rare):
    """Mostly `usual`, sometimes one of `rare`."""
    return st.sampled_from([usual] * 8 + list(rare))


@st.composite
def clouds(draw):
    """Half the examples start from a plausible layout with a few things wrong at random (so acceptance and each
    refusal are both explored); the other half are anything."""
    PointField, PointCloud2 = sensor_msgs_msg.PointField, sensor_msgs_msg.PointCloud2
    sane = draw(st.booleans())
    if sane:
        point_step = draw(st.sampled_from([16, 20, 24, 32]))
        fields = [PointField("x", 0, draw(often(7, 8, 2)), draw(often(1, 3, 0))),
                  PointField("y", 4, draw(often(7, 6)), draw(often(1, 2))),
                  PointField("z", 8, draw(often(7, 3)), 1),
                  PointField(draw(often("rgb", "rgba", "intensity")), draw(often(12, 16, 14, 13)),
                             draw(often(7, 6, 2, 4, 8)), draw(often(1, 3)))]
        width, height = draw(st.integers(1, 12)), draw(st.integers(1, 3))
        row_step = width * point_step + draw(often(0, 4, -4))
        n_bytes = max(0, row_step * height + draw(often(0, -1, 7)))
        values = draw(st.lists(st.one_of(st.floats(0.0625, 3, width=32), st.floats(-3, -0.0625, width=32),
                                         st.just(float("nan"))), min_size=n_bytes // 4, max_size=n_bytes // 4))
        data = struct.pack(f"<{len(values)}f", *values) + b"\0" * (n_bytes % 4)
        bigendian = draw(often(False, True))
    else:
        fields = [PointField(draw(st.sampled_from(_NAMES)), draw(st.integers(-4, 40)), draw(st.integers(0, 9)),
                             draw(st.integers(0, 4))) for _ in range(draw(st.integers(0, 6)))]
        point_step = draw(st.integers(0, 48))
        width, height = draw(st.integers(0, 12)), draw(st.integers(0, 3))
        row_step = width * point_step + draw(st.sampled_from([0, 4, -4]))
        data = draw(st.binary(max_size=max(0, row_step * height) + 8))
        bigendian = draw(st.booleans())
    return PointCloud2(height=height, width=width, fields=fields, is_bigendian=bigendian,
                       point_step=point_step, row_step=row_step, data=data, is_dense=False)


def reference_points(msg):
    """Decode the message point by point with struct: finite rows of [x, y, z, rgb bits as float32]."""
    order = ">" if msg.is_bigendian else "<"
    fields = {f.name: f for f in msg.fields}
    colour = next((fields[c] for c in ("rgb", "rgba") if c in fields), None)
    rows = []
    for r in range(msg.height):
        for c in range(msg.width):
            base = r * msg.row_step + c * msg.point_step
            xyz = [struct.unpack_from(order + _STRUCT[fields[a].datatype], msg.data, base + fields[a].offset)[0]
                   for a in "xyz"]
            xyz = [float(np.float32(v)) for v in xyz]
            if not all(math.isfinite(v) for v in xyz):
                continue
            rgb = float("nan")
            if colour is not None:
                bits = struct.unpack_from(order + "I", msg.data, base + colour.offset)[0]
                rgb = np.array([bits], np.uint32).view(np.float32)[0]
            rows.append(xyz + [rgb])
    return np.array(rows, dtype=np.float32).reshape(-1, 4)


@FUZZ
@given(clouds())
def test_cloud_reader_refuses_cleanly_or_reads_exactly(msg):
    try:
        points = cloud_msg_to_array(msg)
    except CloudFormatError as exc:
        assert isinstance(exc, InputError) and str(exc)
        hypothesis.event("refused")
        return
    hypothesis.event(f"accepted, {'some' if len(points) else 'no'} points")
    expected = reference_points(msg)
    assert points.dtype == np.float32 and points.shape == expected.shape
    np.testing.assert_array_equal(points[:, :3], expected[:, :3])
    np.testing.assert_array_equal(points[:, 3].view(np.uint32), expected[:, 3].view(np.uint32))


# --- configs, worlds, pick lists ---

_scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**9, 10**9), st.floats(allow_nan=True),
                     st.text(max_size=8))
_json = st.recursive(_scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                     max_leaves=12)


def _mapping_with(keys):
    """Dicts whose keys are mostly the real ones (so validation goes deep), values anything."""
    return st.dictionaries(st.one_of(st.sampled_from(keys), st.text(max_size=6)), _json, max_size=len(keys) + 1)


_PIPELINE_KEYS = ["backend", "filter_order", "outlier_removal", "voxel_grid", "passthrough", "plane", "clustering",
                  "max_input_points"]
_SECTIONS = {"voxel_grid": ["enabled", "leaf_size_m", "min_points_per_voxel"],
             "plane": ["distance_threshold_m", "max_iterations", "min_inliers"],
             "clustering": ["cluster_tolerance_m", "min_cluster_size", "max_cluster_size"],
             "outlier_removal": ["enabled", "mean_k", "std_dev_mul_thresh"]}


@st.composite
def pipeline_dicts(draw):
    data = draw(_mapping_with(_PIPELINE_KEYS))
    for section, keys in _SECTIONS.items():
        if draw(st.booleans()):
            data[section] = draw(_mapping_with(keys))
    if draw(st.booleans()):
        data["passthrough"] = draw(st.lists(_mapping_with(["axis", "min_m", "max_m"]), max_size=3))
    return data


@FUZZ
@given(st.one_of(pipeline_dicts(), _json))
def test_pipeline_config_raises_only_config_errors(data):
    try:
        config = PipelineConfig.from_dict(data)
    except InputError:
        return
    assert isinstance(config, PipelineConfig)


@FUZZ
@given(st.one_of(_mapping_with(["using_hsv", "color_bins", "normal_bins", "normal_radius_m", "normal_max_nn",
                                "viewpoint", "include_shape"]), _json))
def test_feature_config_raises_only_config_errors(data):
    try:
        FeatureConfig.from_dict(data)
    except InputError:
        pass


_entry = _mapping_with(["name", "group", "position"])


@FUZZ
@given(st.one_of(st.lists(_entry, max_size=4), _json), st.one_of(st.lists(_entry, max_size=3), _json))
def test_pick_lists_and_dropboxes_raise_only_pick_list_errors(pick_list, dropboxes):
    try:
        boxes = parse_dropboxes(dropboxes)
        parse_pick_list(pick_list, boxes)
    except InputError:
        pass


_placement = _mapping_with(["name", "model", "position", "roll", "pitch", "yaw", "on_top_of"])


@st.composite
def worlds(draw):
    data = draw(_mapping_with(["name", "test_scene_num", "fixtures", "objects"]))
    for key in ("fixtures", "objects"):
        if draw(st.booleans()):
            data[key] = draw(st.lists(_placement, max_size=3))
    return data


@FUZZ
@given(st.one_of(worlds(), _json), st.booleans())
def test_world_files_raise_only_scene_errors(data, as_yaml_text):
    import yaml
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "world.yaml")
        with open(path, "w") as f:
            if as_yaml_text:
                f.write(yaml.safe_dump(data) if not isinstance(data, str) else data)
            else:
                f.write(str(data))   # not always YAML at all
        try:
            SceneSpec.load(path)
        except InputError:
            pass
