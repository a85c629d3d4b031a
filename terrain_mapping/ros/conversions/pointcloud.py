"""``sensor_msgs/PointCloud2`` ↔ numpy structured arrays, and the radar's cloud.

Any INT8…FLOAT64 fields, either byte order, ``point_step`` padding, ``row_step`` padding, organised or
not (:func:`pointcloud2_to_array`, :func:`array_to_pointcloud2`); :func:`radar_points_from_cloud` reads a
radar cloud into :data:`~terrain_mapping.domain.radar_scan.POINT_DTYPE` points and checks it against the
radar contract.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from terrain_mapping.domain.errors import ConversionError
from terrain_mapping.domain.radar_scan import POINT_DTYPE, POINT_FIELDS
from terrain_mapping.ros.conversions.decoding import _count
from terrain_mapping.ros.diagnostics import REASON_CLOUD, REASON_FRAME, ContractError

__all__ = ["array_to_pointcloud2", "pointcloud2_to_array", "radar_points_from_cloud"]

#: PointField datatype code → numpy dtype character (sensor_msgs/PointField constants).
_DATATYPE_TO_NUMPY: dict[int, str] = {
    PointField.INT8: "i1",
    PointField.UINT8: "u1",
    PointField.INT16: "i2",
    PointField.UINT16: "u2",
    PointField.INT32: "i4",
    PointField.UINT32: "u4",
    PointField.FLOAT32: "f4",
    PointField.FLOAT64: "f8",
}
_NUMPY_TO_DATATYPE: dict[str, int] = {v: k for k, v in _DATATYPE_TO_NUMPY.items()}


def _names(dtype: np.dtype) -> tuple[str, ...]:
    """The field names of a structured dtype (none for a plain one)."""
    return dtype.names or ()


def _field_dtype(dtype: np.dtype, name: str) -> np.dtype:
    """The dtype of field ``name`` of a structured dtype."""
    fields = dtype.fields
    if fields is None or name not in fields:
        raise ConversionError(f"dtype {dtype} has no field {name!r}")
    return fields[name][0]


def _cloud_dtype(msg: PointCloud2) -> np.dtype:
    """The numpy dtype of one point of ``msg``, honouring offsets, byte order and point_step padding."""
    order = ">" if bool(msg.is_bigendian) else "<"
    point_step = _count(msg.point_step, "PointCloud2 point_step")
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    for field in msg.fields:
        name = field.name
        if not isinstance(name, str) or not name:
            raise ContractError(REASON_CLOUD, f"a PointCloud2 field has the name {name!r}")
        datatype = _count(field.datatype, f"PointCloud2 field {name!r} datatype")
        code = _DATATYPE_TO_NUMPY.get(datatype)
        if code is None:
            raise ContractError(
                REASON_CLOUD,
                f"PointCloud2 field {name!r} has unknown datatype {datatype}; "
                f"expected one of {sorted(_DATATYPE_TO_NUMPY)} (sensor_msgs/PointField INT8..FLOAT64)",
            )
        if name in names:
            raise ContractError(REASON_CLOUD, f"PointCloud2 field {name!r} appears twice")
        # count 0 is read as 1, as sensor_msgs_py does; the radar's own fields must say 1 (checked apart).
        count = max(_count(field.count, f"PointCloud2 field {name!r} count"), 1)
        offset = _count(field.offset, f"PointCloud2 field {name!r} offset")
        size = np.dtype(code).itemsize * count
        if offset + size > point_step:
            raise ContractError(
                REASON_CLOUD,
                f"PointCloud2 field {name!r} (offset {offset}, {size} bytes) does not fit in "
                f"point_step = {point_step} bytes",
            )
        names.append(name)
        formats.append(order + code if count == 1 else (np.dtype(order + code), (count,)))
        offsets.append(offset)
    try:
        dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})
    except (ValueError, TypeError) as exc:
        raise ContractError(
            REASON_CLOUD, f"PointCloud2 fields do not fit in point_step = {point_step} bytes: {exc}"
        ) from exc
    return dtype


def pointcloud2_to_array(msg: PointCloud2, *, fields: Sequence[str] | None = None) -> NDArray[np.void]:
    """Decode a PointCloud2 into a 1-D structured array in native byte order.

    Parameters
    ----------
    msg : sensor_msgs.msg.PointCloud2
        Any cloud: organised (``height > 1``) clouds are flattened row by row; padding between points
        (``point_step`` larger than the fields) and at row ends (``row_step``) is skipped.
    fields : sequence of str, optional
        Only these fields, in this order; each must exist in the message.

    Returns
    -------
    ndarray, shape (height * width,)
        Structured array, one named field per PointField, native byte order, packed.

    Raises
    ------
    ContractError
        (reason ``cloud``) Unknown datatype, a field that does not fit in ``point_step``, a requested
        field missing, ``row_step`` shorter than a row, or ``data`` not ``height × row_step`` bytes;
        any other failure to read the cloud, too.
    """
    try:
        return _pointcloud2_to_array(msg, fields)
    except ConversionError:
        raise
    except (ValueError, TypeError, OverflowError, AttributeError, MemoryError) as exc:
        raise ContractError(REASON_CLOUD, f"PointCloud2 cannot be read: {type(exc).__name__}: {exc}") from exc


def _pointcloud2_to_array(msg: PointCloud2, fields: Sequence[str] | None) -> NDArray[np.void]:
    n_rows, width = _count(msg.height, "PointCloud2 height"), _count(msg.width, "PointCloud2 width")
    row_step, point_step = _count(msg.row_step, "PointCloud2 row_step"), _count(msg.point_step, "point_step")
    dtype = _cloud_dtype(msg)
    if fields is not None:
        missing = [f for f in fields if f not in _names(dtype)]
        if missing:
            raise ContractError(
                REASON_CLOUD,
                f"PointCloud2 lacks field(s) {', '.join(missing)}; "
                f"it has {', '.join(_names(dtype)) or 'none'}",
            )
    data = msg.data
    # rclpy hands uint8[] over as array.array or bytes; both expose the buffer without a copy.
    buf = memoryview(data).cast("B") if not isinstance(data, (bytes, bytearray)) else memoryview(data)
    expected = n_rows * row_step
    if len(buf) != expected:
        raise ContractError(
            REASON_CLOUD,
            f"PointCloud2 data has {len(buf)} bytes but height × row_step = {n_rows} × {row_step} = "
            f"{expected}",
        )
    if width * point_step > row_step:
        raise ContractError(
            REASON_CLOUD,
            f"PointCloud2 row_step = {row_step} is smaller than width × point_step = {width} × {point_step}",
        )
    if width > 0 and point_step == 0:
        raise ContractError(REASON_CLOUD, f"PointCloud2 has width = {width} points of point_step = 0 bytes")
    if n_rows == 0 or width == 0:
        out_names = list(fields) if fields is not None else list(_names(dtype))
        return np.zeros(0, dtype=_native_packed(dtype, out_names))
    raw = np.frombuffer(buf, dtype=np.uint8).reshape(n_rows, row_step)[:, : width * point_step]
    points = np.ascontiguousarray(raw).view(dtype).reshape(-1)
    names = list(fields) if fields is not None else list(_names(dtype))
    out = np.empty(points.shape[0], dtype=_native_packed(dtype, names))
    for name in names:
        out[name] = points[name]
    return out


def _native_packed(dtype: np.dtype, names: Sequence[str]) -> np.dtype:
    """Packed, native-order version of ``dtype`` restricted to ``names``."""
    parts: list[tuple[Any, ...]] = []
    for name in names:
        sub = _field_dtype(dtype, name)
        if sub.subdtype is not None:
            base, shape = sub.subdtype
            parts.append((name, base.newbyteorder("="), shape))
        else:
            parts.append((name, sub.newbyteorder("=")))
    return np.dtype(parts)


def array_to_pointcloud2(
    points: NDArray[np.void],
    *,
    header: Header | None = None,
    frame_id: str = "map",
    is_dense: bool | None = None,
    big_endian: bool = False,
) -> PointCloud2:
    """Encode a 1-D structured array as an unorganised PointCloud2 (``height = 1``).

    Parameters
    ----------
    points : ndarray, shape (n,)
        Structured array with scalar int/float fields (the radar's ``x y z sigma_h sigma_v``, float32).
    header : std_msgs.msg.Header, optional
        Copied into the message; ``frame_id`` is used when it is absent.
    is_dense : bool, optional
        Defaults to "no NaN/inf in any float field".
    big_endian : bool
        Encode in big-endian byte order (for tests and exotic consumers).
    """
    if points.dtype.names is None:
        raise ConversionError("array_to_pointcloud2 needs a structured array with named fields")
    points = np.asarray(points).reshape(-1)
    order = ">" if big_endian else "<"
    fields, layout, offset = [], [], 0
    for name in _names(points.dtype):
        sub = _field_dtype(points.dtype, name)
        code = sub.kind + str(sub.itemsize)
        if code not in _NUMPY_TO_DATATYPE or sub.subdtype is not None:
            raise ConversionError(f"field {name!r} has dtype {sub} which PointCloud2 cannot carry")
        fields.append(PointField(name=name, offset=offset, datatype=_NUMPY_TO_DATATYPE[code], count=1))
        layout.append((name, order + code))
        offset += sub.itemsize
    packed = np.empty(points.shape[0], dtype=np.dtype(layout))
    for name in _names(points.dtype):
        packed[name] = points[name]
    if is_dense is None:
        is_dense = all(
            bool(np.isfinite(points[n]).all()) for n in _names(points.dtype) if points.dtype[n].kind == "f"
        )
    msg = PointCloud2()
    if header is not None:
        msg.header = header
    else:
        msg.header.frame_id = frame_id
    msg.height = 1
    msg.width = int(points.shape[0])
    msg.fields = fields
    msg.is_bigendian = bool(big_endian)
    msg.point_step = int(offset)
    msg.row_step = int(offset * points.shape[0])
    msg.data = packed.tobytes()
    msg.is_dense = bool(is_dense)
    return msg


#: The datatypes a radar point field may have: the contract's float fields, in single or double precision.
_RADAR_DATATYPES = frozenset({PointField.FLOAT32, PointField.FLOAT64})


def radar_points_from_cloud(msg: PointCloud2, *, expected_frame: str = "map") -> NDArray[np.void]:
    """Decode a radar cloud into :data:`~terrain_mapping.domain.radar_scan.POINT_DTYPE` arrays.

    Each field of :data:`~terrain_mapping.domain.radar_scan.POINT_FIELDS` must be there once, with
    ``count = 1`` and a float datatype (other fields are allowed and ignored, but must be well formed).

    Raises
    ------
    ContractError
        Wrong or empty frame (reason ``frame``), a missing field, a radar field of another count or
        datatype, or malformed data (reason ``cloud``). Non-finite points are *not* removed here: the
        mapper drops them and counts them, so the decision stays in one place.
    """
    frame = msg.header.frame_id
    if expected_frame and frame != expected_frame:
        raise ContractError(REASON_FRAME, f"radar cloud is in frame {frame!r}, expected {expected_frame!r}")
    for field in msg.fields:
        if field.name not in POINT_FIELDS:
            continue
        count = _count(field.count, f"PointCloud2 field {field.name!r} count")
        if count != 1:
            raise ContractError(
                REASON_CLOUD,
                f"radar cloud field {field.name!r} has count = {count}; the radar contract carries one "
                "value per point",
            )
        if field.datatype not in _RADAR_DATATYPES:
            raise ContractError(
                REASON_CLOUD,
                f"radar cloud field {field.name!r} has datatype {field.datatype}; the radar contract "
                f"needs FLOAT32 ({PointField.FLOAT32}) or FLOAT64 ({PointField.FLOAT64})",
            )
    raw = pointcloud2_to_array(msg, fields=POINT_FIELDS)
    out = np.empty(raw.shape[0], dtype=POINT_DTYPE)
    # A FLOAT64 value beyond float32's range becomes ±inf, which the mapper drops like any non-finite point.
    with np.errstate(over="ignore", invalid="ignore"):
        for name in POINT_FIELDS:
            out[name] = raw[name]
    return out

