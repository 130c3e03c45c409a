"""Read RealSense SDK ``.bag`` recordings (ROS1, as the RealSense Viewer / SDK write them) with rosbags.

No pyrealsense2. Streams are found from the topics (``/device_D/sensor_S/<Type>_<i>/...``) and
their ``realsense_msgs/StreamInfo``: the colour stream is the ``Color`` one (rgb8, bgr8, rgba8,
bgra8, yuyv or uyvy), the depth stream the ``Depth`` one (z16, stored as ``mono16``); sensor
numbers are never assumed. A message whose connection has the md5sum of the SDK's definition of
its type is decoded by :mod:`~lerobot_handshadow.convert.recording.ros1_messages`; any other with the
definition the bag carries, by rosbags (parsed once per distinct definition, and only if needed).

* Intrinsics (fx, fy, cx, cy, distortion model and coefficients): ``<stream>/info/camera_info``.
* Depth units: the depth sensor's ``option/Depth Units/value`` (fallback 0.001 m, logged).
* Extrinsics: ``<stream>/tf/<ref>`` maps the reference stream's optical frame to the stream's
  (librealsense's convention); depth → colour = T(ref→colour) · T(ref→depth)⁻¹. A stream
  without a tf topic is taken to be the reference itself (identity, logged): recordings made
  by the SDK always have both, so this only affects bags written by other tools.
* Capture times: the image header stamps (the camera's clock, what the SDK pairs frames by)
  when both streams report the same ``timestamp_domain`` metadata, else the bag record times
  (logged). Times are seconds since the first colour frame.

Everything is lazy: opening reads the bag index and the few metadata messages; frames are read
and decoded one at a time while iterating, so a 10-minute 30 fps recording is never in memory.
Messages are read by the bag index (:mod:`~lerobot_handshadow.convert.recording.bag_chunks`): a stream's
frames are read without reading the other stream's, and an image needing no conversion is a
read-only view of the recording's bytes (no copy; only the pixels used are ever read).
"""

from __future__ import annotations

import logging
import math
import re
import struct
from collections.abc import Buffer, Callable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from rosbags.interfaces import Connection
from rosbags.rosbag1 import Reader, ReaderError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from lerobot_handshadow.convert.depth.align import AlignConfig
from lerobot_handshadow.convert.recording.bag_chunks import (
    BagMessage,
    IndexedMessageReader,
    MessageReaderConfig,
    RecordingChangedError,
)
from lerobot_handshadow.convert.recording.base import (
    Recording,
    RecordingError,
    read_only,
    rotation_from_quaternion,
)
from lerobot_handshadow.convert.recording.ros1_messages import layout_for
from lerobot_handshadow.convert.recording.timeline import measured_fps
from lerobot_handshadow.types import Intrinsics, RigidTransform

logger = logging.getLogger(__name__)

COLOR_ENCODINGS = {
    "rgb8": "rgb8",
    "bgr8": "bgr8",
    "rgba8": "rgba8",
    "bgra8": "bgra8",
    "yuyv": "yuyv",
    "yuv422_yuy2": "yuyv",
    "uyvy": "uyvy",
    "yuv422": "uyvy",  # the SDK writes UYVY as ROS's "yuv422"
}
"""Colour encodings read (lower case) → decoder."""
DEPTH_ENCODINGS = ("mono16", "z16", "16uc1")
DISTORTION_ALIASES = {"equidistant": "kannala_brandt4"}
_STREAM_TOPIC = re.compile(r"^(/device_\d+/sensor_\d+)/([A-Za-z]+)_(\d+)/(image/data|info)$")
_IMAGE_TYPE = "sensor_msgs/msg/Image"
_ROSBAG_MAGIC = b"#ROSBAG V2.0\n"
_TIMESTAMP_DOMAIN_KEY = "timestamp_domain"


@dataclass(frozen=True)
class BagReaderConfig:
    """How recordings are interpreted."""

    default_depth_units_m: float = 0.001
    """Depth units used when the bag has no ``Depth Units`` option (the D400 default)."""
    align: AlignConfig = field(default_factory=AlignConfig)
    messages: MessageReaderConfig = field(default_factory=MessageReaderConfig)


@dataclass(frozen=True)
class StreamTopics:
    """One image stream of a recording: the topics under ``prefix`` = ``/device_D/sensor_S/<Kind>_<i>``."""

    prefix: str
    sensor: str
    kind: str
    data: Connection | None
    info: Connection | None


def _normalise_model(name: str) -> str:
    model = name.strip().lower().replace(" ", "_") or "none"
    return DISTORTION_ALIASES.get(model, model)


def open_recording(path: str | Path, config: BagReaderConfig | None = None) -> RealSenseRecording:
    """Open a RealSense SDK ``.bag`` (colour + depth); raises :class:`RecordingError` on bad input.
    (:func:`~lerobot_handshadow.convert.recording.sources.open_recording` opens any format.)"""
    return RealSenseRecording(Path(path), config or BagReaderConfig())


class RealSenseRecording(Recording):
    """An opened RealSense ``.bag`` (context manager). Metadata is read on opening, frames lazily.

    The attributes of :class:`~lerobot_handshadow.convert.recording.base.Recording`, and
    ``file_version`` (None if absent); ``measured_color_fps`` is from the bag record times.
    """

    def __init__(self, path: Path, config: BagReaderConfig) -> None:
        self.path = path
        self.config = config
        self.align_config = config.align
        if path.is_dir():
            raise RecordingError(f"{path}: is a directory, expected a RealSense .bag file (ROS1)")
        if not path.is_file():
            raise RecordingError(f"{path}: no such file (expected a RealSense .bag recording)")
        self._reader = self._open_reader()
        self._payloads = IndexedMessageReader(self._reader, config.messages)
        try:
            self._read_metadata()
        except BaseException:
            self._reader.close()
            raise

    # -- opening ---------------------------------------------------------------------------

    def _open_reader(self) -> Reader:
        with self.path.open("rb") as f:
            magic = f.read(len(_ROSBAG_MAGIC))
        if not magic:
            raise self._error("the file is empty")
        if magic != _ROSBAG_MAGIC:
            raise self._error(
                f"not a ROS1 bag (RealSense recordings start with {_ROSBAG_MAGIC!r}, this with {magic!r})"
            )
        reader = Reader(self.path)
        try:
            reader.open()
        except ReaderError as err:
            text = str(err)
            if "not indexed" in text:
                problem = "the bag has no index: the recording was not closed properly (re-record it)"
            else:
                problem = f"truncated or corrupt bag ({text}); copy or record it again"
            raise self._error(problem) from None
        except (OSError, EOFError, struct.error, KeyError, ValueError) as err:
            raise self._error(
                f"truncated or corrupt bag ({type(err).__name__}: {err}); copy or record it again"
            ) from None
        return reader

    def _read_metadata(self) -> None:
        reader = self._reader
        self._decoders: dict[int, Callable[[Buffer], Any]] = {}
        self._typestores: dict[tuple[str, str], Typestore] = {}
        self._by_topic = {conn.topic: conn for conn in reader.connections}
        self._encodings: dict[str, str] = {}
        version = self._first_message("/file_version")
        self.file_version: int | None = None if version is None else int(version.data)
        if self.file_version is None:
            logger.warning(
                "%s: no /file_version topic; reading it as a RealSense SDK recording anyway", self.path
            )
        elif self.file_version < 2:
            raise self._error(
                f"RealSense file format version {self.file_version} is not supported (need ≥ 2)"
            )
        streams = self._find_streams()
        self._color = self._pick_stream(streams, "Color", COLOR_ENCODINGS, "colour")
        self._depth = self._pick_stream(streams, "Depth", DEPTH_ENCODINGS, "depth")
        self.color_encoding = COLOR_ENCODINGS[self._encoding(self._color)]
        self.color_intrinsics = self._intrinsics(self._color)
        self.depth_intrinsics = self._intrinsics(self._depth)
        self.color_fps = self._fps(self._color)
        self.depth_fps = self._fps(self._depth)
        self.n_color_frames = self._count_frames(self._color, "colour")
        self.n_depth_frames = self._count_frames(self._depth, "depth")
        color_times = reader.indexes[self._color.data.id]
        self.duration_s = (color_times[-1].time - color_times[0].time) * 1e-9
        self.depth_to_color = self._extrinsics()
        self.depth_units_m = self._depth_units()
        self._use_header_stamps = self._clock_is_shared()
        for stream in (self._color, self._depth):  # an unreadable image definition fails the opening
            assert stream.data is not None
            self._decoder(stream.data)

    def _decoder(self, conn: Connection) -> Callable[[Buffer], Any]:
        """Payload → message of ``conn``: the SDK layout of its type when the md5sum is that
        layout's, else rosbags with the bag's definition (cached per connection)."""
        decode = self._decoders.get(conn.id)
        if decode is None:
            layout = layout_for(conn.msgtype, conn.digest)
            decode = layout.decode if layout is not None else self._rosbags_decoder(conn)
            self._decoders[conn.id] = decode
        return decode

    def _rosbags_decoder(self, conn: Connection) -> Callable[[Buffer], Any]:
        """rosbags' deserialiser of ``conn``'s definition, parsed, registered and compiled once per
        distinct (type, definition), each in its own type store (two definitions of a type cannot
        clash); compiling finds the sub-types a definition names but does not define."""
        key = (conn.msgtype, conn.msgdef.data)
        typestore = self._typestores.get(key)
        if typestore is None:
            typestore = get_typestore(Stores.EMPTY)
            try:
                typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
                typestore.get_msgdef(conn.msgtype)
            except Exception as err:  # rosbags raises several parser error types (KeyError: a sub-type)
                raise self._error(
                    f"unreadable message definition for {conn.topic} ({conn.msgtype}): {err}"
                ) from None
            self._typestores[key] = typestore
        msgtype = conn.msgtype
        return lambda payload: typestore.deserialize_ros1(memoryview(payload), msgtype)

    def _deserialize(self, message: BagMessage, kind: str = "message") -> Any:
        """The decoded ``message``; bytes its type cannot have raise "corrupt <kind> in <topic>"."""
        decode = self._decoder(message.conn)
        try:
            return decode(message.payload)
        except Exception as err:  # the decoders (ours and rosbags') raise several error types on bad bytes
            raise self._error(f"corrupt {kind} in {message.conn.topic}: {err}") from None

    def _first_message(self, topic: str) -> Any:
        conn = self._by_topic.get(topic)
        if conn is None:
            return None
        for message in self._messages(conn):
            return self._deserialize(message)
        return None

    def _find_streams(self) -> dict[str, StreamTopics]:
        found: dict[str, dict[str, Any]] = {}
        for topic, conn in self._by_topic.items():
            match = _STREAM_TOPIC.match(topic)
            if match is None:
                continue
            sensor, kind, index, leaf = match.groups()
            entry = found.setdefault(f"{sensor}/{kind}_{index}", {"sensor": sensor, "kind": kind})
            if leaf == "info" and conn.msgtype.endswith("StreamInfo"):
                entry["info"] = conn
            elif leaf == "image/data" and conn.msgtype == _IMAGE_TYPE:
                entry["data"] = conn
        return {
            prefix: StreamTopics(prefix, e["sensor"], e["kind"], e.get("data"), e.get("info"))
            for prefix, e in sorted(found.items())
        }

    def _encoding(self, stream: StreamTopics) -> str:
        """Lower-case encoding from the stream info (else the first frame); cached."""
        if stream.prefix not in self._encodings:
            self._encodings[stream.prefix] = self._read_encoding(stream)
        return self._encodings[stream.prefix]

    def _read_encoding(self, stream: StreamTopics) -> str:
        if stream.info is not None:
            info = self._first_message(stream.info.topic)
            if info is not None:
                return str(info.encoding).lower()
        if stream.data is not None:
            image = self._first_message(stream.data.topic)
            if image is not None:
                return str(image.encoding).lower()
        return "unknown"

    def _pick_stream(
        self, streams: dict[str, StreamTopics], kind: str, encodings: Any, role: str
    ) -> StreamTopics:
        candidates = [s for s in streams.values() if s.kind == kind and self._encoding(s) in encodings]
        if not candidates:
            found = ", ".join(f"{p} ({self._encoding(s)})" for p, s in streams.items()) or "none"
            raise self._error(
                f"no {role} stream: expected a /device_N/sensor_M/{kind}_K stream with encoding in "
                f"{sorted(set(encodings))}; image streams found: {found}"
            )
        if len(candidates) > 1:
            logger.info("%s: several %s streams, using %s", self.path, role, candidates[0].prefix)
        return candidates[0]

    def _count_frames(self, stream: StreamTopics, role: str) -> int:
        count = 0 if stream.data is None else len(self._reader.indexes[stream.data.id])
        if count == 0:
            raise self._error(
                f"the {role} stream {stream.prefix} has no frames ({stream.prefix}/image/data is empty)"
            )
        return count

    def _intrinsics(self, stream: StreamTopics) -> Intrinsics:
        topic = f"{stream.prefix}/info/camera_info"
        info = self._first_message(topic)
        if info is None:
            raise self._error(
                f"no intrinsics for {stream.prefix}: topic {topic} (sensor_msgs/CameraInfo) is missing"
            )
        model = _normalise_model(str(info.distortion_model))
        D = [float(c) for c in np.asarray(info.D, dtype=np.float64)]
        return self._camera_info_intrinsics(
            topic, info.width, info.height, info.K, model, info.distortion_model, D
        )

    def _fps(self, stream: StreamTopics) -> float:
        if stream.info is not None:
            info = self._first_message(stream.info.topic)
            if info is not None and info.fps > 0:
                return float(info.fps)
        times = [e.time for e in self._reader.indexes[stream.data.id]] if stream.data is not None else []
        if len(times) < 2:
            raise self._error(
                f"{stream.prefix} has no stream info and too few frames to measure its frame rate"
            )
        fps = 1e9 / float(np.median(np.diff(times)))
        logger.warning(
            "%s: %s has no stream info; frame rate measured as %.2f Hz", self.path, stream.prefix, fps
        )
        return fps

    def _stream_transform(self, stream: StreamTopics) -> tuple[str | None, RigidTransform]:
        """(reference id, reference → stream transform) from ``<stream>/tf/<ref>``."""
        for topic in sorted(self._by_topic):
            if topic.startswith(f"{stream.prefix}/tf/"):
                tf = self._first_message(topic)
                if tf is None:
                    continue
                q, t = tf.rotation, tf.translation
                values = (q.x, q.y, q.z, q.w, t.x, t.y, t.z)
                if not all(math.isfinite(v) for v in values):
                    raise self._error(
                        f"{topic} holds a non-finite extrinsic transform (rotation {values[:4]}, translation "
                        f"{values[4:]}); the recording's calibration is broken, record it again"
                    )
                try:
                    R = rotation_from_quaternion(q.x, q.y, q.z, q.w)
                except ValueError:
                    raise self._error(f"{topic} holds a zero quaternion, not a rotation") from None
                return topic.rsplit("/", 1)[1], RigidTransform(R, np.array([t.x, t.y, t.z], dtype=np.float64))
        return None, RigidTransform.identity()

    def _extrinsics(self) -> RigidTransform:
        ref_c, ref_to_color = self._stream_transform(self._color)
        ref_d, ref_to_depth = self._stream_transform(self._depth)
        for ref, stream in ((ref_c, self._color), (ref_d, self._depth)):
            if ref is None:
                logger.warning(
                    "%s: no extrinsics topic %s/tf/<ref>; taking %s as the reference frame (identity)",
                    self.path,
                    stream.prefix,
                    stream.kind,
                )
        if ref_c is not None and ref_d is not None and ref_c != ref_d:
            raise self._error(
                f"colour and depth extrinsics refer to different references ({self._color.prefix}/tf/{ref_c} "
                f"vs {self._depth.prefix}/tf/{ref_d}); cannot relate the two streams"
            )
        depth_to_ref = ref_to_depth.inverse()
        return RigidTransform(
            ref_to_color.R @ depth_to_ref.R, ref_to_color.R @ depth_to_ref.t_m + ref_to_color.t_m
        )

    def _depth_units(self) -> float:
        topic = f"{self._depth.sensor}/option/Depth Units/value"
        msg = self._first_message(topic)
        if msg is None:
            units = self.config.default_depth_units_m
            logger.warning("%s: no %s option; assuming depth units of %g m", self.path, topic, units)
            return units
        units = float(msg.data)
        if not (math.isfinite(units) and units > 0):
            raise self._error(f"{topic} = {units!r}: depth units must be a positive number of metres")
        return units

    def _timestamp_domain(self, stream: StreamTopics) -> str | None:
        conn = self._by_topic.get(f"{stream.prefix}/image/metadata")
        if conn is None:
            return None
        for message in self._messages(conn):
            msg = self._deserialize(message)
            if msg.key == _TIMESTAMP_DOMAIN_KEY:
                return str(msg.value)
        return None

    def _clock_is_shared(self) -> bool:
        color_domain, depth_domain = self._timestamp_domain(self._color), self._timestamp_domain(self._depth)
        if color_domain != depth_domain:
            logger.warning(
                "%s: colour timestamps are %r but depth timestamps %r; pairing by bag record time instead",
                self.path,
                color_domain,
                depth_domain,
            )
            return False
        return True

    # -- reading ---------------------------------------------------------------------------

    def _messages(self, conn: Connection) -> Iterator[BagMessage]:
        try:
            yield from self._payloads.messages(conn)
        except RecordingChangedError:
            raise self._error(
                "the file changed while it was being read (truncated, or opened for writing by another "
                "process); convert it once nothing writes to it any more, or convert a copy"
            ) from None
        except ReaderError as err:
            raise self._corrupt(conn, err) from None

    def _corrupt(self, conn: Connection, err: ReaderError) -> RecordingError:
        return self._error(f"corrupt data while reading {conn.topic} ({err}); copy or record it again")

    def _frames(self, stream: StreamTopics) -> Iterator[tuple[float, BagMessage]]:
        """(capture time in s, undecoded Image message) of every frame of ``stream``."""
        assert stream.data is not None
        for message in self._messages(stream.data):
            if self._use_header_stamps:
                try:  # sensor_msgs/Image starts with its Header: uint32 seq, uint32 sec, uint32 nsec
                    _, sec, nsec = struct.unpack_from("<III", message.payload, 0)
                except struct.error:
                    raise self._error(
                        f"corrupt image message in {stream.data.topic} at {message.t_ns} ns"
                    ) from None
                yield sec + nsec * 1e-9, message
            else:
                yield message.t_ns * 1e-9, message

    def _image(self, message: BagMessage, stream: StreamTopics, intr: Intrinsics) -> tuple[Any, np.ndarray]:
        """Deserialise an Image and return it with its (height, step) byte rows, a read-only view of
        the message buffer."""
        assert stream.data is not None
        msg = self._deserialize(message, "image message")
        if (msg.width, msg.height) != (intr.width, intr.height):
            raise self._error(
                f"{stream.data.topic}: a {msg.width}x{msg.height} frame, but camera_info declares "
                f"{intr.width}x{intr.height}"
            )
        data = np.asarray(msg.data, dtype=np.uint8)
        if data.size < msg.step * msg.height:
            raise self._error(
                f"{stream.data.topic}: frame data is {data.size} bytes, expected {msg.step * msg.height}"
            )
        return msg, data[: msg.step * msg.height].reshape(msg.height, msg.step)

    def _decode_color(self, message: BagMessage) -> np.ndarray:
        """Undecoded colour Image message → (H, W, 3) uint8 RGB, read-only (a view of the recording
        where no conversion is needed, so that all frames behave alike)."""
        intr = self.color_intrinsics
        msg, rows = self._image(message, self._color, intr)
        encoding = COLOR_ENCODINGS.get(str(msg.encoding).lower())
        w, h = intr.width, intr.height
        if encoding in ("rgb8", "bgr8", "rgba8", "bgra8"):
            channels = 4 if encoding.endswith("a8") else 3
            pixels = rows[:, : w * channels].reshape(h, w, channels)
            # rgb8 without row padding is the message buffer itself; other layouts are converted.
            return read_only(
                np.ascontiguousarray(pixels[..., 2::-1] if encoding.startswith("bgr") else pixels[..., :3])
            )
        if encoding in ("yuyv", "uyvy"):
            code = cv2.COLOR_YUV2RGB_YUYV if encoding == "yuyv" else cv2.COLOR_YUV2RGB_UYVY
            return read_only(cv2.cvtColor(np.ascontiguousarray(rows[:, : 2 * w].reshape(h, w, 2)), code))
        raise self._error(f"{self._color.prefix}: colour frame encoding {msg.encoding!r} is not supported")

    def _decode_depth(self, message: BagMessage) -> np.ndarray:
        """Undecoded depth Image message → (H, W) uint16 raw codes (0 = no depth), read-only."""
        intr = self.depth_intrinsics
        msg, rows = self._image(message, self._depth, intr)
        if str(msg.encoding).lower() not in DEPTH_ENCODINGS:
            raise self._error(
                f"{self._depth.prefix}: depth frame encoding {msg.encoding!r} is not z16/mono16"
            )
        dtype = ">u2" if msg.is_bigendian else "<u2"
        # The message buffer itself unless byte-swapped: numpy reads uint16 at an odd address too.
        codes = np.ascontiguousarray(rows[:, : 2 * intr.width]).view(dtype)
        return read_only(codes.astype(np.uint16, copy=False))

    @cached_property
    def measured_color_fps(self) -> float | None:
        """Colour frame rate of the bag record times (the index: nothing is decoded), Hz; None
        with fewer than two frames. Compare with ``color_fps``, what the stream declares."""
        return measured_fps([e.time * 1e-9 for e in self._reader.indexes[self._color.data.id]])

    def _color_items(self) -> Iterator[tuple[float, BagMessage]]:
        return self._frames(self._color)

    def _depth_items(self) -> Iterator[tuple[float, BagMessage]]:
        return self._frames(self._depth)

    # -- lifetime --------------------------------------------------------------------------

    def close(self) -> None:
        if self._reader.bio is not None:
            self._payloads.close()
            self._reader.close()
