"""The hand detector interface: one colour image + its time → the hands in it.

Any detector (MediaPipe, a replay file, later WiLoR / HaMeR as optional extras) implements
:class:`HandDetector`: ``detect(color_rgb, t_s)`` returns one
:class:`~lerobot_handshadow.types.HandDetection` per hand found, with sub-pixel ``uv_px`` in
the given image (u right, v down, origin at the centre of the top-left pixel) and the
*anatomical* handedness for a non-mirrored image. Detectors may track across frames, so
``t_s`` must increase strictly from call to call. Subclassing the protocol gives
context-manager support (``with detector: ...`` calls :meth:`close`).
"""

from __future__ import annotations

from types import TracebackType
from typing import Protocol, Self, runtime_checkable

import numpy as np

from lerobot_handshadow.types import HandDetection


@runtime_checkable
class HandDetector(Protocol):
    """Colour frame (H, W, 3) uint8 RGB + timestamp (s) → detected hands."""

    def detect(self, color_rgb: np.ndarray, t_s: float) -> list[HandDetection]:
        """Hands in ``color_rgb``; ``t_s`` strictly increases between calls."""
        ...

    def close(self) -> None:
        """Release the detector's resources."""
        ...

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
