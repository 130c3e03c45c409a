"""The other recording formats through the CLI and the unchanged pipeline: the scripted
ground-truth recording as a ROS 2 MCAP bag and as a frame folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from rgbd_sources import write_frame_folder, write_ros2_recording
from synthetic_recordings import write_ground_truth_recording

from lerobot_handshadow.convert.__main__ import main
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.sample.builtin import SampleConfig
from lerobot_handshadow.robot.so101 import joints_to_action

FPS = 15
CONFIG = SampleConfig(duration_s=2.0, fps=FPS, width=160, height=120, fx=154.0, fy=154.0, cx=79.5, cy=59.5)


@pytest.fixture(scope="module")
def ground_truth(tmp_path_factory: pytest.TempPathFactory):
    work = tmp_path_factory.mktemp("sources")
    bag, landmarks = work / "gt.bag", work / "gt.landmarks.json"
    truth = write_ground_truth_recording(bag, landmarks, CONFIG)
    with open_recording(bag) as rec:
        frames = [(f.t_color_s, f.color_rgb, f.t_depth_s, f.depth_raw) for f in rec.iter_frames(align=False)]
    return landmarks, truth, frames


def _convert(source: Path, landmarks: Path, root: Path, truth) -> np.ndarray:
    args = ["--bag", str(source), "--landmarks", str(landmarks), "--repo-id", "t/src", "--root", str(root)]
    assert main([*args, "--no-progress"]) == 0
    dataset = LeRobotDataset("t/src", root=root)
    assert dataset.meta.fps == FPS
    action = np.asarray(dataset.hf_dataset.with_format("numpy")["action"], np.float64)
    expected = joints_to_action(truth.q_rad, truth.gripper_rad)
    assert len(action) >= 0.9 * len(expected)
    error = np.abs(action - expected[: len(action)])
    return error


def test_ros2_mcap_bag_through_the_cli(ground_truth, tmp_path: Path) -> None:
    """Measured: worst arm joint median |action − truth| 0.705°, gripper 4.92 units: the numbers of
    the same recording as a RealSense .bag (test_convert_frame_rates at 15 fps). Bounds ~2x."""
    landmarks, truth, frames = ground_truth
    intr = CONFIG.intrinsics
    ros2 = write_ros2_recording(
        tmp_path / "gt_ros2",
        intr,
        intr,
        [(100.0 + tc, rgb) for tc, rgb, _, _ in frames],
        [(100.0 + td, raw) for _, _, td, raw in frames],
        storage="mcap",
    )
    error = _convert(ros2, landmarks, tmp_path / "ds", truth)
    assert np.median(error[:, :5], axis=0).max() < 1.8 and np.median(error[:, 5]) < 10.0


def test_frame_folder_through_the_cli(ground_truth, tmp_path: Path) -> None:
    """Measured: 0.705°, 4.92 units, as the .bag and the ROS 2 bag. Bounds ~2x."""
    landmarks, truth, frames = ground_truth
    names = [f"{k:06d}" for k in range(len(frames))]
    folder = write_frame_folder(
        tmp_path / "gt_frames",
        CONFIG.intrinsics,
        [(n, rgb) for n, (_, rgb, _, _) in zip(names, frames, strict=True)],
        [(n, raw) for n, (_, _, _, raw) in zip(names, frames, strict=True)],
        {"fps": FPS, "depth_units_m": CONFIG.depth_units_m},
    )
    error = _convert(folder, landmarks, tmp_path / "ds", truth)
    assert np.median(error[:, :5], axis=0).max() < 1.8 and np.median(error[:, 5]) < 10.0
