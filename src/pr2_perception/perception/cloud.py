"""Point cloud conversions: PointCloud2 <-> (N,4) float32 [x, y, z, rgb], packed colours, RGB -> HSV.

ROS-free: a PointCloud2 is read through its attributes (fields, point_step, data, ...), so any object shaped like
one works, and building a message imports sensor_msgs lazily. Colour is PCL's packing: the bits of uint32
0x00RRGGBB stored in a float32. A cloud without colour gets NaN in the rgb column ("colour unknown").
"""
import sys

import numpy as np

from ..validation import InputError

# sensor_msgs/PointField datatype -> numpy type
_FIELD_DTYPES = {
    1: np.int8, 2: np.uint8, 3: np.int16, 4: np.uint16,
    5: np.int32, 6: np.uint32, 7: np.float32, 8: np.float64,
}
_FLOAT32 = 7
COLOR_FIELDS = ("rgb", "rgba")


class CloudFormatError(InputError):
    """A PointCloud2 whose layout cannot be read (missing x/y/z, bad sizes)."""


def pack_rgb(rgb):
    """(N,3) uint8 colours -> (N,) float32 whose bits are 0x00RRGGBB."""
    rgb = np.asarray(rgb, dtype=np.uint32).reshape(-1, 3)
    packed = (rgb[:, 0] << 16) | (rgb[:, 1] << 8) | rgb[:, 2]
    return packed.astype(np.uint32).view(np.float32)


def unpack_rgb(packed):
    """(N,) packed float32 colours -> (N,3) uint8. NaN (colour unknown) comes out as black."""
    bits = np.ascontiguousarray(packed, dtype=np.float32).view(np.uint32)
    rgb = np.empty((bits.shape[0], 3), dtype=np.uint8)
    rgb[:, 0] = (bits >> 16) & 0xFF
    rgb[:, 1] = (bits >> 8) & 0xFF
    rgb[:, 2] = bits & 0xFF
    rgb[np.isnan(packed)] = 0
    return rgb


def rgb_to_hsv(rgb):
    """(N,3) uint8 (or 0-255 float) RGB -> (N,3) float64 HSV, each channel in [0, 1] (colorsys's convention)."""
    rgb = np.asarray(rgb, dtype=np.float64).reshape(-1, 3) / 255.0
    maxc = rgb.max(axis=1)
    minc = rgb.min(axis=1)
    delta = maxc - minc
    hsv = np.zeros_like(rgb)
    hsv[:, 2] = maxc
    nonzero = maxc > 0
    hsv[nonzero, 1] = delta[nonzero] / maxc[nonzero]
    chroma = delta > 0
    safe = np.where(chroma, delta, 1.0)
    r, g, b = rgb.T
    rc, gc, bc = (maxc - r) / safe, (maxc - g) / safe, (maxc - b) / safe
    h = np.where(r == maxc, bc - gc, np.where(g == maxc, 2.0 + rc - bc, 4.0 + gc - rc))
    hsv[:, 0] = np.where(chroma, (h / 6.0) % 1.0, 0.0)
    return hsv


def make_points(xyz, rgb=None):
    """Stack (N,3) xyz and optional (N,3) uint8 colours into the (N,4) float32 layout the library uses."""
    xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
    points = np.empty((xyz.shape[0], 4), dtype=np.float32)
    points[:, :3] = xyz
    points[:, 3] = np.nan if rgb is None else pack_rgb(rgb)
    return points


def drop_nan_points(points):
    """Rows whose x, y or z is NaN or infinite are removed (rgb may be NaN: colour unknown)."""
    keep = np.isfinite(points[:, :3]).all(axis=1)
    return points if keep.all() else points[keep]


def _structured_dtype(msg):
    names, formats, offsets = [], [], []
    for field in msg.fields:
        if field.datatype not in _FIELD_DTYPES:
            raise CloudFormatError(f"field {field.name!r} has unknown datatype {field.datatype}")
        base = np.dtype(_FIELD_DTYPES[field.datatype]).newbyteorder(">" if msg.is_bigendian else "<")
        count = getattr(field, "count", 1) or 1
        names.append(field.name)
        formats.append(base if count == 1 else (base, (count,)))
        offsets.append(field.offset)
    try:
        return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": msg.point_step})
    except ValueError as exc:  # a field past point_step, a repeated field name: a layout we cannot read
        raise CloudFormatError(f"cloud fields {names} do not fit a {msg.point_step}-byte point: {exc}") from None


def cloud_msg_to_array(msg, remove_nans=True):
    """sensor_msgs/PointCloud2 -> (N,4) float32 [x, y, z, rgb] without a per-point loop.

    Raises CloudFormatError when x, y, z are missing or the buffer does not match the declared layout.
    """
    names = [f.name for f in msg.fields]
    missing = [axis for axis in "xyz" if axis not in names]
    if missing:
        raise CloudFormatError(f"cloud has no {'/'.join(missing)} field (fields: {names})")
    n = msg.width * msg.height
    if msg.point_step <= 0 or msg.row_step < msg.width * msg.point_step or len(msg.data) < msg.row_step * msg.height:
        raise CloudFormatError(
            f"cloud buffer of {len(msg.data)} bytes does not hold {msg.height}x{msg.width} points "
            f"of {msg.point_step} bytes (row_step {msg.row_step})")
    dtype = _structured_dtype(msg)
    buf = np.frombuffer(msg.data, dtype=np.uint8, count=msg.row_step * msg.height).reshape(msg.height, msg.row_step)
    # rows may be padded past width*point_step: cut each row, then reinterpret as structured points
    rows = np.ascontiguousarray(buf[:, :msg.width * msg.point_step])
    structured = rows.view(dtype).reshape(n)
    points = np.empty((n, 4), dtype=np.float32)
    for i, axis in enumerate("xyz"):
        points[:, i] = structured[axis]
    color = next((c for c in COLOR_FIELDS if c in names), None)
    if color is None:
        points[:, 3] = np.nan
    else:
        field = msg.fields[names.index(color)]
        raw = structured[color]
        if field.datatype == _FLOAT32:
            points[:, 3] = raw.astype(np.float32)
        else:  # rgb stored as uint32: same bits, reinterpret
            points[:, 3] = raw.astype(np.uint32).view(np.float32)
    return drop_nan_points(points) if remove_nans else points


def array_to_cloud_msg(points, frame_id="world", stamp=None):
    """(N,4) float32 [x, y, z, rgb] (or (N,3)) -> sensor_msgs/PointCloud2: unorganised, native byte order,
    x/y/z/rgb float32."""
    from sensor_msgs.msg import PointCloud2, PointField  # imported here: the library stays importable without ROS

    points = np.asarray(points, dtype=np.float32)
    if points.ndim != 2 or points.shape[1] not in (3, 4):
        raise ValueError(f"points must be (N,3) or (N,4), got shape {points.shape}")
    if points.shape[1] == 3:
        points = make_points(points)
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    if stamp is not None:
        msg.header.stamp = stamp
    msg.height = 1
    msg.width = points.shape[0]
    msg.fields = [PointField(name=name, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, name in enumerate(("x", "y", "z", "rgb"))]
    msg.is_bigendian = sys.byteorder == "big"
    msg.point_step = 16
    msg.row_step = 16 * points.shape[0]
    msg.is_dense = bool(np.isfinite(points[:, :3]).all())
    msg.data = np.ascontiguousarray(points).tobytes()
    return msg
