"""Play ``.bag`` files back with the RealSense SDK itself (``pyrealsense2``, a test dependency).

Importing this module skips the calling test module when ``pyrealsense2`` is absent (it needs the
system ``libusb-1.0-0``; ``scripts/setup.sh`` installs both).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

rs = pytest.importorskip(
    "pyrealsense2",
    reason="pyrealsense2 (the RealSense SDK, a dev dependency) or its libusb-1.0-0 is not importable",
    exc_type=ImportError,  # also a present module whose shared library is missing
)

PLAYBACK_TIMEOUT_S = 60.0


@dataclass
class SdkStream:
    """One stream as the SDK plays it back."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    model: str
    coeffs: tuple[float, ...]
    fps: int
    format: str
    timestamps_ms: list[float] = field(default_factory=list)
    frame_numbers: list[int] = field(default_factory=list)
    domains: list[str] = field(default_factory=list)
    images: list[np.ndarray] = field(default_factory=list)


@dataclass
class SdkPlayback:
    """What the SDK reports about a recording: streams, depth scale, depth → colour extrinsics."""

    device_name: str
    depth: SdkStream
    color: SdkStream
    depth_scale_m: float
    R_depth_to_color: np.ndarray
    t_depth_to_color_m: np.ndarray


def _stream(profile: object) -> SdkStream:
    video = profile.as_video_stream_profile()
    intr = video.get_intrinsics()
    return SdkStream(
        intr.width,
        intr.height,
        intr.fx,
        intr.fy,
        intr.ppx,
        intr.ppy,
        str(intr.model).split(".")[-1],
        tuple(intr.coeffs),
        profile.fps(),
        str(profile.format()).split(".")[-1],
    )


def _play_sensor(path: Path, stream_type: object) -> SdkStream:
    """Every frame of one stream: a playback of ``path`` with only that stream's sensor started
    (not real time: the reader waits for each callback). One sensor per playback, because the
    SDK's reading thread starts with the first sensor started and drops the frames of sensors
    started after it; the end of the file flushes the started sensor's pending frames."""
    device = rs.context().load_device(str(path))
    playback = device.as_playback()
    playback.set_real_time(False)
    sensor, profile = next(
        (s, p)
        for s in device.query_sensors()
        for p in s.get_stream_profiles()
        if p.stream_type() == stream_type
    )
    stream = _stream(profile)
    done = threading.Event()

    def on_frame(frame: object) -> None:
        stream.timestamps_ms.append(frame.get_timestamp())
        stream.frame_numbers.append(frame.get_frame_number())
        stream.domains.append(str(frame.get_frame_timestamp_domain()).split(".")[-1])
        stream.images.append(np.asanyarray(frame.get_data()).copy())

    playback.set_status_changed_callback(
        lambda status: done.set() if status == rs.playback_status.stopped else None
    )
    sensor.open(profile)
    sensor.start(on_frame)
    finished = done.wait(PLAYBACK_TIMEOUT_S)
    if sensor.get_active_streams():
        sensor.stop()
    sensor.close()
    assert finished, f"the SDK did not finish playing {path} within {PLAYBACK_TIMEOUT_S} s"
    return stream


def play_back(path: Path) -> SdkPlayback:
    """Every frame of ``path`` as the SDK plays it back (sensor level, no syncer), with the
    stream profiles' intrinsics, the depth scale and the depth → colour extrinsics."""
    depth, color = _play_sensor(path, rs.stream.depth), _play_sensor(path, rs.stream.color)
    device = rs.context().load_device(str(path))
    profiles = {p.stream_type(): p for s in device.query_sensors() for p in s.get_stream_profiles()}
    extrinsics = profiles[rs.stream.depth].get_extrinsics_to(profiles[rs.stream.color])
    return SdkPlayback(
        device_name=device.get_info(rs.camera_info.name),
        depth=depth,
        color=color,
        depth_scale_m=device.first_depth_sensor().get_depth_scale(),
        # rs2_extrinsics.rotation is column-major
        R_depth_to_color=np.asarray(extrinsics.rotation, dtype=np.float64).reshape(3, 3).T,
        t_depth_to_color_m=np.asarray(extrinsics.translation, dtype=np.float64),
    )


@dataclass
class SdkAligned:
    """One frameset of the SDK's pipeline: timestamps (ms), the raw depth frame it paired with
    the colour frame, and that depth aligned to colour by ``rs.align(rs.stream.color)`` (raw codes,
    the depth camera's z)."""

    t_color_ms: float
    t_depth_ms: float
    depth_raw: np.ndarray
    aligned_raw: np.ndarray


def sdk_aligned_depth(path: Path) -> list[SdkAligned]:
    """Every colour + depth frameset the SDK's pipeline delivers from ``path``, aligned by the SDK."""
    config = rs.config()
    config.enable_device_from_file(str(path), repeat_playback=False)
    pipeline = rs.pipeline()
    profile = pipeline.start(config)
    profile.get_device().as_playback().set_real_time(False)
    align = rs.align(rs.stream.color)
    out = []
    try:
        while True:
            ok, frames = pipeline.try_wait_for_frames(2000)
            if not ok:
                break
            color, depth = frames.get_color_frame(), frames.get_depth_frame()
            if not color or not depth:
                continue
            raw = np.asanyarray(depth.get_data()).copy()
            aligned = align.process(frames).get_depth_frame()
            out.append(
                SdkAligned(
                    color.get_timestamp(),
                    depth.get_timestamp(),
                    raw,
                    np.asanyarray(aligned.get_data()).copy(),
                )
            )
    finally:
        pipeline.stop()
    return out
