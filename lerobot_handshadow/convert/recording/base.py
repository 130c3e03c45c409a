"""The reader interface every recording format implements (RealSense ``.bag``, ROS 2 bags, frame folders).

A :class:`Recording` is opened with its metadata (intrinsics, extrinsics, depth units, rates,
frame counts) and reads frames lazily: a reader gives its colour and depth frames as
``(capture time s, undecoded item)`` in capture order and decodes an item on request; the
constant-rate timeline, depth/colour pairing and alignment are shared here, so every format
behaves the same downstream (``observe``, ``pipeline``, the writer process).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Iterator
from functools import cached_property
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np

from lerobot_handshadow.camera.lens import SUPPORTED_DISTORTION_MODELS
from lerobot_handshadow.convert.depth.align import AlignConfig, DepthAligner
from lerobot_handshadow.convert.recording.timeline import ConstantRateTimeline, TimelineReport
from lerobot_handshadow.types import Intrinsics, RGBDFrame, RigidTransform


class RecordingError(ValueError):
    """A recording that cannot be read; the message names the file and what is wrong."""


class Recording(abc.ABC):
    """An opened colour + depth recording (context manager).

    Attributes every reader sets on opening: ``path``, ``color_intrinsics``, ``depth_intrinsics``,
    ``depth_to_color`` (depth optical frame → colour optical frame, m), ``depth_units_m`` (metres
    per raw depth code), ``color_fps``/``depth_fps`` (declared, Hz), ``n_color_frames``,
    ``n_depth_frames``, ``duration_s`` (first to last colour frame), ``measured_color_fps``
    (from the frame times; None with one frame), ``color_encoding``; ``last_report`` is the
    :class:`TimelineReport` of the last completed :meth:`iter_frames`.
    """

    path: Path
    color_intrinsics: Intrinsics
    depth_intrinsics: Intrinsics
    depth_to_color: RigidTransform
    depth_units_m: float
    color_fps: float
    depth_fps: float
    n_color_frames: int
    n_depth_frames: int
    duration_s: float
    measured_color_fps: float | None
    color_encoding: str
    align_config: AlignConfig
    last_report: TimelineReport | None = None

    def _error(self, problem: str) -> RecordingError:
        return RecordingError(f"{self.path}: {problem}")

    def _camera_info_intrinsics(
        self, where: str, width: int, height: int, K: Any, model: str, model_name: str, D: list[float]
    ) -> Intrinsics:
        """Intrinsics from a ``CameraInfo`` (``K`` row-major 3×3, ``model`` normalised from the message's
        ``model_name``, coefficients ``D``), checked: positive sizes and focal lengths, a supported
        model with at most 5 coefficients. ``where`` names the message in the errors."""
        K = np.asarray(K, dtype=np.float64)
        intr = Intrinsics(
            int(width), int(height), float(K[0]), float(K[4]), float(K[2]), float(K[5]), model,
            (*D[:5], *([0.0] * max(0, 5 - len(D)))),
        )
        if not (intr.width > 0 and intr.height > 0 and intr.fx > 0 and intr.fy > 0):
            raise self._error(
                f"invalid intrinsics in {where}: {intr.width}x{intr.height}, fx={intr.fx}, fy={intr.fy} "
                "(expected positive sizes and focal lengths)"
            )
        if (intr.has_distortion and model not in SUPPORTED_DISTORTION_MODELS) or any(D[5:]):
            raise self._error(
                f"{where}: distortion model {model_name!r} with coefficients {D} is not supported; "
                f"expected one of {SUPPORTED_DISTORTION_MODELS} with 5 coefficients"
            )
        return intr

    # -- what a format implements ---------------------------------------------------------

    @abc.abstractmethod
    def _color_items(self) -> Iterator[tuple[float, Any]]:
        """(capture time s, undecoded colour frame) in capture order, on the depth stream's clock."""

    @abc.abstractmethod
    def _depth_items(self) -> Iterator[tuple[float, Any]]:
        """(capture time s, undecoded depth frame) in capture order."""

    @abc.abstractmethod
    def _decode_color(self, item: Any) -> np.ndarray:
        """An item of :meth:`_color_items` → (H, W, 3) uint8 RGB, read-only."""

    @abc.abstractmethod
    def _decode_depth(self, item: Any) -> np.ndarray:
        """An item of :meth:`_depth_items` → (H, W) uint16 raw codes (0 = no depth), read-only."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the files (idempotent)."""

    # -- shared ----------------------------------------------------------------------------

    @cached_property
    def aligner(self) -> DepthAligner:
        """Depth → colour aligner of this recording (e.g. for ROI alignment of ``depth_raw``)."""
        return DepthAligner(
            self.depth_intrinsics,
            self.color_intrinsics,
            self.depth_to_color,
            self.depth_units_m,
            self.align_config,
        )

    def iter_frames(
        self, fps: float | None = None, with_depth: bool = True, align: bool = True
    ) -> Iterator[RGBDFrame]:
        """Frames on the constant-rate timeline ``t_s = k / fps`` (default: the colour stream's rate).

        Each frame has its colour image and, with ``with_depth``, the depth frame nearest in time:
        raw in ``depth_raw``, and aligned to the colour image in ``depth_m`` when ``align``. The
        images are read-only and stay valid after the recording is closed.
        """
        timeline = ConstantRateTimeline(fps or self.color_fps)
        depth_frames = self._depth_items() if with_depth else None
        for paired in timeline.pair(self._color_items(), depth_frames):
            depth_raw = self._decode_depth(paired.depth) if paired.depth is not None else None
            yield RGBDFrame(
                index=paired.index,
                t_s=paired.t_s,
                color_rgb=self._decode_color(paired.color),
                depth_m=self.aligner.align(depth_raw) if depth_raw is not None and align else None,
                t_color_s=paired.t_color_s,
                t_depth_s=paired.t_depth_s,
                depth_raw=depth_raw,
            )
        self.last_report = timeline.report

    def timeline(self, fps: float | None = None) -> TimelineReport:
        """The :class:`TimelineReport` of iterating at ``fps``, without decoding any image."""
        timeline = ConstantRateTimeline(fps or self.color_fps)
        for _ in timeline.pair(self._color_items(), self._depth_items()):
            pass
        return timeline.report

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def __repr__(self) -> str:
        c, d = self.color_intrinsics, self.depth_intrinsics
        return (
            f"{type(self).__name__}({str(self.path)!r}, colour {c.width}x{c.height} {self.color_encoding} "
            f"@ {self.color_fps:g} Hz × {self.n_color_frames}, depth {d.width}x{d.height} "
            f"@ {self.depth_fps:g} Hz × {self.n_depth_frames}, {self.duration_s:.2f} s)"
        )


def read_only(image: np.ndarray) -> np.ndarray:
    """``image``, marked read-only: frames are views of the recording or look like them."""
    image.flags.writeable = False
    return image


def rotation_from_quaternion(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalised; ValueError for a zero one."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if n == 0:
        raise ValueError("zero quaternion")
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
