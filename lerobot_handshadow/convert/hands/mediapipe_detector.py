"""MediaPipe Tasks ``HandLandmarker`` in VIDEO (tracking) mode as a :class:`HandDetector`.

Pixel convention: MediaPipe's normalised coordinates run from the left/top *edge* of the image
(0) to the right/bottom edge (1). ``uv_px = (x·W − 0.5, y·H − 0.5)`` puts the origin at the
centre of the top-left pixel, the convention of :mod:`lerobot_handshadow.types` and of the
RealSense / OpenCV intrinsics, so ``uv_px`` deprojects with ``cx, cy`` directly. Values stay
sub-pixel floats.

Handedness convention: this package reports the *anatomical* hand of the person for the image
as given. The legacy MediaPipe Hands solution documented its labels for a mirrored selfie view.
The installed Tasks ``HandLandmarker`` (mediapipe 1.2.x, checked on real images) labels the
hand as it appears in an image that is *not* mirrored: the palm-side thumbs-up photo of a right
hand and the right hand of ``human_hand_video.mp4`` come out ``"Right"`` (0.99), and the same
images flipped left-right come out ``"Left"``. An egocentric or stand camera (RealSense) is not
mirrored, so with ``mirrored=False`` (default) the label is used as is; ``mirrored=True``
declares a mirrored selfie view and swaps the label, because the mirror image of a right hand
looks like a left hand.

Per-landmark presence: MediaPipe's hand model gives no per-landmark visibility/presence (the
fields are unset), so it is 1.0 unless MediaPipe provides one. ``score`` is the handedness
score; ``z_rel`` is MediaPipe's relative depth (wrist-relative, about the image-width scale);
``p_world_m`` MediaPipe's ``hand_world_landmarks`` (metres, origin at the hand's centre).
"""

from __future__ import annotations

import contextlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_handshadow.console import native_stderr_to_logging
from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.convert.hands.hand_model import ensure_hand_model
from lerobot_handshadow.types import NUM_LANDMARKS, HandDetection

logger = logging.getLogger(__name__)

_OTHER_HAND = {"Left": "Right", "Right": "Left"}


@dataclass
class MediaPipeDetectorConfig:
    """MediaPipe ``HandLandmarker`` options (defaults: MediaPipe's own thresholds, two hands)."""

    model_path: str | None = None
    """``hand_landmarker.task`` bundle; None provisions it with ``ensure_hand_model()``."""
    num_hands: int = 2
    """Hands detected per frame. 2 lets the selector keep the followed hand apart from the other;
    while fewer hands than this are tracked MediaPipe runs its palm detector on every frame
    (measured: ≈ 36 vs 20 ms CPU/frame for 2 vs 1 with one hand in view)."""
    min_hand_detection_confidence: float = 0.5
    """Palm detector score needed to start a hand."""
    min_hand_presence_confidence: float = 0.5
    """Landmark model's hand presence score needed to keep a hand."""
    min_tracking_confidence: float = 0.5
    """Below this, VIDEO mode re-runs palm detection instead of tracking from the last frame."""
    mirrored: bool = False
    """The input is a mirrored selfie view: swap MediaPipe's labels to get the anatomical hand."""

    def __post_init__(self) -> None:
        if self.num_hands < 1:
            raise ValueError(f"MediaPipeDetectorConfig.num_hands must be >= 1, got {self.num_hands}")
        for name in ("min_hand_detection_confidence", "min_hand_presence_confidence",
                     "min_tracking_confidence"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"MediaPipeDetectorConfig.{name} must be in [0, 1], got {value}")


def _video_landmarker(model_path: Path, config: MediaPipeDetectorConfig) -> Any:
    """A MediaPipe ``HandLandmarker`` in VIDEO mode loaded from ``model_path``."""
    from mediapipe.tasks.python import BaseOptions
    from mediapipe.tasks.python.vision import HandLandmarker, HandLandmarkerOptions, RunningMode

    options = HandLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=str(model_path)),
        running_mode=RunningMode.VIDEO,
        num_hands=config.num_hands,
        min_hand_detection_confidence=config.min_hand_detection_confidence,
        min_hand_presence_confidence=config.min_hand_presence_confidence,
        min_tracking_confidence=config.min_tracking_confidence,
    )
    return HandLandmarker.create_from_options(options)


def _or_nan(value: float | None) -> float:
    return np.nan if value is None else value


class MediaPipeHandDetector(HandDetector):
    """Detects and tracks hands with MediaPipe Tasks in VIDEO mode (timestamps in ms).

    From creation to :meth:`close`, what MediaPipe's native code writes to stderr is logged as the
    ``mediapipe`` logger's records (:func:`~lerobot_handshadow.console.native_stderr_to_logging`).
    """

    def __init__(self, config: MediaPipeDetectorConfig | None = None) -> None:
        self.config = config or MediaPipeDetectorConfig()
        self._quiet = contextlib.ExitStack()
        self._quiet.enter_context(native_stderr_to_logging("mediapipe"))
        try:
            self._load()
        except BaseException:
            self._quiet.close()
            raise

    def _load(self) -> None:
        own_model = bool(self.config.model_path)
        # The cached bundle is not loaded twice: loading it here is its check.
        model_path = Path(self.config.model_path) if own_model else ensure_hand_model(check_cached=False)
        if not model_path.is_file():
            raise FileNotFoundError(
                f"hand model {model_path} does not exist; set model_path to a hand_landmarker.task "
                "bundle or leave it empty to provision one "
                "(python -m lerobot_handshadow.convert.hands.hand_model)"
            )
        try:
            self._landmarker = _video_landmarker(model_path, self.config)
        except RuntimeError:
            if own_model:
                raise
            model_path = ensure_hand_model()  # the cached bundle does not load: provision it again
            self._landmarker = _video_landmarker(model_path, self.config)
        self._last_t_s: float | None = None
        self._last_ms = -1
        logger.debug("MediaPipe hand landmarker loaded from %s", model_path)

    def detect(self, color_rgb: np.ndarray, t_s: float) -> list[HandDetection]:
        import mediapipe as mp

        if color_rgb.ndim != 3 or color_rgb.shape[2] != 3 or color_rgb.dtype != np.uint8:
            raise ValueError(
                f"color_rgb must be an (H, W, 3) uint8 RGB image, got {color_rgb.shape} {color_rgb.dtype}"
            )
        if self._last_t_s is not None and t_s <= self._last_t_s:
            raise ValueError(
                f"MediaPipe VIDEO mode needs strictly increasing t_s: got {t_s} s after {self._last_t_s} s"
            )
        # MediaPipe wants strictly increasing integer milliseconds.
        timestamp_ms = max(round(t_s * 1000.0), self._last_ms + 1)
        self._last_t_s, self._last_ms = t_s, timestamp_ms
        image = mp.Image(image_format=mp.ImageFormat.SRGB, data=np.ascontiguousarray(color_rgb))
        result = self._landmarker.detect_for_video(image, timestamp_ms)
        height, width = color_rgb.shape[:2]
        world = result.hand_world_landmarks or [None] * len(result.hand_landmarks)
        return [
            self._to_detection(landmarks, categories, width, height, world_landmarks)
            for landmarks, categories, world_landmarks in zip(
                result.hand_landmarks, result.handedness, world, strict=True
            )
        ]

    def _to_detection(
        self, landmarks: list, categories: list, width: int, height: int, world_landmarks: list | None
    ) -> HandDetection:
        if len(landmarks) != NUM_LANDMARKS:
            raise RuntimeError(f"MediaPipe gave {len(landmarks)} landmarks, expected {NUM_LANDMARKS}")
        rows = np.array(
            [(p.x, p.y, p.z, _or_nan(p.presence), _or_nan(p.visibility)) for p in landmarks], dtype=np.float64
        )
        uv_px = rows[:, :2] * np.array([width, height], dtype=np.float64) - 0.5
        presence = np.clip(np.where(np.isnan(rows[:, 3]), rows[:, 4], rows[:, 3]), 0.0, 1.0)
        presence = np.where(np.isnan(presence), 1.0, presence)
        best = max(categories, key=lambda c: c.score)
        label = best.category_name
        if label not in _OTHER_HAND:
            raise RuntimeError(f"MediaPipe returned handedness {label!r}, expected 'Left' or 'Right'")
        if self.config.mirrored:
            label = _OTHER_HAND[label]
        p_world_m = None
        if world_landmarks is not None and len(world_landmarks) == NUM_LANDMARKS:
            p_world_m = np.array([(p.x, p.y, p.z) for p in world_landmarks], dtype=np.float64)
        return HandDetection(uv_px=uv_px, presence=presence, handedness=label, score=float(best.score),
                             z_rel=rows[:, 2], p_world_m=p_world_m)

    def close(self) -> None:
        try:
            self._landmarker.close()
        finally:
            self._quiet.close()
