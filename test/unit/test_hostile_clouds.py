"""Hostile PointCloud2 messages: every field is checked against what the message claims, and what cannot be read
exactly is refused with one clear CloudFormatError (never guessed, never a numpy error or warning); what can be
read exactly is read exactly."""
import sys
import warnings

import numpy as np
import pytest

sensor_msgs_msg = pytest.importorskip("sensor_msgs.msg", reason="sensor_msgs (ROS) is not installed")
PointField = sensor_msgs_msg.PointField

from pr2_perception.perception.cloud import (  # noqa: E402
    CloudFormatError, array_to_cloud_msg, cloud_msg_columns, cloud_msg_to_array, make_points, unpack_rgb,
)
from pr2_perception.validation import InputError  # noqa: E402

RNG = np.random.default_rng(3)
POINTS = make_points(RNG.uniform([0.3, -0.4, 0.6], [0.9, 0.4, 1.0], size=(500, 3)),
                     RNG.integers(0, 256, size=(500, 3)))


def good():
    return array_to_cloud_msg(POINTS)


def with_field(msg, name, **changes):
    msg.fields = [PointField(name=f.name, offset=changes.get("offset", f.offset),
                             datatype=changes.get("datatype", f.datatype), count=changes.get("count", f.count))
                  if f.name == name else f for f in msg.fields]
    return msg


def _refused(msg, *words):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy overflow warning instead of a refusal would fail here
        with pytest.raises(CloudFormatError) as info:
            cloud_msg_to_array(msg)
    for word in words:
        assert word in str(info.value), str(info.value)
    assert isinstance(info.value, InputError)
    return str(info.value)


@pytest.mark.parametrize("datatype", [PointField.UINT8, PointField.UINT16, PointField.INT32, PointField.INT8])
def test_rgb_of_another_type_is_refused_not_guessed(datatype):
    """The issue's case: rgb declared UINT8 or UINT16 used to be read as packed bits (every object 'glue')."""
    _refused(with_field(good(), "rgb", datatype=datatype), "'rgb'", f"datatype {datatype}", "FLOAT32 (7) or UINT32")


def test_rgb_of_eight_bytes_in_a_sixteen_byte_point_is_refused():
    _refused(with_field(good(), "rgb", datatype=PointField.FLOAT64), "'rgb'", "does not fit a 16-byte point")


def test_rgb_as_uint32_bits_is_read_exactly():
    msg = with_field(good(), "rgb", datatype=PointField.UINT32)
    np.testing.assert_array_equal(unpack_rgb(cloud_msg_to_array(msg)[:, 3]), unpack_rgb(POINTS[:, 3]))


@pytest.mark.parametrize("name", ["x", "y", "z", "rgb"])
def test_a_count_of_three_is_refused(name):
    """The issue's case: an x field with count 3 gave 'could not broadcast input array from shape (321013,3)'."""
    _refused(with_field(good(), name, count=3), f"field {name!r} has count 3", "one value per point")


def test_big_endian_flag_on_little_endian_data_is_refused_clearly():
    msg = good()
    msg.is_bigendian = sys.byteorder == "little"  # the flag lies about the bytes
    _refused(msg, "is_bigendian", "not a sensor's cloud as declared")


def test_a_real_big_endian_cloud_is_read_exactly():
    msg = good()
    msg.is_bigendian = True
    msg.data = POINTS.astype(">f4").tobytes()
    np.testing.assert_array_equal(cloud_msg_to_array(msg), POINTS)


@pytest.mark.parametrize("datatype", [PointField.INT16, PointField.UINT8, PointField.INT32])
def test_integer_coordinates_are_refused(datatype):
    _refused(with_field(good(), "x", datatype=datatype), "x, y, z must be FLOAT32 (7) or FLOAT64 (8)")


def test_float64_coordinates_are_read():
    pts = POINTS[:, :3].astype(np.float64)
    msg = good()
    msg.fields = [PointField("x", 0, PointField.FLOAT64, 1), PointField("y", 8, PointField.FLOAT64, 1),
                  PointField("z", 16, PointField.FLOAT64, 1)]
    msg.point_step, msg.row_step, msg.data = 24, 24 * len(pts), pts.tobytes()
    out = cloud_msg_to_array(msg)
    np.testing.assert_array_equal(out[:, :3], pts.astype(np.float32))
    assert np.isnan(out[:, 3]).all()


@pytest.mark.parametrize("change, words", [
    ({"name": "y", "offset": 0}, ["overlap"]),
    ({"name": "rgb", "offset": 14}, ["does not fit a 16-byte point"]),
    ({"name": "z", "offset": -4}, ["does not fit"]),
    ({"name": "x", "datatype": 42}, ["unknown datatype 42"]),
])
def test_layouts_that_lie_are_refused(change, words):
    name = change.pop("name")
    _refused(with_field(good(), name, **change), *words)


def test_repeated_and_missing_fields():
    msg = good()
    msg.fields = msg.fields + [PointField("x", 0, PointField.FLOAT32, 1)]
    _refused(msg, "field 'x' is declared twice")
    msg = good()
    msg.fields = [f for f in msg.fields if f.name != "y"]
    _refused(msg, "no y field")


@pytest.mark.parametrize("attr, value, words", [
    ("point_step", 0, ["point_step = 0"]),
    ("row_step", 15, ["row_step 15"]),
    ("width", 501, ["does not hold 1x501 points"]),
])
def test_sizes_that_do_not_match_the_buffer(attr, value, words):
    msg = good()
    setattr(msg, attr, value)
    _refused(msg, *words)


def test_extra_fields_are_ignored_and_padding_never_read():
    msg = good()
    raw = np.frombuffer(msg.data, np.float32).reshape(-1, 4)
    padded = np.zeros((len(raw), 8), np.float32)
    padded[:, [0, 1, 2, 5]] = raw
    padded[:, [3, 4, 6, 7]] = 1e30          # junk an offset mistake would read
    msg.fields = [PointField("x", 0, 7, 1), PointField("y", 4, 7, 1), PointField("z", 8, 7, 1),
                  PointField("intensity", 12, 7, 0), PointField("rgb", 20, 7, 1)]
    msg.point_step, msg.row_step, msg.data = 32, 32 * len(raw), padded.tobytes()
    np.testing.assert_array_equal(cloud_msg_to_array(msg), POINTS)
    columns = cloud_msg_columns(msg)
    assert np.shares_memory(columns.x, np.frombuffer(msg.data, np.uint8))  # read in place, not copied
