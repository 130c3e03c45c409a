"""Write RealSense-SDK-layout ROS1 ``.bag`` recordings (colour + depth), streaming, with rosbags.

The layout and message types are those the RealSense SDK / Viewer writes (file version 3), so
:func:`lerobot_handshadow.convert.recording.bag_reader.open_recording` (and the SDK) read them like a
camera recording::

    /file_version                                   std_msgs/UInt32 = 3
    /device_0/info, /device_0/sensor_N/info         diagnostic_msgs/KeyValue
    /device_0/sensor_0/Depth_0/info                 realsense_msgs/StreamInfo (fps, "mono16")
    /device_0/sensor_0/Depth_0/info/camera_info     sensor_msgs/CameraInfo (K, D, model)
    /device_0/sensor_0/Depth_0/tf/0                 geometry_msgs/Transform (identity: reference)
    /device_0/sensor_0/Depth_0/image/data           sensor_msgs/Image (z16 as mono16)
    /device_0/sensor_0/Depth_0/image/metadata       diagnostic_msgs/KeyValue
    /device_0/sensor_0/option/Depth Units/value     std_msgs/Float32 (metres per unit)
    /device_0/sensor_1/Color_0/...                  the same for colour; tf/0 = depth → colour

Extrinsics follow the SDK: ``Stream_i/tf/<ref>`` maps points from the reference stream's
optical frame to stream i's (``p_stream = R p_ref + t``); depth is the reference.
Frame times: ``t_s`` (seconds, ≥ 0) is the image header stamp (what the SDK reports as the frame
timestamp, in ms); the bag record time is ``t_s`` + 2 ns. The SDK's reader takes the static
description (file version, info, intrinsics, extrinsics, options) at record time 1 ns (ROS time 0
is invalid; the index loader drops such messages, ``/file_version`` with them) and streams frames
from 2 ns on.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from types import TracebackType
from typing import Self

import numpy as np
from rosbags.rosbag1 import Writer, WriterError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lerobot_handshadow.types import Intrinsics, RigidTransform

logger = logging.getLogger(__name__)

FILE_VERSION = 3
"""RealSense bag format version written (the current SDK's)."""
DEVICE_NAME = "lerobot_handshadow RealSenseBagWriter"
STREAM_INFO_TYPE = "realsense_msgs/msg/StreamInfo"
STREAM_INFO_MSG = """\
# Stream meta information (the stream type is part of the topic name)
uint32 fps          # nominal frame rate, Hz
string encoding     # pixel format of the stream
bool is_recommended # whether the SDK recommends this stream profile
"""
DEPTH_PREFIX = "/device_0/sensor_0/Depth_0"
COLOR_PREFIX = "/device_0/sensor_1/Color_0"
DEPTH_SENSOR = "/device_0/sensor_0"
COLOR_SENSOR = "/device_0/sensor_1"
COLOR_ENCODINGS = {"rgb8": "rgb8", "bgr8": "bgr8", "yuyv": "YUYV"}
"""``color_encoding`` argument → encoding string the SDK writes."""
TIMESTAMP_DOMAIN = "Hardware Clock"
STATIC_RECORD_NS = 1
"""Bag record time of the static description (the SDK's ``get_static_file_info_timestamp``)."""
FRAME_RECORD_OFFSET_NS = 2
"""Bag record time of a frame captured at ``t_s`` = ``t_s`` in ns + this (the SDK streams from 2 ns)."""

_IMAGE = "sensor_msgs/msg/Image"
_CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
_KEY_VALUE = "diagnostic_msgs/msg/KeyValue"
_TRANSFORM = "geometry_msgs/msg/Transform"

# RGB → Y'CbCr (BT.601, limited range): the inverse of OpenCV's YUYV → RGB decoding.
_RGB_TO_YCBCR = np.array(
    [[0.256788, 0.504129, 0.097906], [-0.148223, -0.290993, 0.439216], [0.439216, -0.367788, -0.071427]]
)
_YCBCR_OFFSET = np.array([16.0, 128.0, 128.0])


def sdk_distortion_name(model: str) -> str:
    """Our model name (``brown_conrady``) → the SDK's camera_info name (``Brown Conrady``)."""
    return " ".join(word.capitalize() for word in model.split("_"))


def rgb_to_yuyv(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB (W even) → (H, W, 2) uint8 YUYV (Y0 U Y1 V per pixel pair)."""
    ycc = rgb.astype(np.float32) @ _RGB_TO_YCBCR.T.astype(np.float32) + _YCBCR_OFFSET.astype(np.float32)
    out = np.empty((*rgb.shape[:2], 2), dtype=np.uint8)
    out[..., 0] = np.clip(np.rint(ycc[..., 0]), 0, 255)
    chroma = 0.5 * (ycc[:, 0::2, 1:] + ycc[:, 1::2, 1:])  # (H, W/2, 2): Cb, Cr per pixel pair
    out[:, 0::2, 1] = np.clip(np.rint(chroma[..., 0]), 0, 255)
    out[:, 1::2, 1] = np.clip(np.rint(chroma[..., 1]), 0, 255)
    return out


def quaternion_xyzw(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, dtype=np.float64)
    trace = np.trace(R)
    if trace > 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        xyz = [0.0, 0.0, 0.0]
        xyz[i] = 0.25 * s
        xyz[j] = (R[j, i] + R[i, j]) / s
        xyz[k] = (R[k, i] + R[i, k]) / s
        q = (*xyz, (R[k, j] - R[j, k]) / s)
    norm = math.sqrt(sum(c * c for c in q))
    return tuple(float(c) / norm for c in q)  # type: ignore[return-value]


class RealSenseBagWriter:
    """Context manager writing one colour + one depth stream in the SDK layout.

    Frames are written as they come (rosbags flushes ~1 MB chunks): memory does not grow
    with the recording's length. ``add_color`` takes RGB and stores it in ``color_encoding``
    (``rgb8``, ``bgr8`` or ``yuyv``); ``add_depth`` takes raw z16 codes (metres =
    code · ``depth_units_m``).
    """

    def __init__(
        self,
        path: str | Path,
        color_intr: Intrinsics,
        depth_intr: Intrinsics,
        depth_to_color: RigidTransform,
        depth_units_m: float,
        color_fps: float = 30,
        depth_fps: float = 30,
        color_encoding: str = "rgb8",
    ) -> None:
        self.path = Path(path)
        if color_encoding not in COLOR_ENCODINGS:
            raise ValueError(
                f"color_encoding {color_encoding!r} unsupported; expected one of {list(COLOR_ENCODINGS)}"
            )
        if color_encoding == "yuyv" and color_intr.width % 2:
            raise ValueError(f"yuyv needs an even image width, the colour stream is {color_intr.width} wide")
        if not (math.isfinite(depth_units_m) and depth_units_m > 0):
            raise ValueError(f"depth_units_m must be a positive number of metres, got {depth_units_m!r}")
        self.color_intr = color_intr
        self.depth_intr = depth_intr
        self.depth_to_color = depth_to_color
        self.depth_units_m = float(depth_units_m)
        self.color_fps = color_fps
        self.depth_fps = depth_fps
        self.color_encoding = color_encoding
        self._typestore = get_typestore(Stores.ROS1_NOETIC)
        self._typestore.register(get_types_from_msg(STREAM_INFO_MSG, STREAM_INFO_TYPE))
        self._writer: Writer | None = None
        self._connections: dict[str, object] = {}
        self._seq = {COLOR_PREFIX: 0, DEPTH_PREFIX: 0}

    def __enter__(self) -> Self:
        try:
            writer = Writer(self.path)
            writer.open()
        except WriterError as err:
            raise FileExistsError(f"{self.path}: {err}") from None
        self._writer = writer
        self._write_static()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()  # also after an error: what was written stays a readable bag

    def add_color(self, t_s: float, rgb: np.ndarray) -> None:
        """Append a colour frame captured at ``t_s`` seconds: (H, W, 3) uint8 RGB."""
        h, w = self.color_intr.height, self.color_intr.width
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"colour frame must be ({h}, {w}, 3) uint8 RGB, got {rgb.shape} {rgb.dtype}")
        if self.color_encoding == "bgr8":
            data, step = np.ascontiguousarray(rgb[..., ::-1]), 3 * w
        elif self.color_encoding == "yuyv":
            data, step = rgb_to_yuyv(rgb), 2 * w
        else:
            data, step = np.ascontiguousarray(rgb), 3 * w
        self._write_image(COLOR_PREFIX, t_s, data, COLOR_ENCODINGS[self.color_encoding], step)

    def add_depth(self, t_s: float, depth_u16: np.ndarray) -> None:
        """Append a depth frame captured at ``t_s`` seconds: (H, W) uint16 z16 codes, 0 = no depth."""
        h, w = self.depth_intr.height, self.depth_intr.width
        if depth_u16.shape != (h, w) or depth_u16.dtype != np.uint16:
            raise ValueError(
                f"depth frame must be ({h}, {w}) uint16, got {depth_u16.shape} {depth_u16.dtype}"
            )
        self._write_image(DEPTH_PREFIX, t_s, depth_u16.astype("<u2", copy=False), "mono16", 2 * w)

    def _write_image(self, prefix: str, t_s: float, data: np.ndarray, encoding: str, step: int) -> None:
        if self._writer is None:
            raise RuntimeError(
                f"{self.path}: use RealSenseBagWriter as a context manager (`with ... as writer`)"
            )
        if not (math.isfinite(t_s) and t_s >= 0):
            raise ValueError(f"frame time must be a finite number of seconds ≥ 0, got {t_s!r}")
        t_ns = round(t_s * 1e9)
        record_ns = t_ns + FRAME_RECORD_OFFSET_NS
        ts = self._typestore
        seq = self._seq[prefix]
        self._seq[prefix] = seq + 1
        stamp = ts.types["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        header = ts.types["std_msgs/msg/Header"](seq=seq, stamp=stamp, frame_id="0")
        h, w = data.shape[:2]
        image = ts.types[_IMAGE](
            header=header,
            height=h,
            width=w,
            encoding=encoding,
            is_bigendian=0,
            step=step,
            data=data.reshape(-1).view(np.uint8),
        )
        self._write(f"{prefix}/image/data", _IMAGE, record_ns, image)
        for key, value in (
            ("timestamp_domain", TIMESTAMP_DOMAIN),
            ("Frame Counter", str(seq)),
            ("Frame Timestamp", str(t_ns // 1000)),
        ):
            self._write(
                f"{prefix}/image/metadata", _KEY_VALUE, record_ns, ts.types[_KEY_VALUE](key=key, value=value)
            )

    def _write(self, topic: str, msgtype: str, t_ns: int, msg: object) -> None:
        assert self._writer is not None
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(topic, msgtype, typestore=self._typestore)
            self._connections[topic] = conn
        self._writer.write(conn, t_ns, self._typestore.serialize_ros1(msg, msgtype))

    def _write_static(self) -> None:
        """File version, device/sensor info, stream info, intrinsics, extrinsics, depth units."""
        ts = self._typestore
        types = ts.types
        self._write(
            "/file_version",
            "std_msgs/msg/UInt32",
            STATIC_RECORD_NS,
            types["std_msgs/msg/UInt32"](data=FILE_VERSION),
        )
        self._write(
            "/device_0/info", _KEY_VALUE, STATIC_RECORD_NS, types[_KEY_VALUE](key="Name", value=DEVICE_NAME)
        )
        streams = (
            (DEPTH_SENSOR, DEPTH_PREFIX, "Stereo Module", self.depth_fps, "mono16", self.depth_intr),
            (
                COLOR_SENSOR,
                COLOR_PREFIX,
                "RGB Camera",
                self.color_fps,
                COLOR_ENCODINGS[self.color_encoding],
                self.color_intr,
            ),
        )
        for sensor, prefix, name, fps, encoding, intr in streams:
            self._write(
                f"{sensor}/info", _KEY_VALUE, STATIC_RECORD_NS, types[_KEY_VALUE](key="Name", value=name)
            )
            info = types[STREAM_INFO_TYPE](fps=round(fps), encoding=encoding, is_recommended=True)
            self._write(f"{prefix}/info", STREAM_INFO_TYPE, STATIC_RECORD_NS, info)
            self._write(f"{prefix}/info/camera_info", _CAMERA_INFO, STATIC_RECORD_NS, self._camera_info(intr))
        self._write(
            f"{DEPTH_PREFIX}/tf/0", _TRANSFORM, STATIC_RECORD_NS, self._transform(RigidTransform.identity())
        )
        self._write(
            f"{COLOR_PREFIX}/tf/0", _TRANSFORM, STATIC_RECORD_NS, self._transform(self.depth_to_color)
        )
        units = f"{DEPTH_SENSOR}/option/Depth Units"
        self._write(
            f"{units}/value",
            "std_msgs/msg/Float32",
            STATIC_RECORD_NS,
            types["std_msgs/msg/Float32"](data=self.depth_units_m),
        )
        description = types["std_msgs/msg/String"](data="Number of meters represented by a single depth unit")
        self._write(f"{units}/description", "std_msgs/msg/String", STATIC_RECORD_NS, description)

    def _camera_info(self, intr: Intrinsics) -> object:
        types = self._typestore.types
        coeffs = np.zeros(5)
        coeffs[: len(intr.coeffs)] = intr.coeffs
        return types[_CAMERA_INFO](
            header=types["std_msgs/msg/Header"](
                seq=0, stamp=types["builtin_interfaces/msg/Time"](sec=0, nanosec=0), frame_id=""
            ),
            height=intr.height,
            width=intr.width,
            distortion_model=sdk_distortion_name(intr.model),
            D=coeffs,
            K=np.array([intr.fx, 0.0, intr.cx, 0.0, intr.fy, intr.cy, 0.0, 0.0, 1.0]),
            R=np.zeros(9),
            P=np.zeros(12),
            binning_x=0,
            binning_y=0,
            roi=types["sensor_msgs/msg/RegionOfInterest"](
                x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
            ),
        )

    def _transform(self, transform: RigidTransform) -> object:
        types = self._typestore.types
        x, y, z, w = quaternion_xyzw(transform.R)
        tx, ty, tz = (float(v) for v in transform.t_m)
        return types[_TRANSFORM](
            translation=types["geometry_msgs/msg/Vector3"](x=tx, y=ty, z=tz),
            rotation=types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
        )


def write_prefix(src: Path, dst: Path, duration_s: float) -> Path:
    """``dst``: the ROS1 bag ``src`` with only its messages of the first ``duration_s`` seconds (bag
    time), the static description (written first) included: a shorter recording of the same take."""
    from rosbags.rosbag1 import Reader

    with Reader(src) as reader, Writer(dst) as writer:
        out = {
            c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
            for c in reader.connections
        }
        end_ns = reader.start_time + round(duration_s * 1e9)
        for conn, t_ns, raw in reader.messages():
            if t_ns <= end_ns:
                writer.write(out[conn.id], t_ns, raw)
    return dst
