"""ROS 2 bags (rosbag2: a folder with ``metadata.yaml``, or one ``.mcap`` / ``.db3`` file) as
``realsense-ros`` records them, read with rosbags.

Topics (found automatically, or named in :class:`Rosbag2Config`):

* colour: ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8, yuv422_yuy2, uyvy) or
  ``sensor_msgs/CompressedImage`` (JPEG/PNG), ``…/color/image_raw[/compressed]`` preferred;
* depth: ``…/aligned_depth_to_color/image_raw`` (already in the colour camera: identity
  extrinsics) or raw ``…/depth/image_rect_raw``; 16UC1/mono16 (codes of ``depth_units_m``,
  realsense-ros: mm), 32FC1 (m), or ``compressedDepth`` PNG;
* intrinsics: the ``camera_info`` beside each image topic (``…/color/camera_info``);
* extrinsics of raw depth: ``…/extrinsics/depth_to_color`` (``realsense2_camera_msgs/Extrinsics``,
  column-major rotation, ``p_color = R p_depth + t``), else ``/tf_static`` between the two
  camera_info frames.

Capture times are the header stamps (both streams on the camera's clock), else the bag receive
times when a stream has none. Opening reads the metadata and the colour stream's times; frames
are read one at a time while iterating (each stream by its own reader).
"""

from __future__ import annotations

import logging
import math
import struct
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from lerobot_handshadow.convert.depth.align import AlignConfig
from lerobot_handshadow.convert.recording.base import Recording, read_only, rotation_from_quaternion
from lerobot_handshadow.convert.recording.timeline import measured_fps
from lerobot_handshadow.types import Intrinsics, RigidTransform

logger = logging.getLogger(__name__)

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
EXTRINSICS = "realsense2_camera_msgs/msg/Extrinsics"
EXTRINSICS_MSG = "float64[9] rotation  # column-major 3x3\nfloat64[3] translation  # m\n"
COLOR_TOPICS = (
    "color/image_raw",
    "color/image_raw/compressed",
    "color/image_rect_raw",
    "color/image_rect_color",
    "rgb/image_raw",
    "rgb/image_raw/compressed",
)
"""Colour topic endings, most preferred first (realsense-ros, then common drivers)."""
DEPTH_TOPICS = (
    "aligned_depth_to_color/image_raw",
    "aligned_depth_to_color/image_raw/compressedDepth",
    "depth/image_rect_raw",
    "depth/image_rect_raw/compressedDepth",
    "depth/image_raw",
    "depth/image_raw/compressedDepth",
)
"""Depth topic endings, most preferred first: aligned depth needs no extrinsics."""
COLOR_ENCODINGS = {
    "rgb8": None,
    "bgr8": cv2.COLOR_BGR2RGB,
    "rgba8": cv2.COLOR_RGBA2RGB,
    "bgra8": cv2.COLOR_BGRA2RGB,
    "mono8": cv2.COLOR_GRAY2RGB,
    "yuv422_yuy2": cv2.COLOR_YUV2RGB_YUYV,
    "yuyv": cv2.COLOR_YUV2RGB_YUYV,
    "uyvy": cv2.COLOR_YUV2RGB_UYVY,
    "yuv422": cv2.COLOR_YUV2RGB_UYVY,
}
"""Raw colour encodings read (lower case) → OpenCV conversion to RGB (None: already RGB)."""
_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}
DISTORTION_ALIASES = {"equidistant": "kannala_brandt4"}
_STAMP = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")
_KEY = {"colour": "color", "depth": "depth"}
"""Stream role → its key in :class:`Rosbag2Config`."""
_COMPRESSED_DEPTH_HEADER = 12
"""``compressedDepth`` payloads start with a 12-byte ConfigHeader (format, 2 float params) before the PNG."""


@dataclass(frozen=True)
class Rosbag2Config:
    """Which topics of a ROS 2 bag are the camera (None: found automatically)."""

    color_topic: str | None = None
    """Colour images, e.g. ``/camera/camera/color/image_raw`` (Image or CompressedImage)."""
    depth_topic: str | None = None
    """Depth images, e.g. ``/camera/camera/aligned_depth_to_color/image_raw``."""
    color_info_topic: str | None = None
    """Colour CameraInfo; default: ``camera_info`` beside the colour topic."""
    depth_info_topic: str | None = None
    """Depth CameraInfo; default: ``camera_info`` beside the depth topic."""
    extrinsics_topic: str | None = None
    """Depth → colour extrinsics of raw depth (realsense2_camera_msgs/Extrinsics); default: found,
    else ``/tf_static``."""
    depth_units_m: float = 0.001
    """Metres per code of 16-bit depth (realsense-ros publishes millimetres)."""

    def __post_init__(self) -> None:
        for name in (
            "color_topic",
            "depth_topic",
            "color_info_topic",
            "depth_info_topic",
            "extrinsics_topic",
        ):
            topic = getattr(self, name)
            if topic is not None and not topic.startswith("/"):
                raise ValueError(f"Rosbag2Config.{name} must be an absolute topic name (/…), got {topic!r}")
        if not (math.isfinite(self.depth_units_m) and self.depth_units_m > 0):
            raise ValueError(
                f"Rosbag2Config.depth_units_m must be a positive number of metres, got {self.depth_units_m}"
            )


def is_rosbag2(path: Path) -> bool:
    """A rosbag2 folder (``metadata.yaml``) or storage file (``.mcap``, ``.db3``)."""
    return (path.is_dir() and (path / "metadata.yaml").is_file()) or path.suffix.lower() in (".mcap", ".db3")


def _info_topic(image_topic: str) -> str:
    """``/ns/color/image_raw[/compressed]`` → ``/ns/color/camera_info``."""
    parts = image_topic.rstrip("/").split("/")
    if parts[-1] in ("compressed", "compressedDepth"):
        parts = parts[:-1]
    return "/".join([*parts[:-1], "camera_info"])


def _capture_time_s(raw: bytes | memoryview, receive_ns: int) -> float:
    """Header stamp of a serialised message that starts with a ``std_msgs/Header`` (CDR), in s;
    the receive time when the stamp is zero."""
    layout = _STAMP_BE if raw[1] == 0 else _STAMP
    sec, nanosec = layout.unpack_from(raw, 4)
    return sec + nanosec * 1e-9 if (sec or nanosec) else receive_ns * 1e-9


class Rosbag2Recording(Recording):
    """An opened ROS 2 bag with a colour and a depth image stream."""

    def __init__(
        self, path: Path, config: Rosbag2Config | None = None, align: AlignConfig | None = None
    ) -> None:
        self.path = path
        self.config = config or Rosbag2Config()
        self.align_config = align or AlignConfig()
        self._reader = self._open()
        try:
            self._read_metadata()
        finally:
            self._reader.close()

    # -- opening ---------------------------------------------------------------------------

    def _open(self) -> Reader:
        if not self.path.exists():
            raise self._error(
                "no such file or folder (expected a ROS 2 bag: .mcap, .db3 or a folder with metadata.yaml)"
            )
        try:
            reader = Reader(self.path)
            reader.open()
        except (ReaderError, FileNotFoundError, OSError, KeyError, ValueError) as err:
            raise self._error(f"not a readable ROS 2 bag ({type(err).__name__}: {err})") from None
        return reader

    def _read_metadata(self) -> None:
        self._typestore = get_typestore(Stores.ROS2_HUMBLE)
        self._by_topic = {c.topic: c for c in self._reader.connections}
        self._register_types()
        config = self.config
        self._color = self._image_connection(config.color_topic, COLOR_TOPICS, ("color", "rgb"), "colour")
        self._depth = self._image_connection(config.depth_topic, DEPTH_TOPICS, ("depth",), "depth")
        color_info = self._first(self._info_connection(config.color_info_topic, self._color, "colour"))
        depth_info = self._first(self._info_connection(config.depth_info_topic, self._depth, "depth"))
        self.color_intrinsics = self._intrinsics(color_info, "colour")
        self.depth_intrinsics = self._intrinsics(depth_info, "depth")
        self._aligned = "aligned_depth_to_color" in self._depth.topic
        self.depth_to_color = self._extrinsics(color_info.header.frame_id, depth_info.header.frame_id)
        self.depth_units_m = config.depth_units_m
        color_times = self._times(self._color)
        depth_times = self._times(self._depth)
        self._t0 = color_times[0]
        self.n_color_frames, self.n_depth_frames = len(color_times), len(depth_times)
        self.duration_s = color_times[-1] - color_times[0]
        self.measured_color_fps = measured_fps(color_times)
        depth_fps = measured_fps(depth_times)
        if self.measured_color_fps is None:
            raise self._error(f"{self._color.topic} has one frame: its frame rate is unknown")
        self.color_fps = float(round(self.measured_color_fps))  # ROS 2 images declare no rate
        self.depth_fps = float(round(depth_fps)) if depth_fps else self.color_fps
        self.color_encoding = self._first_encoding(self._color)
        logger.info(
            "%s: colour %s, depth %s (%s)",
            self.path,
            self._color.topic,
            self._depth.topic,
            "aligned to colour" if self._aligned else "raw + extrinsics",
        )

    def _register_types(self) -> None:
        """Types the bag defines that the ROS 2 type store lacks (e.g. realsense2_camera_msgs)."""
        for conn in self._reader.connections:
            if conn.msgtype in self._typestore.types:
                continue
            definition = conn.msgdef.data if conn.msgdef is not None else ""
            try:
                if definition and conn.msgdef.format.name == "IDL":
                    types = get_types_from_idl(definition)
                elif definition:
                    types = get_types_from_msg(definition, conn.msgtype)
                elif conn.msgtype == EXTRINSICS:
                    types = get_types_from_msg(EXTRINSICS_MSG, EXTRINSICS)
                else:
                    continue
                self._typestore.register(types)
            except Exception as err:  # rosbags' parsers raise several error types
                logger.debug("%s: cannot parse the definition of %s (%s)", self.path, conn.msgtype, err)

    def _image_connection(
        self, topic: str | None, endings: tuple[str, ...], words: tuple[str, ...], role: str
    ) -> Connection:
        images = {t: c for t, c in self._by_topic.items() if c.msgtype in (IMAGE, COMPRESSED)}
        if topic is not None:
            if topic not in images:
                raise self._error(
                    f"{role} topic {topic} is not an image topic of this bag; image topics: "
                    f"{', '.join(sorted(images)) or 'none'}"
                )
            return images[topic]
        for ending in endings:
            found = sorted(t for t in images if t.endswith("/" + ending))
            if found:
                if len(found) > 1:
                    logger.info(
                        "%s: several %s topics, using %s (set the topic to choose)", self.path, role, found[0]
                    )
                return images[found[0]]
        found = sorted(
            t for t in images if any(w in t.lower() for w in words) and (role == "depth") == ("depth" in t)
        )
        if not found:
            raise self._error(
                f"no {role} image topic found (looked for …/{endings[0]} and image topics naming "
                f"{' or '.join(words)}); image topics: {', '.join(sorted(images)) or 'none'}. "
                f"Name it with recording.ros2.{_KEY[role]}_topic"
            )
        return images[found[0]]

    def _info_connection(self, topic: str | None, image: Connection, role: str) -> Connection:
        topic = topic or _info_topic(image.topic)
        conn = self._by_topic.get(topic)
        if conn is None or conn.msgtype != CAMERA_INFO:
            raise self._error(
                f"no intrinsics for the {role} stream {image.topic}: topic {topic} (sensor_msgs/CameraInfo) "
                f"is missing; name it with recording.ros2.{_KEY[role]}_info_topic"
            )
        return conn

    def _messages(self, conn: Connection) -> Iterator[tuple[int, bytes]]:
        try:
            for _, t_ns, raw in self._reader.messages(connections=[conn]):
                yield t_ns, raw
        except ReaderError as err:
            raise self._error(f"corrupt data while reading {conn.topic} ({err})") from None

    def _deserialize(self, raw: bytes | memoryview, conn: Connection) -> Any:
        try:
            return self._typestore.deserialize_cdr(raw, conn.msgtype)
        except Exception as err:  # rosbags raises several error types on bad bytes
            raise self._error(f"corrupt {conn.msgtype} message in {conn.topic}: {err}") from None

    def _first(self, conn: Connection) -> Any:
        for _, raw in self._messages(conn):
            return self._deserialize(raw, conn)
        raise self._error(f"{conn.topic} has no messages")

    def _first_encoding(self, conn: Connection) -> str:
        msg = self._first(conn)
        return str(msg.encoding if conn.msgtype == IMAGE else msg.format).lower()

    def _intrinsics(self, info: Any, role: str) -> Intrinsics:
        model = str(info.distortion_model).strip().lower().replace(" ", "_") or "none"
        model = DISTORTION_ALIASES.get(model, model)
        D = [float(c) for c in np.asarray(info.d, dtype=np.float64)]
        return self._camera_info_intrinsics(
            f"the {role} camera_info", info.width, info.height, info.k, model, info.distortion_model, D
        )

    def _extrinsics(self, color_frame: str, depth_frame: str) -> RigidTransform:
        if self._aligned:
            return RigidTransform.identity()
        topic = self.config.extrinsics_topic
        if topic is None:
            found = sorted(
                t
                for t, c in self._by_topic.items()
                if c.msgtype == EXTRINSICS and t.endswith("depth_to_color")
            )
            topic = found[0] if found else None
        if topic is not None:
            conn = self._by_topic.get(topic)
            if conn is None:
                raise self._error(f"extrinsics topic {topic} is not in this bag")
            msg = self._first(conn)
            R = np.asarray(msg.rotation, dtype=np.float64).reshape(3, 3).T  # column-major
            return RigidTransform(R, np.asarray(msg.translation, dtype=np.float64))
        transform = self._tf_static(depth_frame, color_frame)
        if transform is None:
            raise self._error(
                f"raw depth {self._depth.topic} without extrinsics: no …/extrinsics/depth_to_color topic and "
                f"no /tf_static path from {depth_frame!r} to {color_frame!r}; record aligned depth "
                "(align_depth.enable:=true) or name recording.ros2.extrinsics_topic"
            )
        return transform

    def _tf_static(self, depth_frame: str, color_frame: str) -> RigidTransform | None:
        """depth → colour from the static transforms (``p_parent = T p_child`` per edge)."""
        conn = self._by_topic.get("/tf_static")
        if conn is None or conn.msgtype != TF_MESSAGE or not depth_frame or not color_frame:
            return None
        edges: dict[str, list[tuple[str, np.ndarray]]] = {}
        for _, raw in self._messages(conn):
            for tf in self._deserialize(raw, conn).transforms:
                q, t = tf.transform.rotation, tf.transform.translation
                T = np.eye(4)
                try:
                    T[:3, :3] = rotation_from_quaternion(q.x, q.y, q.z, q.w)
                except ValueError:
                    raise self._error(f"/tf_static: a zero quaternion for {tf.child_frame_id}") from None
                T[:3, 3] = (t.x, t.y, t.z)
                parent, child = tf.header.frame_id.lstrip("/"), tf.child_frame_id.lstrip("/")
                edges.setdefault(child, []).append((parent, T))  # child coords → parent coords
                edges.setdefault(parent, []).append((child, np.linalg.inv(T)))
        start, goal = depth_frame.lstrip("/"), color_frame.lstrip("/")
        todo, seen = deque([(start, np.eye(4))]), {start}
        while todo:  # breadth first; T maps depth-frame coordinates into the frame reached
            frame, T = todo.popleft()
            if frame == goal:
                return RigidTransform(T[:3, :3], T[:3, 3])
            for nxt, step in edges.get(frame, ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append((nxt, step @ T))
        return None

    def _times(self, conn: Connection) -> list[float]:
        times = [_capture_time_s(raw, t_ns) for t_ns, raw in self._messages(conn)]
        if not times:
            raise self._error(f"the {conn.topic} stream has no frames")
        return times

    # -- reading ---------------------------------------------------------------------------

    def _items(self, conn: Connection) -> Iterator[tuple[float, bytes]]:
        """(capture time since the first colour frame s, serialised message), with a reader of its own."""
        reader = self._open()
        try:
            try:
                for _, t_ns, raw in reader.messages(
                    connections=[c for c in reader.connections if c.topic == conn.topic]
                ):
                    yield _capture_time_s(raw, t_ns) - self._t0, raw
            except ReaderError as err:
                raise self._error(f"corrupt data while reading {conn.topic} ({err})") from None
        finally:
            reader.close()

    def _color_items(self) -> Iterator[tuple[float, bytes]]:
        return self._items(self._color)

    def _depth_items(self) -> Iterator[tuple[float, bytes]]:
        return self._items(self._depth)

    def _check_size(self, image: np.ndarray, intr: Intrinsics, topic: str) -> None:
        if image.shape[:2] != (intr.height, intr.width):
            raise self._error(
                f"{topic}: a {image.shape[1]}x{image.shape[0]} frame, but its camera_info declares "
                f"{intr.width}x{intr.height}"
            )

    def _decode_color(self, item: bytes) -> np.ndarray:
        msg = self._deserialize(item, self._color)
        topic = self._color.topic
        if self._color.msgtype == COMPRESSED:
            bgr = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
            if bgr is None:
                raise self._error(f"{topic}: a compressed frame ({msg.format!r}) that OpenCV cannot decode")
            self._check_size(bgr, self.color_intrinsics, topic)
            return read_only(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
        encoding = str(msg.encoding).lower()
        if encoding not in COLOR_ENCODINGS:
            raise self._error(
                f"{topic}: colour encoding {msg.encoding!r} is not supported ({sorted(COLOR_ENCODINGS)})"
            )
        h, w = int(msg.height), int(msg.width)
        channels = _CHANNELS.get(encoding, 2)
        rows = np.asarray(msg.data, dtype=np.uint8)
        if rows.size < msg.step * h:
            raise self._error(f"{topic}: frame data is {rows.size} bytes, expected {msg.step * h}")
        pixels = rows[: msg.step * h].reshape(h, msg.step)[:, : w * channels].reshape(h, w, channels)
        self._check_size(pixels, self.color_intrinsics, topic)
        code = COLOR_ENCODINGS[encoding]
        return read_only(
            np.ascontiguousarray(pixels) if code is None else cv2.cvtColor(np.ascontiguousarray(pixels), code)
        )

    def _decode_depth(self, item: bytes) -> np.ndarray:
        msg = self._deserialize(item, self._depth)
        topic = self._depth.topic
        if self._depth.msgtype == COMPRESSED:
            data = np.asarray(msg.data, dtype=np.uint8)
            fmt = str(msg.format)
            if "compressedDepth" in fmt:
                if "16UC1" not in fmt.upper() or "png" not in fmt.lower():
                    raise self._error(f"{topic}: compressed depth {fmt!r} is not supported (only 16UC1 PNG)")
                data = data[_COMPRESSED_DEPTH_HEADER:]
            codes = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
            if codes is None or codes.dtype != np.uint16 or codes.ndim != 2:
                raise self._error(f"{topic}: a compressed depth frame ({fmt!r}) that is not a 16-bit PNG")
            self._check_size(codes, self.depth_intrinsics, topic)
            return read_only(codes)
        encoding = str(msg.encoding).upper()
        h, w = int(msg.height), int(msg.width)
        rows = np.asarray(msg.data, dtype=np.uint8)
        if encoding in ("16UC1", "MONO16", "Z16"):
            size, dtype = 2, (">u2" if msg.is_bigendian else "<u2")
        elif encoding == "32FC1":
            size, dtype = 4, (">f4" if msg.is_bigendian else "<f4")
        else:
            raise self._error(
                f"{topic}: depth encoding {msg.encoding!r} is not supported (16UC1, mono16 or 32FC1)"
            )
        if rows.size < msg.step * h:
            raise self._error(f"{topic}: frame data is {rows.size} bytes, expected {msg.step * h}")
        values = np.ascontiguousarray(rows[: msg.step * h].reshape(h, msg.step)[:, : w * size]).view(dtype)
        self._check_size(values, self.depth_intrinsics, topic)
        if size == 4:  # metres → codes of depth_units_m; NaN / inf / ≤ 0 are "no depth"
            finite = np.isfinite(values) & (values > 0)
            codes = np.where(finite, np.rint(np.where(finite, values, 0) / self.depth_units_m), 0)
            return read_only(np.clip(codes, 0, np.iinfo(np.uint16).max).astype(np.uint16))
        return read_only(values.astype(np.uint16, copy=False))

    def close(self) -> None:
        """Each iteration's reader closes with it; nothing else stays open."""
