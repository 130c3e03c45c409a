"""The built-in sample recording: deterministic, SDK-readable, consistent with its ground truth,
and a hand the real MediaPipe model finds."""

from __future__ import annotations

import hashlib
from dataclasses import replace
from itertools import islice
from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig, MediaPipeHandDetector
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.retarget.gripper import opening_angle, phi_for_angle
from lerobot_handshadow.convert.retarget.hand_pose import gripper_target_from_landmarks
from lerobot_handshadow.convert.sample.builtin import (
    SampleConfig,
    SampleTruth,
    Waypoint,
    render_sample_frames,
    truth_path,
    write_sample_recording,
)
from lerobot_handshadow.robot.kinematics import load_chain

SHORT = SampleConfig(duration_s=1.5)
"""The whole scripted motion, 3.3× faster than the default 5 s: 46 frames."""
DETECTION_RATE_BOUND = 0.85
"""Measured 0.96 on this 1.5 s sample (0.99 on the default 5 s one), median error 9 px."""
MEDIAN_ERROR_BOUND_PX = 15.0
ALL_VALID = np.ones(21, dtype=bool)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def short_sample(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, SampleTruth]:
    path = tmp_path_factory.mktemp("sample") / "sample.bag"
    return path, write_sample_recording(path, SHORT)


def test_sample_is_deterministic(tmp_path: Path) -> None:
    config = SampleConfig(duration_s=0.1)
    a = write_sample_recording(tmp_path / "a.bag", config)
    b = write_sample_recording(tmp_path / "b.bag", config)
    assert _sha256(tmp_path / "a.bag") == _sha256(tmp_path / "b.bag")
    for name in SampleTruth.__dataclass_fields__:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    other = write_sample_recording(tmp_path / "c.bag", replace(config, seed=1))
    assert _sha256(tmp_path / "c.bag") != _sha256(tmp_path / "a.bag"), "the seed changes the sensor noise"
    assert np.array_equal(other.p_cam_m, a.p_cam_m), "…but not the motion"


def test_sample_reads_back_as_a_realsense_recording(short_sample: tuple[Path, SampleTruth]) -> None:
    path, truth = short_sample
    with open_recording(path) as rec:
        assert rec.n_color_frames == rec.n_depth_frames == SHORT.n_frames == len(truth.t_s)
        assert rec.color_intrinsics == SHORT.intrinsics and rec.depth_intrinsics == SHORT.intrinsics
        assert rec.depth_units_m == pytest.approx(0.001)
        assert np.allclose(rec.depth_to_color.matrix, np.eye(4))
        assert rec.color_fps == pytest.approx(30.0)
        frames = list(rec.iter_frames())
    assert [f.index for f in frames] == list(range(len(truth.t_s)))
    assert np.allclose([f.t_s for f in frames], truth.t_s)
    # The bag holds exactly the rendered frames (depth quantised to its 1 mm units).
    rendered = islice(render_sample_frames(SHORT, truth), 4)
    for frame, expected in zip(frames, rendered, strict=False):
        assert np.array_equal(frame.color_rgb, expected.color_rgb)
        assert np.allclose(frame.depth_m, np.rint(expected.depth_m / 0.001) * 0.001, atol=1e-6)
    # Depth and landmarks agree: every joint centre lies inside the hand, so the surface seen at
    # its pixel is in front of it by at least the joint's radius (≥ 6 mm; rounding ≤ 1 mm).
    knuckles = [0, 1, 2, 3, 5, 6, 7, 9, 10, 11, 13, 14, 15, 17, 18, 19]
    gaps_m = np.array(
        [
            p_cam[:, 2] - frame.depth_m[np.rint(uv[:, 1]).astype(int), np.rint(uv[:, 0]).astype(int)]
            for frame, uv, p_cam in zip(
                frames, truth.uv_px[:, knuckles], truth.p_cam_m[:, knuckles], strict=True
            )
        ]
    )
    assert gaps_m.min() > 0.004
    assert np.median(gaps_m) < 0.05
    assert all(frame.depth_m.max() < 2.0 and frame.depth_m.min() >= 0.0 for frame in frames)


def test_ground_truth_is_the_scripted_robot_motion(short_sample: tuple[Path, SampleTruth]) -> None:
    path, truth = short_sample
    loaded = SampleTruth.load(truth_path(path))
    for name in SampleTruth.__dataclass_fields__:
        assert np.array_equal(getattr(loaded, name), getattr(truth, name)), name
    chain = load_chain()
    assert np.allclose(chain.fk(truth.q_rad), truth.T_base_tool)
    assert np.all(truth.T_base_tool[:, 2, 3] > 0.05), "the tool stays above the IK's floor (5 cm)"
    for T_tool, gripper, p_base in zip(
        truth.T_base_tool[::10], truth.gripper_rad[::10], truth.p_base_m[::10], strict=True
    ):
        target = gripper_target_from_landmarks(p_base, ALL_VALID)
        assert target is not None and np.allclose(target.T_base_tool, T_tool, atol=1e-6)
        phi, _ = opening_angle(p_base, ALL_VALID)
        assert phi == pytest.approx(phi_for_angle(gripper), abs=1e-6)
    # Camera ↔ base ↔ pixels.
    p_cam = (truth.p_base_m - truth.T_base_cam[:3, 3]) @ truth.T_base_cam[:3, :3]
    assert np.allclose(p_cam, truth.p_cam_m)
    uv = p_cam[..., :2] / p_cam[..., 2:] * truth.K[[0, 1], [0, 1]] + truth.K[:2, 2]
    assert np.allclose(uv, truth.uv_px)
    # A pick-and-place: the pinch closes, the hand lifts, moves sideways and lowers again.
    assert truth.gripper_rad.min() < 0.5 < truth.gripper_rad.max()
    assert np.ptp(truth.T_base_tool[:, 2, 3]) > 0.05 and np.ptp(truth.T_base_tool[:, 1, 3]) > 0.05


def test_real_mediapipe_finds_the_hand_in_the_sample(
    short_sample: tuple[Path, SampleTruth], hand_model_path: Path
) -> None:
    path, truth = short_sample
    errors_px, labels = [], []
    with (
        open_recording(path) as rec,
        MediaPipeHandDetector(
            MediaPipeDetectorConfig(model_path=str(hand_model_path), num_hands=1)
        ) as detector,
    ):
        for frame, uv in zip(rec.iter_frames(with_depth=False), truth.uv_px, strict=True):
            hands = detector.detect(frame.color_rgb, frame.t_s)
            if hands:
                errors_px.append(np.linalg.norm(hands[0].uv_px - uv, axis=1).mean())
                labels.append(hands[0].handedness)
    rate = len(errors_px) / len(truth.t_s)
    assert rate >= DETECTION_RATE_BOUND
    assert np.median(errors_px) < MEDIAN_ERROR_BOUND_PX
    assert labels.count("Right") / len(labels) > 0.8, "the rendered right hand is seen as a right hand"


def test_bad_requests_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "x.bag"
    path.write_bytes(b"")
    with pytest.raises(FileExistsError, match="overwrite"):
        write_sample_recording(path, SampleConfig(duration_s=0.1))
    bad = (Waypoint(0.0, (0.0,) * 5, 1.0), Waypoint(0.0, (0.0,) * 5, 1.0))
    with pytest.raises(ValueError, match="strictly increasing"):
        write_sample_recording(tmp_path / "y.bag", SampleConfig(duration_s=0.1, waypoints=bad))
    low = (Waypoint(0.0, (0.0, 0.9, 0.0, 0.5, 0.0), 1.0), Waypoint(1.0, (0.0, 0.9, 0.0, 0.5, 0.0), 1.0))
    with pytest.raises(ValueError, match="min_tool_height_m"):
        write_sample_recording(tmp_path / "z.bag", SampleConfig(duration_s=0.1, waypoints=low))
