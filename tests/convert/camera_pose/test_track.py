"""The camera's pose in every frame of a recording, and the converter's ``camera.mode: marker``.

A short rendering of the built-in sample with the board on the table and a head-like camera path
(real renderer, bag writer, bag reader, depth aligner), 0.8 s at 15 fps; the hand's landmarks come
from a replay of the true pixels, so that the joints differ from the script only through the
camera pose and the converter's own depth and filters.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from synthetic_recordings import perfect_detection

from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig
from lerobot_handshadow.convert.camera_pose.marker import MarkerConfig
from lerobot_handshadow.convert.camera_pose.track import (
    MarkerNotFoundError,
    observe_camera_poses,
    robust_mean_pose,
    rotation_angle_rad,
)
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector, save_detections
from lerobot_handshadow.convert.pipeline import retarget_recording
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.sample.builtin import (
    DEFAULT_WAYPOINTS,
    HeadMotionConfig,
    SampleConfig,
    SampleSceneConfig,
    write_sample_recording,
)
from lerobot_handshadow.robot.kinematics import load_chain

REACH = tuple(
    dataclasses.replace(w, t_frac=t) for w, t in zip(DEFAULT_WAYPOINTS[:2], (0.0, 1.0), strict=True)
)
"""The sample's first 0.8 s at its own speed: from the start to above the block."""
HEAD_CAMERA = CameraPoseConfig(preset=None, position_m=(-0.05, 0.15, 0.60), look_at_m=(0.36, 0.15, 0.04))


def _recording(folder: Path, name: str, head_motion: HeadMotionConfig | None):
    bag = folder / f"{name}.bag"
    config = SampleConfig(
        duration_s=0.8,
        fps=15.0,
        camera=HEAD_CAMERA,
        marker=MarkerConfig(),
        head_motion=head_motion,
        waypoints=REACH,
        scene=SampleSceneConfig(block=False, grasp_waypoints=(0, 1)),
    )
    truth = write_sample_recording(bag, config)
    landmarks = folder / f"{name}.landmarks.npz"
    save_detections(landmarks, truth.t_s, [[perfect_detection(truth, k)] for k in range(len(truth.t_s))])
    return bag, landmarks, truth


@pytest.fixture(scope="module")
def head_recording(tmp_path_factory: pytest.TempPathFactory):
    return _recording(tmp_path_factory.mktemp("head"), "head", HeadMotionConfig())


@pytest.fixture(scope="module")
def still_recording(tmp_path_factory: pytest.TempPathFactory):
    return _recording(tmp_path_factory.mktemp("still"), "still", None)


def test_per_frame_pose_of_a_moving_camera(head_recording) -> None:
    """Measured: the board in 13 of 13 frames with OpenCV 4.13, 10 of 13 with OpenCV 4.14 (whose
    ArUco detector drops the most tilted views), median 0.89 mm / 0.074° from the renderer's pose
    (the issue asks ≤ 5 mm / 0.5°); bounds: 9 of 13 frames, 1.8 mm, 0.15°."""
    bag, _, truth = head_recording
    with open_recording(bag) as recording:
        obs = observe_camera_poses(recording, MarkerConfig(), recording.color_fps, progress=False)
    assert obs.found.sum() >= 9
    f = obs.found
    dt = np.linalg.norm(obs.T_base_cam[f, :3, 3] - truth.T_base_cam_frames[f, :3, 3], axis=1) * 1e3
    dr = np.degrees(rotation_angle_rad(obs.T_base_cam[f, :3, :3], truth.T_base_cam_frames[f, :3, :3]))
    assert np.median(dt) < 1.8 and np.median(dr) < 0.15, (np.median(dt), np.median(dr))
    assert (obs.depth_points[f] > 20).all()


def _arm_error(recording, camera: CameraPoseConfig):
    """Mean |q − q_true| over the arm joints (deg) of the converter's trajectory, and the trajectory."""
    bag, landmarks, truth = recording
    config = dataclasses.replace(ConvertConfig(), camera=camera)
    with open_recording(bag) as rec:
        traj = retarget_recording(
            rec, config, rec.color_fps, load_chain(), ReplayDetector(landmarks), progress=False
        )
    assert traj.target_valid.all()
    return float(np.degrees(np.abs(traj.q_rad - truth.q_rad)).mean()), traj


def test_converter_follows_the_moving_camera(head_recording, still_recording) -> None:
    """The same reach seen by a still and by a moving camera, through the converter (rendered depth,
    a perfect detector's pixels and metric hand). Measured mean arm joint error to the script:
    still camera 0.88°, head motion with ``camera.mode: marker`` 1.09° (+0.21°), head motion with one
    fixed (the mean) pose 22.8° (+21.9°). Bounds: marker within 0.5° of still, the fixed pose > 10°
    worse (the issue's 1° criterion is measured on the whole 5 s task by
    ``benchmarks/camera_pose.py``)."""
    still, _ = _arm_error(still_recording, HEAD_CAMERA)
    tracked, traj = _arm_error(head_recording, dataclasses.replace(HEAD_CAMERA, mode="marker"))
    fixed, _ = _arm_error(head_recording, HEAD_CAMERA)
    assert abs(tracked - still) < 0.5 and fixed > still + 10.0, (still, tracked, fixed)
    assert traj.camera_pose_valid.all() and np.isfinite(traj.T_base_cam).all()


def test_no_board_is_a_conversion_error_naming_the_recording(tmp_path: Path) -> None:
    bag = tmp_path / "no_board.bag"
    write_sample_recording(bag, SampleConfig(duration_s=0.4, fps=5.0))
    with (
        open_recording(bag) as recording,
        pytest.raises(MarkerNotFoundError, match=r"no_board\.bag.*not found"),
    ):
        observe_camera_poses(recording, MarkerConfig(), recording.color_fps, progress=False)


def test_robust_mean_ignores_a_wrong_frame() -> None:
    """Nine frames scattered by 0.5 mm and one 2 cm off: the mean is that of the nine, the spread theirs."""
    rng = np.random.default_rng(1)
    T = np.repeat(np.eye(4)[None], 10, axis=0)
    T[:, :3, 3] = np.array([0.1, 0.2, 0.5]) + rng.normal(0, 0.0005, (10, 3))
    T[3, :3, 3] += 0.02
    mean = robust_mean_pose(T)
    assert not mean.inliers[3] and mean.inliers.sum() == 9
    np.testing.assert_allclose(mean.T_base_cam.t_m, np.delete(T[:, :3, 3], 3, axis=0).mean(axis=0))
    assert mean.spread_mm < 1.5 and mean.spread_deg < 1e-6


def test_dataset_of_a_moving_camera(head_recording, tmp_path: Path) -> None:
    """The whole conversion with ``examples/cameras/head_marker.yaml``: the episode's npz holds each
    frame's camera pose, camera.json the mean pose (measured 0.32 mm from the renderer's mean over
    these frames; bound 0.7 mm), the quality report no frame held for want of a camera pose."""
    from lerobot_handshadow.camera.model import load_camera_model
    from lerobot_handshadow.convert.config import load_config
    from lerobot_handshadow.convert.pipeline import convert_recordings
    from lerobot_handshadow.convert.retarget.trajectory import Trajectory

    bag, landmarks, truth = head_recording
    config = load_config(Path(__file__).resolve().parents[3] / "examples" / "cameras" / "head_marker.yaml")
    root = tmp_path / "dataset"
    result = convert_recordings(
        [bag], "local/head", root, config, detector=ReplayDetector(landmarks), progress=False
    )
    meta = root / "meta" / "handshadow"
    traj = Trajectory.load(meta / "episode_000000.npz")
    assert traj.T_base_cam.shape == (len(truth.t_s), 4, 4) and traj.camera_pose_valid.all()
    mean_true = truth.T_base_cam_frames[:, :3, 3].mean(axis=0)
    camera = load_camera_model(meta / "camera.json")
    assert np.linalg.norm(camera.T_base_cam.t_m - mean_true) < 0.0007
    assert result.reports[0].frames_by_reason["no camera pose"] == 0
