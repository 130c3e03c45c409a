"""Parallel MediaPipe trackers on chunks of the real hand video, stitched only where they agree."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

from lerobot_handshadow.convert.hands.chunked import ChunkedDetection, detections_agree
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig, MediaPipeHandDetector
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector, save_detections
from lerobot_handshadow.types import HandDetection, RGBDFrame

N_FRAMES = 150
CHUNK_FRAMES = 30
WARMUP_FRAMES = 8


@pytest.fixture(scope="module")
def video_frames(hand_video: Path) -> list[RGBDFrame]:
    """The real hand video's first frames, centre-cropped to 640×480 as a recording would be."""
    capture = cv2.VideoCapture(str(hand_video))
    fps = capture.get(cv2.CAP_PROP_FPS)
    frames = []
    while len(frames) < N_FRAMES:
        ok, bgr = capture.read()
        assert ok, f"{hand_video} has fewer than {N_FRAMES} frames"
        scale = max(640 / bgr.shape[1], 480 / bgr.shape[0])
        big = cv2.resize(bgr, (round(bgr.shape[1] * scale), round(bgr.shape[0] * scale)))
        top, left = (big.shape[0] - 480) // 2, (big.shape[1] - 640) // 2
        rgb = cv2.cvtColor(big[top : top + 480, left : left + 640], cv2.COLOR_BGR2RGB)
        t_s = len(frames) / fps
        frames.append(RGBDFrame(len(frames), t_s, np.ascontiguousarray(rgb), None, t_s, t_s))
    capture.release()
    return frames


@contextlib.contextmanager
def _detectors(model: Path, count: int) -> Iterator[list[MediaPipeHandDetector]]:
    """``count`` fresh MediaPipe trackers (one hand), closed afterwards."""
    config = MediaPipeDetectorConfig(model_path=str(model), num_hands=1)
    with contextlib.ExitStack() as stack:
        yield [stack.enter_context(MediaPipeHandDetector(config)) for _ in range(count)]


@pytest.fixture
def two_detectors(hand_model_path: Path) -> Iterator[list[MediaPipeHandDetector]]:
    with _detectors(hand_model_path, 2) as detectors:
        yield detectors


@pytest.fixture(scope="module")
def sequential(video_frames: list[RGBDFrame], hand_model_path: Path) -> list[list[HandDetection]]:
    with _detectors(hand_model_path, 1) as (detector,):
        return [detector.detect(f.color_rgb, f.t_s) for f in video_frames]


def _stitched(
    frames: list[RGBDFrame], model: Path, tolerance_px: float, backoff_max_chunks: int = 16
) -> tuple[list, ChunkedDetection]:
    with _detectors(model, 2) as detectors:
        chunked = ChunkedDetection(
            iter(frames), detectors, CHUNK_FRAMES, WARMUP_FRAMES, tolerance_px, backoff_max_chunks
        )
        out = list(chunked)
    assert [frame for frame, _ in out] == frames  # every frame once, in order
    return [detections for _, detections in out], chunked


def _uv(track: list[list[HandDetection]]) -> np.ndarray:
    assert all(len(d) == 1 for d in track), "the video shows one hand in every frame"
    return np.array([d[0].uv_px for d in track])


def test_agreeing_trackers_hand_over_and_stay_on_the_sequential_track(
    video_frames: list[RGBDFrame], sequential: list, hand_model_path: Path
) -> None:
    stitched, chunked = _stitched(video_frames, hand_model_path, tolerance_px=1.0)
    seams = N_FRAMES // CHUNK_FRAMES - 1
    assert chunked.stats.chunks == N_FRAMES // CHUNK_FRAMES
    # on a real hand a tracker that starts 8 frames early has caught up: every seam hands over
    assert chunked.stats.handoffs >= seams - 1
    assert chunked.stats.handoffs + chunked.stats.continued <= seams
    diff_px = np.linalg.norm(_uv(stitched) - _uv(sequential), axis=-1).max(axis=1)
    np.testing.assert_array_equal(diff_px[:CHUNK_FRAMES], 0.0)  # the first chunk is the sequential tracker
    assert diff_px.max() < 3.0, f"stitched track left the sequential one by {diff_px.max():.2f} px"
    for k in range(1, chunked.stats.chunks):  # each seam is within the tolerance of the track before it
        seam = k * CHUNK_FRAMES
        around = slice(seam - 1, seam + 1)
        step_px = np.linalg.norm(_uv(stitched[around]) - _uv(sequential[around]), axis=-1)
        assert step_px.mean(axis=1).max() < 1.5


def test_without_agreement_the_previous_tracker_carries_on_exactly(
    video_frames: list[RGBDFrame], sequential: list, hand_model_path: Path
) -> None:
    """Tolerance 0 rejects every speculative track: the stitched track is the sequential one."""
    stitched, chunked = _stitched(video_frames, hand_model_path, tolerance_px=0.0, backoff_max_chunks=0)
    # chunks 1 and 3 are speculated on and rejected; 2 and 4 are the continuing tracker's own
    assert (chunked.stats.handoffs, chunked.stats.continued, chunked.stats.skipped) == (0, 2, 0)
    np.testing.assert_array_equal(_uv(stitched), _uv(sequential))


def test_after_a_rejected_hand_off_the_speculative_tracker_backs_off(
    video_frames: list[RGBDFrame], sequential: list, hand_model_path: Path
) -> None:
    """After chunk 1's rejection the next speculation waits 2 chunks after it: chunk 3 is not
    speculated on (no warm-up, no wasted chunk), and the track is still the sequential one."""
    stitched, chunked = _stitched(video_frames, hand_model_path, tolerance_px=0.0)
    assert (chunked.stats.handoffs, chunked.stats.continued, chunked.stats.skipped) == (0, 1, 1)
    np.testing.assert_array_equal(_uv(stitched), _uv(sequential))


def test_the_back_off_doubles_after_each_rejection_and_keeps_the_sequential_track(
    sequential: list, tmp_path: Path
) -> None:
    """Two replayed tracks 5 px apart never agree. Of the 20 chunks speculation could take over
    (every other chunk of 40 belongs to the continuing tracker), it is tried on chunks 1, 5, 11, 21
    and 39: each next try waits 2, 4, 8, 16 chunks after the last rejected one."""
    n_frames, chunk = 160, 4
    t_s = np.arange(n_frames) / 30.0
    hands = [sequential[k % len(sequential)] for k in range(n_frames)]
    shifted = [[HandDetection(h.uv_px + 5.0, h.presence, h.handedness, h.score) for h in d] for d in hands]
    save_detections(tmp_path / "a.npz", t_s, hands)
    save_detections(tmp_path / "b.npz", t_s, shifted)
    frames = [RGBDFrame(k, t, None, None, t, t) for k, t in enumerate(t_s)]
    detectors = [ReplayDetector(tmp_path / "a.npz"), ReplayDetector(tmp_path / "b.npz")]
    chunked = ChunkedDetection(iter(frames), detectors, chunk, 1, 1.0, backoff_max_chunks=16)
    out = [detections for _, detections in chunked]
    assert (chunked.stats.chunks, chunked.stats.handoffs) == (40, 0)
    assert (chunked.stats.continued, chunked.stats.skipped) == (5, 15)
    np.testing.assert_array_equal(_uv(out), _uv(hands))  # detector a's track throughout


def test_detections_agree_needs_the_same_hands_within_tolerance(sequential: list) -> None:
    hand = sequential[0][0]
    moved = HandDetection(hand.uv_px + np.array([0.6, 0.8]), hand.presence, hand.handedness, hand.score)
    other = "Left" if hand.handedness == "Right" else "Right"
    other_side = HandDetection(hand.uv_px, hand.presence, other, hand.score)
    assert detections_agree([hand], [moved], tolerance_px=1.01)  # every landmark moved by 1 px
    assert not detections_agree([hand], [moved], tolerance_px=0.99)
    assert not detections_agree([hand], [other_side], tolerance_px=1.0)
    assert not detections_agree([hand], [], tolerance_px=1.0)
    assert detections_agree([], [], tolerance_px=0.0)


def test_a_detector_error_reaches_the_caller_and_stops_the_workers(
    video_frames: list[RGBDFrame], two_detectors: list[MediaPipeHandDetector]
) -> None:
    frames = list(video_frames[:70])
    bad = frames[40]
    frames[40] = RGBDFrame(bad.index, bad.t_s, bad.color_rgb[..., 0], None, bad.t_s, bad.t_s)  # not RGB
    with pytest.raises(ValueError, match=r"must be an \(H, W, 3\) uint8 RGB image"):
        list(ChunkedDetection(iter(frames), two_detectors, CHUNK_FRAMES, WARMUP_FRAMES, 1.0))


def test_closing_early_stops_the_workers(
    video_frames: list[RGBDFrame], two_detectors: list[MediaPipeHandDetector]
) -> None:
    iterator = iter(ChunkedDetection(iter(video_frames), two_detectors, CHUNK_FRAMES, WARMUP_FRAMES, 1.0))
    first = [next(iterator) for _ in range(5)]
    iterator.close()  # returns only once both workers have stopped
    assert [frame.index for frame, _ in first] == [0, 1, 2, 3, 4]


def test_bad_layouts_are_refused(
    video_frames: list[RGBDFrame], two_detectors: list[MediaPipeHandDetector]
) -> None:
    with pytest.raises(ValueError, match="at least 2 detectors"):
        ChunkedDetection(iter(video_frames), two_detectors[:1], CHUNK_FRAMES, WARMUP_FRAMES, 1.0)
    with pytest.raises(ValueError, match="1 <= warmup_frames < chunk_frames"):
        ChunkedDetection(iter(video_frames), two_detectors, CHUNK_FRAMES, CHUNK_FRAMES, 1.0)
