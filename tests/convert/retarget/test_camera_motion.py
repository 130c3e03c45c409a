"""A moving camera: per-frame poses bridged and filtered, and the retargeting that uses them.

The camera follows the sample's head-like path (±15° yaw at 0.6 Hz, ±10° pitch at 0.8 Hz, ±5 cm
per axis at 0.5–0.9 Hz) around a pose behind the arm; the hand does the sample's scripted task.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lerobot_handshadow.convert.actions import retarget
from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig, camera_to_base
from lerobot_handshadow.convert.camera_pose.track import CameraPoseObservations
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.observe import HandObservations
from lerobot_handshadow.convert.quality import evaluate_episode
from lerobot_handshadow.convert.retarget.camera_motion import (
    CameraMotionConfig,
    CameraPoseTrack,
    filter_camera_poses,
)
from lerobot_handshadow.convert.retarget.gaps import GapBridgingConfig
from lerobot_handshadow.convert.sample.builtin import HeadMotionConfig, SampleConfig, head_path, sample_truth
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.types import RigidTransform, rotation_angle_rad

HEAD_CAMERA = CameraPoseConfig(preset=None, position_m=(-0.05, 0.15, 0.60), look_at_m=(0.36, 0.15, 0.04))
FPS = 30.0


def _errors(T: np.ndarray, T_true: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return (
        np.linalg.norm(T[:, :3, 3] - T_true[:, :3, 3], axis=1) * 1e3,
        np.degrees(rotation_angle_rad(T[:, :3, :3], T_true[:, :3, :3])),
    )


def test_short_losses_are_bridged_long_ones_stay_missing_and_jitter_is_smoothed() -> None:
    """Raw poses with 1 mm / 0.1° per-axis noise, a 0.2 s and a 0.5 s loss of the board. Measured:
    median error 0.86 mm / 0.089° after filtering (raw 1.55 mm / 0.152°: bound 0.7 of it), worst
    bridged frame 3.7 mm / 0.36° (Hermite across the 0.6 Hz turn; linear: 10.5 mm / 1.7°); bounds
    2× those."""
    t_s = np.arange(90) / FPS
    T_true = head_path(HeadMotionConfig(), camera_to_base(HEAD_CAMERA), t_s)
    rng = np.random.default_rng(0)
    T_raw = T_true.copy()
    T_raw[:, :3, 3] += rng.normal(0.0, 0.001, (len(t_s), 3))
    T_raw[:, :3, :3] = (
        np.stack([cv2.Rodrigues(w)[0] for w in rng.normal(0, np.radians(0.1), (len(t_s), 3))])
        @ T_raw[:, :3, :3]
    )
    found = np.ones(len(t_s), bool)
    found[20:26] = False  # 0.2 s
    found[50:65] = False  # 0.5 s
    T_raw[~found] = np.nan
    observations = CameraPoseObservations(
        t_s, T_raw, found, np.full(len(t_s), 20), np.full(len(t_s), 0.2), np.full(len(t_s), 50)
    )
    track = filter_camera_poses(observations, GapBridgingConfig(), CameraMotionConfig())
    assert track.bridged[20:26].all() and not track.bridged[found].any()
    assert not track.valid[50:65].any() and np.isnan(track.T_base_cam[50:65]).all()
    dt, dr = _errors(track.T_base_cam[found], T_true[found])
    raw_dt, raw_dr = _errors(T_raw[found], T_true[found])
    assert np.median(dt) < 1.7 and np.median(dr) < 0.18, (np.median(dt), np.median(dr))
    assert np.median(dt) < 0.7 * np.median(raw_dt) and np.median(dr) < 0.7 * np.median(raw_dr)
    bdt, bdr = _errors(track.T_base_cam[20:26], T_true[20:26])
    assert bdt.max() < 7.5 and bdr.max() < 0.75, (bdt.max(), bdr.max())


def _observations(truth) -> HandObservations:
    n = len(truth.t_s)
    return HandObservations(
        t_s=truth.t_s,
        t_color_s=truth.t_s,
        t_depth_s=truth.t_s,
        uv_px=truth.uv_px,
        detected=np.ones(n, bool),
        p_cam_m=truth.p_cam_m,
        landmark_valid=np.ones((n, 21), bool),
        hand_accepted=np.ones(n, bool),
    )


@pytest.fixture(scope="module")
def runs():
    """Joint errors (deg, frames × 6) of three retargetings of the same task: still camera, moving
    camera with its per-frame poses, moving camera with one fixed (mean) pose."""
    chain = load_chain()
    config = ConvertConfig()
    still = sample_truth(SampleConfig(camera=HEAD_CAMERA))
    moving = sample_truth(SampleConfig(camera=HEAD_CAMERA, head_motion=HeadMotionConfig()))

    def joint_error(truth, camera) -> np.ndarray:
        traj = retarget(_observations(truth), config, chain, camera, FPS)
        q = np.concatenate([traj.q_rad, traj.gripper_rad[:, None]], axis=1)
        q_true = np.concatenate([truth.q_rad, truth.gripper_rad[:, None]], axis=1)
        return np.degrees(np.abs(q - q_true)), traj

    n = len(moving.t_s)
    track = CameraPoseTrack(moving.T_base_cam_frames, np.ones(n, bool), np.zeros(n, bool))
    fixed = RigidTransform(moving.T_base_cam[:3, :3], moving.T_base_cam[:3, 3])
    return {
        "still": joint_error(still, camera_to_base(HEAD_CAMERA)),
        "tracked": joint_error(moving, track),
        "fixed": joint_error(moving, fixed),
    }


def test_per_frame_camera_poses_remove_the_head_motion(runs) -> None:
    """With the true per-frame poses the moving camera's joints match the still camera's (measured:
    mean |Δq| over the arm joints 0.025° for both; bound: within 0.05°), while one fixed (the mean)
    pose turns the head motion into arm motion (measured 21.7° mean, 11.9° median; bound > 10°)."""
    still, tracked, fixed = (runs[k][0][:, :5].mean() for k in ("still", "tracked", "fixed"))
    assert abs(tracked - still) < 0.05, (still, tracked)
    assert fixed > 10.0, (still, fixed)
    traj = runs["tracked"][1]
    assert traj.T_base_cam.shape == (len(traj.t_s), 4, 4) and traj.camera_pose_valid.all()


def test_frames_without_a_camera_pose_are_held_like_frames_without_a_hand() -> None:
    """A 1 s loss of the board in the middle: those frames have no target and hold the last action."""
    truth = sample_truth(SampleConfig(camera=HEAD_CAMERA, head_motion=HeadMotionConfig(), duration_s=3.0))
    n = len(truth.t_s)
    valid = np.ones(n, bool)
    valid[30:60] = False
    T = truth.T_base_cam_frames.copy()
    T[~valid] = np.nan
    traj = retarget(
        _observations(truth), ConvertConfig(), load_chain(), CameraPoseTrack(T, valid, np.zeros(n, bool)), FPS
    )
    assert not traj.target_valid[30:60].any() and traj.target_valid[:30].all()
    np.testing.assert_array_equal(traj.action[30:60], np.repeat(traj.action[29:30], 30, axis=0))
    assert not traj.camera_pose_valid[30:60].any()
    assert evaluate_episode(traj, "head", FPS, load_chain()).frames_by_reason["no camera pose"] == 30
