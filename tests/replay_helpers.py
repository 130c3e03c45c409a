"""Test helpers: build small real LeRobotDatasets shaped like the converter's output.

A converted dataset is LeRobotDataset v3.0, ``action`` and ``observation.state`` float32 (6,)
named ``ACTION_NAMES`` in follower units (degrees, gripper 0–100), one egocentric video.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets import LeRobotDataset

from lerobot_handshadow.robot.so101 import ACTION_NAMES, joints_to_action

IMAGE_KEY = "observation.images.egocentric"


def dataset_columns(root: Path, repo_id: str) -> tuple[LeRobotDataset, np.ndarray, np.ndarray]:
    """The dataset at ``root`` as LeRobot opens it, with its ``action`` and ``observation.state``
    columns (N, 6) float64, read through its own table."""
    dataset = LeRobotDataset(repo_id, root=root, download_videos=False)
    table = dataset.hf_dataset.with_format("numpy")
    return (
        dataset,
        np.asarray(table["action"], np.float64),
        np.asarray(table["observation.state"], np.float64),
    )


def smooth_trajectory(n_frames: int, fps: int, phase_rad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth in-limits joint trajectory: arm ``q_rad`` (n, 5) and ``gripper_rad`` (n,).

    Peak speeds: 72 °/s (wrist roll), 60 gripper units/s.
    """
    t_s = np.arange(n_frames) / fps
    amplitude_rad = np.array([0.5, 0.35, 0.4, 0.45, 0.8])
    offset_rad = np.array([0.2, -0.3, 0.5, 0.3, -0.2])
    q_rad = offset_rad + amplitude_rad * np.sin(2 * np.pi * 0.25 * t_s[:, None] + phase_rad + np.arange(5))
    gripper_rad = 0.8 + 0.6 * np.sin(2 * np.pi * 0.3 * t_s + phase_rad)
    return q_rad, gripper_rad


def make_source_dataset(
    root: Path,
    episode_frames: tuple[int, ...] = (30,),
    fps: int = 30,
    robot_type: str = "so_follower",
    image_hw: tuple[int, int] | None = (48, 64),
    action_names: tuple[str, ...] = ACTION_NAMES,
    repo_id: str = "local/handshadow_source",
    actions: list[np.ndarray] | None = None,
) -> list[np.ndarray]:
    """Write a converted-style dataset at ``root``; returns each episode's (n, 6) float32 actions.

    ``actions`` (one (n, 6) array per episode) replaces the smooth trajectories of ``episode_frames``;
    ``image_hw=None`` leaves the video out (faster, for tests that only read actions).
    """
    vector = {"dtype": "float32", "shape": (len(action_names),), "names": list(action_names)}
    features = {"action": vector, "observation.state": vector}
    if image_hw is not None:
        features[IMAGE_KEY] = {
            "dtype": "video",
            "shape": (*image_hw, 3),
            "names": ["height", "width", "channels"],
        }
    if actions is None:
        actions = [
            joints_to_action(*smooth_trajectory(n, fps, phase_rad=1.3 * e))
            for e, n in enumerate(episode_frames)
        ]
    dataset = LeRobotDataset.create(
        repo_id, fps, features, root=root, robot_type=robot_type, use_videos=image_hw is not None
    )
    episodes = [np.asarray(a, dtype=np.float32) for a in actions]
    for episode in episodes:
        n = len(episode)
        for k in range(n):
            frame = {"action": episode[k], "observation.state": episode[k], "task": "replay"}
            if image_hw is not None:
                image = np.zeros((*image_hw, 3), dtype=np.uint8)
                image[..., 0] = (255 * k) // max(n - 1, 1)
                image[:, : (image_hw[1] * (k + 1)) // n, 1] = 200
                frame[IMAGE_KEY] = image
            dataset.add_frame(frame)
        dataset.save_episode()
    dataset.finalize()
    return episodes
