"""Point cloud conversions: PointCloud2 <-> (N,4) float32 [x, y, z, rgb], packed colours, RGB -> HSV.

ROS-free: a PointCloud2 is read through its attributes (fields, point_step, data, ...), so any object shaped like
one works, and building a message imports sensor_msgs lazily. Colour is PCL's packing: the bits of uint32
0x00RRGGBB stored in a float32. A cloud without colour gets NaN in the rgb column ("colour unknown").
"""
import sys
from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..validation import InputError

# sensor_msgs/PointField datatype -> numpy type
_FIELD_DTYPES = {
    1: np.int8, 2: np.uint8, 3: np.int16, 4: np.uint16,
    5: np.int32, 6: np.uint32, 7: np.float32, 8: np.float64,
}
_UINT32, _FLOAT32, _FLOAT64 = 6, 7, 8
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
    """(N,3) uint8 (or 0-255 float) RGB -> (N,3) float64 HSV, each channel in [0, 1] (colorsys's convention).
    Column by column: max/min over a 3-wide axis and masked row assignments cost 5x as much (measured)."""
    r, g, b = np.ascontiguousarray(np.asarray(rgb, dtype=np.float64).reshape(-1, 3).T) / 255.0
    maxc = np.maximum(np.maximum(r, g), b)
    delta = maxc - np.minimum(np.minimum(r, g), b)
    saturation = np.divide(delta, maxc, out=np.zeros_like(maxc), where=maxc > 0)
    chroma = delta > 0
    safe = np.where(chroma, delta, 1.0)
    rc, gc, bc = (maxc - r) / safe, (maxc - g) / safe, (maxc - b) / safe
    h = np.where(r == maxc, bc - gc, np.where(g == maxc, 2.0 + rc - bc, 4.0 + gc - rc))
    return np.column_stack([np.where(chroma, (h / 6.0) % 1.0, 0.0), saturation, maxc])


def centroid_xyz(points):
    """(3,) float64 mean x, y, z of (N,3|4) points (the pick position of a cluster). Each column summed in float64
    (numpy's pairwise sum) without a float64 copy of the points: for 3.6k points 15 us, against 35-77 us for a BLAS
    product on astype(float64) and more for mean(axis=0), whose reduction over a 3-wide axis does not vectorise
    (measured on Debian 12 and 13)."""
    xyz = np.asarray(points)
    return np.array([xyz[:, k].sum(dtype=np.float64) for k in range(3)]) / len(xyz)


def segment_covariances(xyz, sizes):
    """K clouds stacked in (M,3) xyz, sizes (K,) their lengths, each >= 1 -> (centred (M,3) float64: each point
    minus its cloud's mean, covariances (K,3,3): divided by the count, starts (K,): each cloud's first row,
    group (M,): each point's cloud).
    The means in one call over all of them (reduceat); each covariance one BLAS product, cheaper than summing
    every point's outer product by reduceat (a frame's eight clusters: 0.11 ms against 0.19, measured)."""
    xyz = np.asarray(xyz, dtype=np.float64)
    sizes = np.asarray(sizes, dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    group = np.repeat(np.arange(len(sizes)), sizes)
    centred = xyz - (np.add.reduceat(xyz, starts, axis=0) / sizes[:, None])[group]
    covariances = np.empty((len(sizes), 3, 3))
    for k, (start, size) in enumerate(zip(starts, sizes)):
        rows = centred[start:start + size]
        np.dot(rows.T, rows, out=covariances[k])
    covariances /= sizes[:, None, None]
    return centred, covariances, starts, group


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


@dataclass
class PointColumns:
    """x, y, z (float32) and packed rgb (float32 bits, or None: colour unknown) of N points, as separate arrays that
    may be strided views of a message buffer: nothing is copied until rows() gathers the points asked for."""
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    rgb: Optional[np.ndarray] = None
    # the same points as one C-contiguous (N,4) float32 [x, y, z, rgb] array, when they are laid out so (a
    # message of four float32 fields at offsets 0, 4, 8, 12): rows() then takes whole rows, 3x faster (measured)
    block: Optional[np.ndarray] = None

    def __len__(self):
        return len(self.x)

    def axis(self, name):
        return {"x": self.x, "y": self.y, "z": self.z}[name]

    def finite(self):
        """(N,) bool: x, y and z finite."""
        return np.isfinite(self.x) & np.isfinite(self.y) & np.isfinite(self.z)

    def rows(self, index=None):
        """(M,4) float32 [x, y, z, rgb] of the points at `index` (all when None); NaN rgb when colour is unknown."""
        if self.block is not None:
            return self.block.copy() if index is None else np.take(self.block, index, axis=0)
        n = len(self) if index is None else len(index)
        out = np.empty((n, 4), dtype=np.float32)
        for k, column in enumerate((self.x, self.y, self.z, self.rgb)):
            if column is None:
                out[:, k] = np.nan
            else:
                out[:, k] = column if index is None else column[index]
        return out

    @classmethod
    def of_array(cls, points):
        """Columns of an (N,3) or (N,4) array (views, no copy)."""
        points = np.asarray(points)
        if points.shape[1] > 3:
            block = _packed_block(points[:, :4])
            return cls(points[:, 0], points[:, 1], points[:, 2], points[:, 3], block)
        return cls(points[:, 0], points[:, 1], points[:, 2])


def _packed_block(points):
    """points itself when it is a C-contiguous native (N,4) float32 array (PointColumns.block), else None."""
    native = points.dtype == np.float32 and points.dtype.isnative
    return points if native and points.flags.c_contiguous else None


# the sizes of coordinates a sensor reports: a wrong byte order or layout gives mostly astronomically large or
# vanishingly small numbers (a byte-swapped float is one or the other), a real cloud almost none
PLAUSIBLE_RANGE_M = (1.0e-4, 1.0e3)


def _field_dtype(field, msg):
    if field.datatype not in _FIELD_DTYPES:
        raise CloudFormatError(f"field {field.name!r} has unknown datatype {field.datatype}")
    return np.dtype(_FIELD_DTYPES[field.datatype]).newbyteorder(">" if msg.is_bigendian else "<")


def _checked_layout(msg):
    """The fields of the message checked against what it claims; the structured dtype and field table."""
    names = [f.name for f in msg.fields]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise CloudFormatError(f"field {repeated[0]!r} is declared twice (fields: {names})")
    missing = [axis for axis in "xyz" if axis not in names]
    if missing:
        raise CloudFormatError(f"cloud has no {'/'.join(missing)} field (fields: {names})")
    if not isinstance(msg.point_step, int) or msg.point_step <= 0:
        raise CloudFormatError(f"point_step = {msg.point_step!r}: must be > 0")
    fields = {}
    for field in msg.fields:
        dtype = _field_dtype(field, msg)
        count = field.count
        if field.name in ("x", "y", "z") + COLOR_FIELDS:
            if count != 1:
                raise CloudFormatError(f"field {field.name!r} has count {count}: x, y, z and rgb must be one value "
                                       "per point")
        elif count < 1:
            count = 1   # some drivers leave count 0 on fields we never read
        if field.offset < 0 or field.offset + dtype.itemsize * count > msg.point_step:
            raise CloudFormatError(f"field {field.name!r} (offset {field.offset}, {count} x {dtype.itemsize} bytes) "
                                   f"does not fit a {msg.point_step}-byte point")
        fields[field.name] = (field, dtype, count)
    for axis in "xyz":
        if fields[axis][0].datatype not in (_FLOAT32, _FLOAT64):
            raise CloudFormatError(f"field {axis!r} has datatype {fields[axis][0].datatype}: x, y, z must be "
                                   "FLOAT32 (7) or FLOAT64 (8) metres")
    read = [n for n in ("x", "y", "z") + COLOR_FIELDS if n in fields]
    spans = sorted((fields[n][0].offset, fields[n][0].offset + fields[n][1].itemsize, n) for n in read)
    for (a0, a1, a), (b0, _, b) in zip(spans, spans[1:]):
        if b0 < a1:
            raise CloudFormatError(f"fields {a!r} and {b!r} overlap (offsets {a0} and {b0})")
    dtype = np.dtype({"names": read, "formats": [fields[n][1] for n in read],
                      "offsets": [fields[n][0].offset for n in read], "itemsize": msg.point_step})
    return dtype, fields


def cloud_msg_columns(msg) -> PointColumns:
    """sensor_msgs/PointCloud2 -> PointColumns, without a per-point loop and, for a dense little-endian float32
    cloud, without a copy (views of the message buffer).

    Every field is checked against what the message claims (datatypes, counts, offsets inside point_step, no
    overlaps, buffer size, byte order); what cannot be read exactly raises CloudFormatError, never a guess. rgb
    (or rgba) is read as PCL packs it, FLOAT32 or UINT32 bits 0x00RRGGBB; a colour field of any other type is
    refused (a colour read wrongly would give a confident wrong label). No colour field: rgb None (unknown).
    """
    dtype, fields = _checked_layout(msg)
    n = msg.width * msg.height
    if msg.row_step < msg.width * msg.point_step or len(msg.data) < msg.row_step * msg.height:
        raise CloudFormatError(
            f"cloud buffer of {len(msg.data)} bytes does not hold {msg.height}x{msg.width} points "
            f"of {msg.point_step} bytes (row_step {msg.row_step})")
    if msg.row_step == msg.width * msg.point_step:
        structured = np.frombuffer(msg.data, dtype=dtype, count=n)
    else:  # rows padded past width*point_step: cut each row, then reinterpret as structured points
        buf = np.frombuffer(msg.data, dtype=np.uint8, count=msg.row_step * msg.height).reshape(msg.height, -1)
        structured = np.ascontiguousarray(buf[:, :msg.width * msg.point_step]).view(dtype).reshape(n)
    with np.errstate(all="ignore"):
        xyz = [_as_float32(structured[axis]) for axis in "xyz"]
        # about a thousand points, evenly spread, are enough to tell a wrong byte order or layout
        sample = np.abs(np.stack([a[:: max(1, n // 1000)] for a in xyz]))
        sample = sample[:, np.isfinite(sample).all(axis=0)]
        implausible = (sample < PLAUSIBLE_RANGE_M[0]) | (sample > PLAUSIBLE_RANGE_M[1])
        if sample.size and implausible.mean() > 0.5:
            raise CloudFormatError(
                f"{implausible.mean():.0%} of the coordinates are below {PLAUSIBLE_RANGE_M[0]:g} m or above "
                f"{PLAUSIBLE_RANGE_M[1]:g} m: not a sensor's cloud as declared "
                f"(is_bigendian = {bool(msg.is_bigendian)}, fields "
                f"{[(f.name, f.offset, f.datatype) for f in msg.fields]})")
    rgb = None
    colour = next((c for c in COLOR_FIELDS if c in fields), None)
    if colour is not None:
        datatype = fields[colour][0].datatype
        if datatype == _FLOAT32:
            rgb = _as_float32(structured[colour])
        elif datatype == _UINT32:  # the same bits, reinterpreted
            rgb = np.ascontiguousarray(structured[colour], dtype=np.uint32).view(np.float32)
        else:
            raise CloudFormatError(f"field {colour!r} has datatype {datatype}: colour must be packed 0x00RRGGBB "
                                   f"in FLOAT32 (7) or UINT32 (6)")
    # x, y, z, rgb as four native float32 (or uint32 rgb: the same bits) filling each point: one (N,4) view
    layout = [(fields[name][0].offset, fields[name][1]) for name in ("x", "y", "z", colour)] if colour else []
    packed = msg.point_step == 16 and [offset for offset, _ in layout] == [0, 4, 8, 12] and all(
        t.isnative and t.itemsize == 4 for _, t in layout)
    block = _packed_block(structured.view(np.float32).reshape(n, 4)) if packed and n else None
    return PointColumns(*xyz, rgb, block)


def _as_float32(column):
    """A float32 view when the column already is native float32, else a converted copy."""
    return column if column.dtype == np.float32 else column.astype(np.float32)


def cloud_msg_to_array(msg, remove_nans=True):
    """sensor_msgs/PointCloud2 -> (N,4) float32 [x, y, z, rgb] (see cloud_msg_columns; CloudFormatError)."""
    columns = cloud_msg_columns(msg)
    if not remove_nans:
        return columns.rows()
    finite = columns.finite()
    return columns.rows() if finite.all() else columns.rows(np.flatnonzero(finite))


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
    # isfinite over the contiguous rows, colour included (NaN: unknown, which a dense cloud may have): a third
    # of the time of isfinite on the strided (N,3) view (measured)
    finite = np.isfinite(points)
    msg.is_dense = bool(finite.all() or finite[:, :3].all())
    msg.data = np.ascontiguousarray(points).tobytes()
    return msg
