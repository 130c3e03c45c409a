"""Helpers for the recording tests: small synthetic SDK-layout bags and topic-level bag surgery."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
from rosbags.rosbag1 import Reader, Writer

from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter
from lerobot_handshadow.types import Intrinsics, RigidTransform

SMALL_COLOR = Intrinsics(
    160, 120, 153.3, 153.4, 80.2, 59.6, "inverse_brown_conrady", (0.0, 0.0, 0.0, 0.0, 0.0)
)
SMALL_DEPTH = Intrinsics(128, 96, 97.6, 97.6, 64.3, 48.1, "brown_conrady", (0.0, 0.0, 0.0, 0.0, 0.0))
BASELINE = RigidTransform(np.eye(3), np.array([0.015, 0.0, 0.0]))


def color_frame(index: int, intr: Intrinsics = SMALL_COLOR) -> np.ndarray:
    """A colour image whose red channel encodes ``index`` (readable back after any encoding)."""
    rgb = np.zeros((intr.height, intr.width, 3), dtype=np.uint8)
    rgb[..., 0] = 10 + 3 * (index % 80)
    rgb[..., 1] = np.linspace(0, 255, intr.width, dtype=np.uint8)[None, :]
    rgb[..., 2] = 90
    return rgb


def frame_index(rgb: np.ndarray) -> int:
    """Inverse of :func:`color_frame` (tolerates lossy chroma)."""
    return round((float(np.median(rgb[..., 0])) - 10) / 3)


def depth_frame(index: int, intr: Intrinsics = SMALL_DEPTH) -> np.ndarray:
    """A flat wall whose distance (1.000 m + index mm, in 1 mm units) encodes ``index``."""
    return np.full((intr.height, intr.width), 1000 + index, dtype=np.uint16)


def write_recording(
    path: Path,
    color_times_s: list[float] | np.ndarray,
    depth_times_s: list[float] | np.ndarray,
    color_encoding: str = "rgb8",
    fps: float = 30,
) -> Path:
    """A small recording: colour frame i at ``color_times_s[i]``, depth frame j at ``depth_times_s[j]``."""
    with RealSenseBagWriter(
        path,
        SMALL_COLOR,
        SMALL_DEPTH,
        BASELINE,
        0.001,
        color_fps=fps,
        depth_fps=fps,
        color_encoding=color_encoding,
    ) as writer:
        events = [(t, 0, i) for i, t in enumerate(color_times_s)] + [
            (t, 1, j) for j, t in enumerate(depth_times_s)
        ]
        for t, stream, i in sorted(events):
            if stream == 0:
                writer.add_color(float(t), color_frame(i))
            else:
                writer.add_depth(float(t), depth_frame(i))
    return path


def copy_bag(src: Path, dst: Path, topic_map: Callable[[str], str | None]) -> Path:
    """Copy a bag message by message, renaming each topic by ``topic_map`` (None drops it)."""
    with Reader(src) as reader, Writer(dst) as writer:
        out = {}
        for conn in reader.connections:
            topic = topic_map(conn.topic)
            if topic is not None:
                out[conn.id] = writer.add_connection(
                    topic, conn.msgtype, msgdef=conn.msgdef.data, md5sum=conn.digest
                )
        for conn, t_ns, raw in reader.messages():
            if conn.id in out:
                writer.write(out[conn.id], t_ns, raw)
    return dst


def corrupt_record(good: Path, dst: Path, topic_suffix: str = "Color_0/image/data", index: int = 10) -> Path:
    """A copy of ``good`` whose ``index``-th message on ``topic_suffix`` has 16 bytes overwritten."""
    with Reader(good) as reader:
        conn = next(c for c in reader.connections if c.topic.endswith(topic_suffix))
        entry = reader.indexes[conn.id][index]
        offset = reader.chunks[entry.chunk_pos].datapos + entry.offset
    data = bytearray(good.read_bytes())
    data[offset : offset + 16] = b"\xff" * 16
    dst.write_bytes(bytes(data))
    return dst


def hand_video_bag(video: Path, bag: Path, n_frames: int) -> None:
    """The real hand video (resized to 640×360) as an SDK bag, with a constructed depth image: a
    surface 0.45 m in front of the camera (where a hand under a head-mounted camera would be)."""
    intr = Intrinsics(640, 360, 460.0, 460.0, 319.5, 179.5)
    depth = np.full((intr.height, intr.width), 450, dtype=np.uint16)
    capture = cv2.VideoCapture(str(video))
    with RealSenseBagWriter(bag, intr, intr, RigidTransform.identity(), 0.001) as writer:
        for k in range(n_frames):
            ok, bgr = capture.read()
            assert ok, f"could not read frame {k} of {video}"
            rgb = cv2.cvtColor(
                cv2.resize(bgr, (intr.width, intr.height), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB
            )
            writer.add_depth(k / 30.0, depth)
            writer.add_color(k / 30.0, rgb)
    capture.release()
