"""Hand selection and identity: injected label flips never switch the followed hand.

Ground truth: the real thumbs-up landmarks (MediaPipe's reference output) moved along smooth
paths as a right hand, and mirrored as a left hand, written to a landmark file and replayed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector, save_detections
from lerobot_handshadow.convert.hands.tracking import (
    HandSelectionConfig,
    HandSelector,
    hand_size_px,
    palm_centre_px,
    track_hand,
)
from lerobot_handshadow.types import HandDetection

FPS = 30.0
T = 150
IMAGE = np.zeros((480, 640, 3), np.uint8)  # the replay detector ignores the image


@pytest.fixture(scope="module")
def hands_gt(thumbs_up: tuple[Path, Path]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """t_s (T,), right and left hand uv_px (T, 21, 2) on a 640×480 image."""
    norm = np.array(json.loads(thumbs_up[1].read_text())["normalized_landmarks_xyz"])[:, :2]
    shape_px = (norm - norm.mean(axis=0)) * np.array([640.0, 427.0])  # the photo's 3:2 aspect
    t_s = np.arange(T) / FPS
    path = np.stack([60 * np.cos(np.pi * t_s), 40 * np.sin(np.pi * t_s)], axis=1)
    right = shape_px[None] + (np.array([430.0, 240.0]) + path)[:, None, :]
    mirrored = shape_px * np.array([-1.0, 1.0])
    left = mirrored[None] + (np.array([190.0, 260.0]) - path)[:, None, :]
    return t_s, right, left


def _det(uv_px: np.ndarray, label: str, score: float = 0.95) -> HandDetection:
    return HandDetection(uv_px=uv_px.copy(), presence=np.ones(21), handedness=label, score=score)


def _flip_frames(seed: int) -> np.ndarray:
    """Momentary flips: isolated frames and bursts of up to 5 frames, ~20% of all frames."""
    rng = np.random.default_rng(seed)
    flips = np.zeros(T, bool)
    for start in rng.choice(np.arange(5, T - 5), size=12, replace=False):
        flips[start : start + rng.integers(1, 6)] = True
    return flips


def _assert_momentary(wrong_label: np.ndarray) -> None:
    """The injected wrong labels never fill a vote window (else a switch would be right)."""
    config = HandSelectionConfig()
    assert np.convolve(wrong_label, np.ones(config.vote_window), "valid").max() < config.switch_votes


def _replay(tmp_path: Path, t_s: np.ndarray, frames: list[list[HandDetection]]) -> ReplayDetector:
    return ReplayDetector(save_detections(tmp_path / "gt.npz", t_s, frames))


def test_palm_centre_and_size(hands_gt: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    _, right, _ = hands_gt
    np.testing.assert_allclose(palm_centre_px(right[0]), right[0, [0, 5, 9, 13, 17]].mean(axis=0))
    assert 60.0 < hand_size_px(right[0]) < 250.0
    assert hand_size_px(right).shape == (T,)


def test_palm_centre_and_size_ignore_missing_landmarks(
    hands_gt: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    _, right, left = hands_gt
    hands = np.stack([right[0], left[0]])
    hands[0, 13] = np.nan  # ring MCP of the first hand; the second hand is complete
    hands[1, 17] = np.nan  # pinky MCP: its width is unknown, the length decides
    centres = palm_centre_px(hands)
    np.testing.assert_allclose(centres[0], right[0, [0, 5, 9, 17]].mean(axis=0))
    np.testing.assert_allclose(centres[1], left[0, [0, 5, 9, 13]].mean(axis=0))
    np.testing.assert_allclose(hand_size_px(hands)[1], np.linalg.norm(left[0, 9] - left[0, 0]))
    with pytest.warns(RuntimeWarning, match="empty slice"):
        assert np.isnan(palm_centre_px(np.full((21, 2), np.nan))).all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_single_hand_label_flips_never_drop_or_switch_it(
    tmp_path: Path, hands_gt: tuple[np.ndarray, np.ndarray, np.ndarray], seed: int
) -> None:
    t_s, right, _ = hands_gt
    flips = _flip_frames(seed)
    _assert_momentary(flips)
    frames = [[_det(right[t], "Left" if flips[t] else "Right")] for t in range(T)]
    replay = _replay(tmp_path, t_s, frames)
    track = track_hand(replay, ((t, IMAGE) for t in t_s))
    assert track.detected.all()
    assert track.handedness == ["Right"] * T
    np.testing.assert_allclose(track.uv_px, right)
    # Without swap correction (the paper's public code) every flipped frame is lost.
    plain = track_hand(replay, ((t, IMAGE) for t in t_s), HandSelectionConfig(swap_correction=False))
    np.testing.assert_array_equal(plain.detected, ~flips)


@pytest.mark.parametrize("follow", ["right", "left"])
def test_two_hands_swapped_labels_keep_following_the_same_hand(
    tmp_path: Path, hands_gt: tuple[np.ndarray, np.ndarray, np.ndarray], follow: str
) -> None:
    t_s, right, left = hands_gt
    flips = _flip_frames(3)
    both_right = np.zeros(T, bool)  # the other failure: both hands called "Right", single frames
    both_right[7::17] = True
    both_right &= ~flips
    _assert_momentary(flips | both_right)
    rng = np.random.default_rng(5)
    frames = []
    for t in range(T):
        r_label = "Left" if flips[t] else "Right"
        l_label = "Right" if flips[t] or both_right[t] else "Left"
        pair = [_det(right[t], r_label, 0.9), _det(left[t], l_label, 0.97)]
        frames.append(pair[::-1] if rng.random() < 0.5 else pair)
    replay = _replay(tmp_path, t_s, frames)
    config = HandSelectionConfig(follow=follow)  # type: ignore[arg-type]
    track = track_hand(replay, ((t, IMAGE) for t in t_s), config)
    expected = right if follow == "right" else left
    assert track.detected.all()
    np.testing.assert_allclose(track.uv_px, expected)
    assert set(track.handedness) == {follow.capitalize()}
    plain_config = HandSelectionConfig(follow=follow, swap_correction=False)  # type: ignore[arg-type]
    plain = track_hand(replay, ((t, IMAGE) for t in t_s), plain_config)
    other = left if follow == "right" else right
    wrong = np.array([np.allclose(plain.uv_px[t], other[t]) for t in range(T)])
    assert wrong.any()  # per-frame labels do switch hands; the selector above did not


def test_a_lasting_label_change_switches_identity_after_the_vote(
    hands_gt: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    t_s, right, _ = hands_gt
    config = HandSelectionConfig(vote_window=15, switch_votes=12)
    selector = HandSelector(config)
    for t in range(20):
        assert selector.update([_det(right[t], "Right")], t_s[t]) is not None
    # The same hand is now called "Left" for good (e.g. the user swapped hands in place).
    followed = [selector.update([_det(right[t], "Left")], t_s[t]) is not None for t in range(20, 40)]
    assert followed == [True] * 11 + [False] * 9


def test_lost_hand_is_remembered_for_max_lost_s_then_forgotten(
    hands_gt: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    _, right, _ = hands_gt
    selector = HandSelector(HandSelectionConfig(max_lost_s=0.5))
    assert selector.update([_det(right[0], "Right")], 0.0) is not None
    assert selector.update([], 0.2) is None
    back = selector.update([_det(right[1], "Left")], 0.4)  # back within 0.5 s, with a wrong label
    assert back is not None and back.handedness == "Right"
    # Lost for 0.7 s: the track is forgotten, so a "Left" label now starts a left-hand track.
    assert selector.update([_det(right[2], "Left")], 1.1) is None
    selector.reset()
    assert selector.update([_det(right[2], "Right")], 2.0) is not None


def test_most_confident_keeps_the_followed_hand_while_it_is_seen(
    hands_gt: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    t_s, right, left = hands_gt
    selector = HandSelector(HandSelectionConfig(follow="most_confident"))
    first = selector.update([_det(right[0], "Right", 0.9), _det(left[0], "Left", 0.6)], t_s[0])
    assert first is not None and first.handedness == "Right"
    later = selector.update([_det(right[1], "Right", 0.6), _det(left[1], "Left", 0.9)], t_s[1])
    assert later is not None and np.allclose(later.uv_px, right[1])
    alone = selector.update([_det(left[2], "Left", 0.9)], t_s[2])
    assert alone is not None and np.allclose(alone.uv_px, left[2])


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="follow must be"):
        HandSelectionConfig(follow="both")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="switch_votes <= vote_window"):
        HandSelectionConfig(vote_window=5, switch_votes=6)
