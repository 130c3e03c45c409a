"""The real MediaPipe hand landmarker: accuracy on thumbs-up, handedness convention, real video."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.convert.hands.hand_model import ensure_hand_model
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig, MediaPipeHandDetector
from lerobot_handshadow.convert.hands.tracking import track_hand
from lerobot_handshadow.convert.retarget.filters import SmoothingConfig, estimate_lag_frames, smooth
from lerobot_handshadow.types import HandTrack

VIDEO_WIDTH_PX = 640
"""The 1280×720 test video is downscaled to 640×360 to keep the test quick."""


@pytest.fixture(scope="module")
def thumbs(thumbs_up: tuple[Path, Path]) -> tuple[np.ndarray, np.ndarray]:
    image_path, landmarks_path = thumbs_up
    rgb = cv2.cvtColor(cv2.imread(str(image_path)), cv2.COLOR_BGR2RGB)
    expected = json.loads(landmarks_path.read_text())
    assert (expected["width"], expected["height"]) == (rgb.shape[1], rgb.shape[0])
    return rgb, np.array(expected["normalized_landmarks_xyz"])[:, :2]


def _detect_once(rgb: np.ndarray, model: Path, mirrored: bool = False) -> list:
    config = MediaPipeDetectorConfig(model_path=str(model), mirrored=mirrored)
    with MediaPipeHandDetector(config) as detector:
        assert isinstance(detector, HandDetector)
        return detector.detect(rgb, 0.0)


def test_thumbs_up_landmarks_match_mediapipe_reference(
    thumbs: tuple[np.ndarray, np.ndarray], hand_model_path: Path
) -> None:
    rgb, expected_norm = thumbs
    hands = _detect_once(rgb, hand_model_path)
    assert len(hands) == 1
    hand = hands[0]
    height, width = rgb.shape[:2]
    assert hand.uv_px.shape == (21, 2) and hand.uv_px.dtype == np.float64
    assert np.any(hand.uv_px % 1.0 != 0.0)  # sub-pixel, not truncated
    norm = (hand.uv_px + 0.5) / np.array([width, height])
    assert np.abs(norm - expected_norm).max() < 0.02
    assert hand.presence.shape == (21,) and np.all((hand.presence >= 0) & (hand.presence <= 1))
    assert hand.z_rel is not None and hand.z_rel.shape == (21,)
    # The metric hand (world landmarks): metres, centred near the hand, an adult palm's size
    # (wrist → middle MCP ≈ 8–10 cm; MediaPipe's shape is independent of the image size).
    assert hand.p_world_m is not None and hand.p_world_m.shape == (21, 3)
    assert np.linalg.norm(hand.p_world_m.mean(axis=0)) < 0.05
    assert 0.06 < np.linalg.norm(hand.p_world_m[9] - hand.p_world_m[0]) < 0.12
    # The photo shows the palm side of a right hand, not mirrored.
    assert hand.handedness == "Right" and hand.score > 0.9


def test_flipped_image_gives_the_other_hand_unless_declared_mirrored(
    thumbs: tuple[np.ndarray, np.ndarray], hand_model_path: Path
) -> None:
    rgb, expected_norm = thumbs
    flipped = np.ascontiguousarray(rgb[:, ::-1])
    (plain,) = _detect_once(flipped, hand_model_path)
    (selfie,) = _detect_once(flipped, hand_model_path, mirrored=True)
    assert plain.handedness == "Left"  # a mirror image of a right hand looks like a left hand
    assert selfie.handedness == "Right"  # declared mirrored: the person's anatomical hand
    width = rgb.shape[1]
    unflipped_norm = np.column_stack((width - 1 - plain.uv_px[:, 0], plain.uv_px[:, 1]))
    unflipped_norm = (unflipped_norm + 0.5) / np.array([width, rgb.shape[0]])
    assert np.abs(unflipped_norm - expected_norm).mean() < 0.02
    np.testing.assert_allclose(selfie.uv_px, plain.uv_px)


def test_bad_input_is_rejected_with_a_clear_message(hand_model_path: Path) -> None:
    with MediaPipeHandDetector(MediaPipeDetectorConfig(model_path=str(hand_model_path))) as detector:
        with pytest.raises(ValueError, match="uint8 RGB"):
            detector.detect(np.zeros((48, 64), np.uint8), 0.0)
        detector.detect(np.zeros((48, 64, 3), np.uint8), 1.0)
        with pytest.raises(ValueError, match="strictly increasing"):
            detector.detect(np.zeros((48, 64, 3), np.uint8), 1.0)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        MediaPipeHandDetector(MediaPipeDetectorConfig(model_path="/nonexistent/hand_landmarker.task"))
    with pytest.raises(ValueError, match="min_tracking_confidence"):
        MediaPipeDetectorConfig(min_tracking_confidence=1.5)


def test_a_corrupt_bundle_fails_to_load_with_the_error_that_makes_the_cache_be_replaced(
    hand_model_path: Path, tmp_path: Path
) -> None:
    corrupt = tmp_path / "hand_landmarker.task"
    corrupt.write_bytes(hand_model_path.read_bytes()[:100_000])  # a download cut short
    assert ensure_hand_model(corrupt, check_cached=False) == corrupt  # not loaded: the detector checks it
    # The detector re-provisions its cached bundle on this error (a bundle of your own is not replaced).
    with pytest.raises(RuntimeError):
        MediaPipeHandDetector(MediaPipeDetectorConfig(model_path=str(corrupt)))


@pytest.fixture(scope="module")
def video_track(hand_video: Path, hand_model_path: Path) -> HandTrack:
    capture = cv2.VideoCapture(str(hand_video))
    fps = capture.get(cv2.CAP_PROP_FPS)

    def frames():
        index = 0
        while True:
            ok, bgr = capture.read()
            if not ok:
                return
            height = round(bgr.shape[0] * VIDEO_WIDTH_PX / bgr.shape[1])
            small = cv2.resize(bgr, (VIDEO_WIDTH_PX, height), interpolation=cv2.INTER_AREA)
            yield index / fps, cv2.cvtColor(small, cv2.COLOR_BGR2RGB)
            index += 1

    # One hand is in view; num_hands=1 lets MediaPipe skip its palm detector while it tracks the
    # hand (about half the CPU of the default 2, which benchmarks/landmarks_video.py measures).
    config = MediaPipeDetectorConfig(model_path=str(hand_model_path), num_hands=1)
    with MediaPipeHandDetector(config) as detector:
        track = track_hand(detector, frames())
    capture.release()
    return track


def test_video_detection_rate_and_right_hand(video_track: HandTrack) -> None:
    assert len(video_track.t_s) == 621
    assert video_track.detected.mean() >= 0.99
    labels = [h for h in video_track.handedness if h is not None]
    assert labels.count("Right") == len(labels)  # the video shows a right hand; swap correction holds it


def test_zero_lag_smoother_adds_less_than_a_frame_of_lag_on_the_video(video_track: HandTrack) -> None:
    uv_px, valid, t_s = video_track.uv_px, video_track.detected, video_track.t_s
    zero_lag = smooth(uv_px, valid, t_s, SmoothingConfig("zero_lag"))
    ema = smooth(uv_px, valid, t_s, SmoothingConfig("ema", ema_alpha=0.5))
    lag_zero = estimate_lag_frames(uv_px, zero_lag)
    lag_ema = estimate_lag_frames(uv_px, ema)
    assert abs(lag_zero) < 1.0
    assert lag_ema > abs(lag_zero) + 0.3  # the estimate does see the causal filter's lag
    jitter_raw = np.sqrt(np.nanmean(np.diff(uv_px, 2, axis=0) ** 2))
    jitter_smooth = np.sqrt(np.nanmean(np.diff(zero_lag, 2, axis=0) ** 2))
    assert jitter_smooth < 0.7 * jitter_raw
