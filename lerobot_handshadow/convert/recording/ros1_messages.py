"""Decoders of the fixed ROS1 message types a RealSense SDK recording holds, without rosbags' types.

rosbags parses each connection's definition, generates Python code for it and compiles ≈ 15
serialisers per type on first use (tens of ms per recording). The SDK writes a handful of
types whose layout never changes, so they are decoded here by ``struct`` and ``numpy`` directly.

The ROS1 wire format: little-endian and packed (no alignment); ``string`` = uint32 byte count +
UTF-8 bytes; ``time`` = uint32 sec + uint32 nsec; ``T[n]`` = n elements; ``T[]`` = uint32 count +
elements. A layout's identity is its ROS1 md5sum (what every bag connection records beside the
definition): :func:`layout_for` returns a layout only for a connection of that type *and* that
md5, so any other definition goes through rosbags. Decoded messages (immutable named tuples) have
the field names and value types of rosbags' message classes; their arrays (``Image.data``,
``CameraInfo.K`` …) are read-only views of the payload, without a copy, and keep it alive.
"""

from __future__ import annotations

import struct
from collections.abc import Buffer, Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

# Fixed-size runs of fields; a run that ends in "I" ends with the byte count of the next string
# (or the element count of the next sequence), read right after it.
_U32 = struct.Struct("<I")
_F32 = struct.Struct("<f")
_BOOL = struct.Struct("<?")
_HEADER = struct.Struct("<IIII")  # seq, stamp sec, stamp nsec, len(frame_id)
_SIZE_AND_LEN = struct.Struct("<III")  # height, width, len(encoding / distortion_model)
_IMAGE_TAIL = struct.Struct("<BII")  # is_bigendian, step, len(data)
_U32_AND_LEN = struct.Struct("<II")  # fps, len(encoding)
# binning_x, binning_y, then the roi: x_offset, y_offset, height, width, do_rectify
_BINNING_ROI = struct.Struct("<IIIIII?")
_XYZ = struct.Struct("<ddd")
_XYZW = struct.Struct("<dddd")
_UINT8 = np.dtype(np.uint8)
_FLOAT64 = np.dtype("<f8")


class Ros1DecodeError(ValueError):
    """A payload that is not a valid serialisation of its type (truncated, overlong or not UTF-8)."""


class _Cursor:
    """Reads the fields of one serialised message in order; every read is bounds-checked."""

    __slots__ = ("_buf", "_msgtype", "_pos", "_size")

    def __init__(self, payload: Buffer, msgtype: str) -> None:
        self._buf = memoryview(payload).cast("B")
        self._size = len(self._buf)
        self._msgtype = msgtype
        self._pos = 0

    def _take(self, n: int) -> int:
        """Start of the next ``n`` bytes (advancing past them)."""
        start = self._pos
        if start + n > self._size:
            raise Ros1DecodeError(
                f"truncated {self._msgtype}: {n} bytes needed at byte {start}, the message has {self._size}"
            )
        self._pos = start + n
        return start

    def fixed(self, layout: struct.Struct) -> tuple[Any, ...]:
        """The next fixed-size fields."""
        return layout.unpack_from(self._buf, self._take(layout.size))

    def text(self, n: int) -> str:
        """The next ``n`` bytes, as UTF-8 (a string whose byte count was just read)."""
        start = self._take(n)
        try:
            return str(self._buf[start : start + n], "utf-8")
        except UnicodeDecodeError as err:
            raise Ros1DecodeError(f"{self._msgtype}: a string at byte {start} is not UTF-8 ({err})") from None

    def string(self) -> str:
        """A ``string`` field: uint32 byte count, then UTF-8."""
        return self.text(self.fixed(_U32)[0])

    def array(self, dtype: np.dtype, count: int) -> np.ndarray:
        """The next ``count`` elements (``T[count]``, or a sequence whose count was just read): a
        read-only view of the payload."""
        return np.frombuffer(self._buf, dtype, count, self._take(count * dtype.itemsize))

    def end(self) -> None:
        if self._pos != self._size:
            raise Ros1DecodeError(
                f"{self._msgtype}: {self._size - self._pos} bytes left after the last field "
                f"(the message has {self._size}, its fields {self._pos})"
            )


# -- messages (field names as rosbags' classes) -----------------------------------------------


class Time(NamedTuple):
    """``time`` (builtin_interfaces/msg/Time in rosbags): seconds and nanoseconds."""

    sec: int
    nanosec: int


class Header(NamedTuple):
    """std_msgs/msg/Header (ROS1: with ``seq``)."""

    seq: int
    stamp: Time
    frame_id: str


class UInt32(NamedTuple):
    """std_msgs/msg/UInt32."""

    data: int


class Float32(NamedTuple):
    """std_msgs/msg/Float32."""

    data: float


class KeyValue(NamedTuple):
    """diagnostic_msgs/msg/KeyValue."""

    key: str
    value: str


class StreamInfo(NamedTuple):
    """realsense_msgs/msg/StreamInfo: nominal frame rate (Hz), pixel format, SDK recommendation."""

    fps: int
    encoding: str
    is_recommended: bool


class RegionOfInterest(NamedTuple):
    """sensor_msgs/msg/RegionOfInterest (pixels)."""

    x_offset: int
    y_offset: int
    height: int
    width: int
    do_rectify: bool


class CameraInfo(NamedTuple):
    """sensor_msgs/msg/CameraInfo (ROS1 names ``D``, ``K``, ``R``, ``P``; arrays are float64 views)."""

    header: Header
    height: int
    width: int
    distortion_model: str
    D: np.ndarray
    K: np.ndarray
    R: np.ndarray
    P: np.ndarray
    binning_x: int
    binning_y: int
    roi: RegionOfInterest


class Vector3(NamedTuple):
    """geometry_msgs/msg/Vector3."""

    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    """geometry_msgs/msg/Quaternion."""

    x: float
    y: float
    z: float
    w: float


class Transform(NamedTuple):
    """geometry_msgs/msg/Transform (metres; rotation as a quaternion)."""

    translation: Vector3
    rotation: Quaternion


class Image(NamedTuple):
    """sensor_msgs/msg/Image; ``data`` is a read-only uint8 view of the payload (no copy)."""

    header: Header
    height: int
    width: int
    encoding: str
    is_bigendian: int
    step: int
    data: np.ndarray


# -- readers ------------------------------------------------------------------------------


def _header(c: _Cursor) -> Header:
    seq, sec, nanosec, n = c.fixed(_HEADER)
    return Header(seq, Time(sec, nanosec), c.text(n))


def _uint32(c: _Cursor) -> UInt32:
    return UInt32(*c.fixed(_U32))


def _float32(c: _Cursor) -> Float32:
    return Float32(*c.fixed(_F32))


def _key_value(c: _Cursor) -> KeyValue:
    return KeyValue(c.string(), c.string())


def _stream_info(c: _Cursor) -> StreamInfo:
    fps, n = c.fixed(_U32_AND_LEN)
    encoding = c.text(n)
    return StreamInfo(fps, encoding, *c.fixed(_BOOL))


def _camera_info(c: _Cursor) -> CameraInfo:
    header = _header(c)
    height, width, n = c.fixed(_SIZE_AND_LEN)
    model = c.text(n)
    D = c.array(_FLOAT64, c.fixed(_U32)[0])
    K, R, P = c.array(_FLOAT64, 9), c.array(_FLOAT64, 9), c.array(_FLOAT64, 12)
    binning_x, binning_y, *roi = c.fixed(_BINNING_ROI)
    return CameraInfo(header, height, width, model, D, K, R, P, binning_x, binning_y, RegionOfInterest(*roi))


def _transform(c: _Cursor) -> Transform:
    return Transform(Vector3(*c.fixed(_XYZ)), Quaternion(*c.fixed(_XYZW)))


def _image(c: _Cursor) -> Image:
    header = _header(c)
    height, width, n = c.fixed(_SIZE_AND_LEN)
    encoding = c.text(n)
    is_bigendian, step, n = c.fixed(_IMAGE_TAIL)
    return Image(header, height, width, encoding, is_bigendian, step, c.array(_UINT8, n))


@dataclass(frozen=True)
class Ros1Layout:
    """One message type's ROS1 serialisation: its md5sum (the definition's identity) and reader."""

    msgtype: str
    """rosbags' type name, e.g. ``sensor_msgs/msg/Image``."""
    md5: str
    """ROS1 md5sum of the definition this reader implements."""
    read: Callable[[_Cursor], Any]

    def decode(self, payload: Buffer) -> Any:
        """The message serialised in ``payload`` (all of it); raises :class:`Ros1DecodeError`."""
        cursor = _Cursor(payload, self.msgtype)
        message = self.read(cursor)
        cursor.end()
        return message


LAYOUTS: Mapping[str, Ros1Layout] = {
    layout.msgtype: layout
    for layout in (
        Ros1Layout("std_msgs/msg/UInt32", "304a39449588c7f8ce2df6e8001c5fce", _uint32),
        Ros1Layout("std_msgs/msg/Float32", "73fcbf46b49191e672908e50842a83d4", _float32),
        Ros1Layout("diagnostic_msgs/msg/KeyValue", "cf57fdc6617a881a88c16e768132149c", _key_value),
        Ros1Layout("realsense_msgs/msg/StreamInfo", "311d7e24eac31bb87271d041bf70ff7d", _stream_info),
        Ros1Layout("sensor_msgs/msg/CameraInfo", "c9a58c1b0b154e0e6da7578cb991d214", _camera_info),
        Ros1Layout("geometry_msgs/msg/Transform", "ac9eff44abf714214112b05d54a3cf9b", _transform),
        Ros1Layout("sensor_msgs/msg/Image", "060021388200f6f0f447d0fcd9c64743", _image),
    )
}
"""The layouts decoded here, by type name."""


def layout_for(msgtype: str, md5: str) -> Ros1Layout | None:
    """The layout of a connection of type ``msgtype`` whose definition has ROS1 md5sum ``md5``,
    or None (another type, or another definition under that name)."""
    layout = LAYOUTS.get(msgtype)
    return layout if layout is not None and layout.md5 == md5 else None
