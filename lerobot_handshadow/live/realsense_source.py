"""RealSense capture in a background thread, keeping only the newest colour + depth frame.

``pyrealsense2`` (the SDK's Python bindings; ``pip install pyrealsense2``, needs the system
``libusb-1.0-0``) opens a live camera by serial, or plays a ``.bag`` back at real-time pace. The
thread copies each frameset into a one-slot mailbox: a frame not yet taken when the next arrives is
dropped (counted), never queued, so the consumer always works on the newest frame.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lerobot_handshadow.types import Intrinsics, RigidTransform

logger = logging.getLogger(__name__)

WAIT_MS = 200
"""Longest wait for one frameset inside the capture thread (then it checks for stop)."""


@dataclass
class CapturedFrame:
    color_rgb: np.ndarray
    """(H, W, 3) uint8 RGB."""
    depth_raw: np.ndarray
    """(Hd, Wd) uint16 raw depth codes in the depth camera's grid."""
    t_frame_s: float
    """The SDK's colour timestamp, seconds (its clock: the recorded frame time in playback, the
    device's clock live)."""
    t_arrival_s: float
    """``time.perf_counter()`` when the frameset reached this process."""


@dataclass(frozen=True)
class StreamGeometry:
    """What the depth alignment needs, as the SDK reports it."""

    color: Intrinsics
    depth: Intrinsics
    depth_to_color: RigidTransform
    depth_units_m: float


def _intrinsics(profile: object) -> Intrinsics:
    intr = profile.as_video_stream_profile().get_intrinsics()
    model = str(intr.model).split(".")[-1]
    return Intrinsics(
        intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy, model, tuple(intr.coeffs)
    )


def _import_rs():  # the SDK module
    try:
        import pyrealsense2 as rs
    except ImportError as err:
        raise ImportError(
            "live shadowing needs the RealSense SDK's Python bindings: pip install pyrealsense2 "
            f"(and apt-get install libusb-1.0-0); import failed: {err}"
        ) from err
    return rs


class RealSenseSource:
    """A started SDK pipeline and its capture thread; :meth:`take` returns the newest unseen frame."""

    def __init__(self, bag: str | None, serial: str | None, width: int, height: int, fps: int,
                 loop: bool = False) -> None:
        rs = _import_rs()
        self._rs = rs
        config = rs.config()
        if bag is not None:
            if not Path(bag).is_file():
                raise FileNotFoundError(f"--teleop.bag={bag} does not exist")
            config.enable_device_from_file(str(bag), repeat_playback=loop)
            self.name = Path(bag).name
        else:
            if serial:
                config.enable_device(serial)
            config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
            config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
            self.name = f"RealSense {serial or '(first found)'}"
        self._pipeline = rs.pipeline()
        try:
            profile = self._pipeline.start(config)
        except RuntimeError as err:
            where = f"play {bag}" if bag else f"open the RealSense {serial or '(none connected?)'}"
            raise ConnectionError(f"the RealSense SDK could not {where}: {err}") from err
        device = profile.get_device()
        self._playback = device.as_playback() if bag is not None else None
        if self._playback is not None:
            self._playback.set_real_time(True)
            self._playback.pause()  # until the consumer is ready (:meth:`resume`): no frame lost to start-up
        color = profile.get_stream(rs.stream.color)
        depth = profile.get_stream(rs.stream.depth)
        ext = depth.get_extrinsics_to(color)
        self.geometry = StreamGeometry(
            color=_intrinsics(color), depth=_intrinsics(depth),
            # rs2_extrinsics.rotation is column-major
            depth_to_color=RigidTransform(np.asarray(ext.rotation, dtype=np.float64).reshape(3, 3).T,
                                          np.asarray(ext.translation, dtype=np.float64)),
            depth_units_m=float(device.first_depth_sensor().get_depth_scale()),
        )
        self._bgr = str(color.format()).endswith("bgr8")
        if not (self._bgr or str(color.format()).endswith("rgb8")):
            self._pipeline.stop()
            raise ValueError(f"{self.name}: colour stream format {color.format()} is not rgb8 or bgr8")
        self.dropped = 0
        self.captured = 0
        self._slot: CapturedFrame | None = None
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="handshadow-capture", daemon=True)
        self._thread.start()
        logger.info("%s: colour %dx%d, depth %dx%d, depth units %g m", self.name, self.geometry.color.width,
                    self.geometry.color.height, self.geometry.depth.width, self.geometry.depth.height,
                    self.geometry.depth_units_m)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                ok, frames = self._pipeline.try_wait_for_frames(WAIT_MS)
            except RuntimeError:  # the pipeline was stopped under us
                return
            if not ok:
                continue
            color, depth = frames.get_color_frame(), frames.get_depth_frame()
            if not color or not depth:
                continue
            t_arrival_s = time.perf_counter()
            rgb = np.asanyarray(color.get_data())
            frame = CapturedFrame(
                color_rgb=np.ascontiguousarray(rgb[..., ::-1]) if self._bgr else rgb.copy(),
                depth_raw=np.asanyarray(depth.get_data()).copy(),
                t_frame_s=color.get_timestamp() / 1e3, t_arrival_s=t_arrival_s,
            )
            with self._cond:
                if self._slot is not None:
                    self.dropped += 1
                self._slot = frame
                self.captured += 1
                self._cond.notify_all()

    def resume(self) -> None:
        """Start a paused playback (no effect on a live camera)."""
        if self._playback is not None:
            self._playback.resume()

    def take(self, timeout_s: float) -> CapturedFrame | None:
        """The newest frame not taken yet, waiting at most ``timeout_s``; None if none came."""
        with self._cond:
            if self._slot is None:
                self._cond.wait(timeout_s)
            frame, self._slot = self._slot, None
        return frame

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(RuntimeError):  # already stopped
            self._pipeline.stop()
