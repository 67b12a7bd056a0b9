"""pr2_perception.perception.cloud: PointCloud2 <-> numpy (needs sensor_msgs to build messages)."""

import numpy as np
import pytest

sensor_msgs_msg = pytest.importorskip("sensor_msgs.msg", reason="sensor_msgs (ROS) is not installed")
PointCloud2, PointField = sensor_msgs_msg.PointCloud2, sensor_msgs_msg.PointField

from pr2_perception.perception.cloud import (  # noqa: E402
    CloudFormatError, PointColumns, array_to_cloud_msg, cloud_msg_columns, cloud_msg_to_array, make_points, pack_rgb,
    unpack_rgb,
)

PAD = 0xAB  # filler for padding bytes: must never be read as data


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


def _random_points(n, seed):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-2, 2, size=(n, 3))
    rgb = rng.integers(0, 256, size=(n, 3), dtype=np.uint8)
    return make_points(xyz, rgb), rgb


def _hand_built(points_xyz, colors, width, height, rgb_datatype=PointField.FLOAT32, rgb_name="rgb",
                point_step=32, row_pad=8, bigendian=False, with_rgb=True, drop_field=None, rgb_offset=16):
    """A PointCloud2 laid out by hand: x,y,z float32 at 0/4/8, 4 pad bytes, colour at rgb_offset (16), point_step
    bytes per point, and row_pad extra bytes after each row; every padding byte is PAD."""
    order = ">" if bigendian else "<"
    names, formats, offsets = ["x", "y", "z"], [order + "f4"] * 3, [0, 4, 8]
    fields = [PointField(name=n, offset=o, datatype=PointField.FLOAT32, count=1) for n, o in zip("xyz", (0, 4, 8))]
    if with_rgb:
        names.append(rgb_name)
        formats.append(order + ("f4" if rgb_datatype == PointField.FLOAT32 else "u4"))
        offsets.append(rgb_offset)
        fields.append(PointField(name=rgb_name, offset=rgb_offset, datatype=rgb_datatype, count=1))
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    row_step = width * point_step + row_pad
    buf = np.full((height, row_step), PAD, dtype=np.uint8)
    xyz = np.asarray(points_xyz, dtype=np.float32).reshape(height, width, 3)
    packed = None if colors is None else pack_rgb(colors).reshape(height, width)
    for r in range(height):
        row = buf[r, :width * point_step].view(dtype)  # writes through into buf, padding untouched
        for i, axis in enumerate("xyz"):
            row[axis] = xyz[r, :, i]
        if with_rgb:
            row[rgb_name] = packed[r] if rgb_datatype == PointField.FLOAT32 else _bits(packed[r])
    msg = PointCloud2()
    msg.header.frame_id = "world"
    msg.height, msg.width = height, width
    msg.fields = [f for f in fields if f.name != drop_field]
    msg.is_bigendian = bigendian
    msg.point_step, msg.row_step = point_step, row_step
    msg.is_dense = bool(np.isfinite(xyz).all())
    msg.data = buf.tobytes()
    return msg


# --- array <-> message round trip ---

def test_round_trip_real_message():
    points, rgb = _random_points(1000, seed=1)
    msg = array_to_cloud_msg(points, frame_id="base_link")
    assert isinstance(msg, PointCloud2)
    assert msg.header.frame_id == "base_link"
    assert (msg.height, msg.width, msg.point_step, msg.row_step) == (1, 1000, 16, 16000)
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        ("x", 0, PointField.FLOAT32, 1), ("y", 4, PointField.FLOAT32, 1),
        ("z", 8, PointField.FLOAT32, 1), ("rgb", 12, PointField.FLOAT32, 1)]
    assert msg.is_dense and len(msg.data) == 16000
    back = cloud_msg_to_array(msg)
    assert back.shape == (1000, 4) and back.dtype == np.float32
    np.testing.assert_array_equal(_bits(back), _bits(points))  # bit-exact, colours included
    np.testing.assert_array_equal(unpack_rgb(back[:, 3]), rgb)


def test_round_trip_survives_serialisation():
    """The message also survives ROS serialisation (genpy), which is what a subscriber sees."""
    from io import BytesIO
    points, _ = _random_points(257, seed=2)
    msg = array_to_cloud_msg(points)
    buf = BytesIO()
    msg.serialize(buf)
    received = PointCloud2()
    received.deserialize(buf.getvalue())
    np.testing.assert_array_equal(_bits(cloud_msg_to_array(received)), _bits(points))


def test_round_trip_xyz_only_and_nan_rows():
    xyz = np.random.default_rng(3).uniform(-1, 1, size=(50, 3)).astype(np.float32)
    xyz[[4, 9], 1] = np.nan
    xyz[17, 2] = np.inf
    msg = array_to_cloud_msg(xyz)
    assert not msg.is_dense
    kept = cloud_msg_to_array(msg)
    good = np.ones(50, dtype=bool)
    good[[4, 9, 17]] = False
    np.testing.assert_array_equal(kept[:, :3], xyz[good])
    assert np.isnan(kept[:, 3]).all()  # (N,3) input: colour unknown
    raw = cloud_msg_to_array(msg, remove_nans=False)
    assert raw.shape == (50, 4)
    np.testing.assert_array_equal(raw[:, :3], xyz)


def test_empty_cloud_round_trip():
    msg = array_to_cloud_msg(np.zeros((0, 4), dtype=np.float32))
    assert (msg.width, msg.height, len(msg.data)) == (0, 1, 0)
    assert cloud_msg_to_array(msg).shape == (0, 4)


def test_array_to_cloud_msg_rejects_bad_shape():
    with pytest.raises(ValueError, match="shape"):
        array_to_cloud_msg(np.zeros((5, 5), dtype=np.float32))


# --- hand-built messages ---

def test_padded_point_step_and_row_step_organised_with_nans():
    height, width = 3, 5
    rng = np.random.default_rng(4)
    xyz = rng.uniform(-1, 1, size=(height * width, 3)).astype(np.float32)
    colors = rng.integers(0, 256, size=(height * width, 3), dtype=np.uint8)
    nan_rows = [0, 7, 14]   # first, middle, last point
    xyz[nan_rows] = np.nan  # organised clouds mark missing depth with NaN x, y, z
    msg = _hand_built(xyz, colors, width, height)
    assert msg.point_step == 32 and msg.row_step == width * 32 + 8
    out = cloud_msg_to_array(msg)
    keep = np.setdiff1d(np.arange(height * width), nan_rows)
    assert out.shape == (len(keep), 4)
    np.testing.assert_array_equal(out[:, :3], xyz[keep])  # row-major order preserved
    np.testing.assert_array_equal(unpack_rgb(out[:, 3]), colors[keep])
    full = cloud_msg_to_array(msg, remove_nans=False)
    assert full.shape == (height * width, 4)
    assert np.isnan(full[nan_rows, :3]).all()


@pytest.mark.parametrize("name", ["rgb", "rgba"])
def test_rgb_as_uint32_field(name):
    rng = np.random.default_rng(5)
    xyz = rng.uniform(-1, 1, size=(8, 3))
    colors = rng.integers(0, 256, size=(8, 3), dtype=np.uint8)
    colors[0] = (255, 255, 255)
    colors[1] = (0, 0, 0)
    msg = _hand_built(xyz, colors, width=4, height=2, rgb_datatype=PointField.UINT32, rgb_name=name)
    out = cloud_msg_to_array(msg)
    np.testing.assert_array_equal(_bits(out[:, 3]), _bits(pack_rgb(colors)))
    np.testing.assert_array_equal(unpack_rgb(out[:, 3]), colors)


def test_big_endian_message():
    rng = np.random.default_rng(6)
    xyz = rng.uniform(-1, 1, size=(6, 3)).astype(np.float32)
    colors = rng.integers(0, 256, size=(6, 3), dtype=np.uint8)
    msg = _hand_built(xyz, colors, width=3, height=2, bigendian=True)
    out = cloud_msg_to_array(msg)
    np.testing.assert_array_equal(out[:, :3], xyz)
    np.testing.assert_array_equal(unpack_rgb(out[:, 3]), colors)


def test_cloud_without_rgb_has_nan_colour():
    xyz = np.random.default_rng(7).uniform(-1, 1, size=(6, 3)).astype(np.float32)
    msg = _hand_built(xyz, None, width=6, height=1, with_rgb=False)
    out = cloud_msg_to_array(msg)
    np.testing.assert_array_equal(out[:, :3], xyz)
    assert np.isnan(out[:, 3]).all()


def test_missing_z_field_raises():
    xyz = np.zeros((4, 3), dtype=np.float32)
    msg = _hand_built(xyz, np.zeros((4, 3), np.uint8), width=4, height=1, drop_field="z")
    with pytest.raises(CloudFormatError, match=r"\bz\b"):
        cloud_msg_to_array(msg)


@pytest.mark.parametrize("cut", [1, 8, 40])
def test_truncated_buffer_raises(cut):
    xyz = np.zeros((6, 3), dtype=np.float32)
    msg = _hand_built(xyz, np.zeros((6, 3), np.uint8), width=3, height=2)
    msg.data = msg.data[:-cut]
    with pytest.raises(CloudFormatError, match="does not hold"):
        cloud_msg_to_array(msg)


def test_row_step_smaller_than_a_row_raises():
    msg = array_to_cloud_msg(np.zeros((4, 4), dtype=np.float32))
    msg.row_step = 4 * 16 - 1
    with pytest.raises(CloudFormatError):
        cloud_msg_to_array(msg)


def test_field_past_point_step_raises_cloud_format_error():
    """A field that does not fit inside point_step is a bad layout, reported as CloudFormatError (not a bare
    numpy ValueError), so a node catching CloudFormatError survives it."""
    msg = array_to_cloud_msg(np.zeros((3, 4), dtype=np.float32))
    msg.fields[3].offset = 14  # 4-byte rgb at 14..18 in a 16-byte point
    with pytest.raises(CloudFormatError):
        cloud_msg_to_array(msg)


def test_unknown_datatype_raises():
    msg = array_to_cloud_msg(np.zeros((3, 4), dtype=np.float32))
    msg.fields[3].datatype = 99
    with pytest.raises(CloudFormatError, match="datatype"):
        cloud_msg_to_array(msg)


def _rows_by_columns(columns, index):
    return PointColumns(columns.x, columns.y, columns.z, columns.rgb).rows(index)


@pytest.mark.parametrize("datatype", [PointField.FLOAT32, PointField.UINT32], ids=["float32-rgb", "uint32-rgb"])
def test_packed_messages_take_whole_rows_with_the_same_result(datatype):
    """x, y, z, rgb at 0/4/8/12 of a 16-byte point: rows() takes them as one (N,4) view of the buffer, bit for bit
    what gathering the columns gives; any other layout (padding, big-endian, no colour) has no such view."""
    points, rgb = _random_points(50, 8)
    points[3, :3] = np.nan
    packed = _hand_built(points[:, :3], rgb, width=50, height=1, rgb_datatype=datatype, point_step=16, row_pad=0,
                         rgb_offset=12)
    columns = cloud_msg_columns(packed)
    assert columns.block is not None
    index = np.array([0, 3, 49, 7, 7])
    np.testing.assert_array_equal(_bits(columns.rows(index)), _bits(_rows_by_columns(columns, index)))
    np.testing.assert_array_equal(_bits(columns.rows()), _bits(points))
    for other in (_hand_built(points[:, :3], rgb, width=50, height=1),
                  _hand_built(points[:, :3], rgb, width=50, height=1, point_step=16, row_pad=0, with_rgb=False),
                  _hand_built(points[:, :3], rgb, width=25, height=2, bigendian=True)):
        columns = cloud_msg_columns(other)
        assert columns.block is None
        np.testing.assert_array_equal(columns.rows(index)[:, :3], points[index, :3])
