"""End to end against references outside the converter: LeRobot's own normalisation for the units,
and a hand hidden longer than the bridging limit for the hold rule.

* Units: the written actions are what LeRobot's ``FeetechMotorsBus._normalize`` reads from servos
  standing at the trajectory's joint angles (``tests/lerobot_units.py``), not our
  ``joints_to_action``.
* Gaps: the ground-truth recording with the hand missing from the replay file for 9 frames at
  15 fps (0.6 s, twice ``gaps.bridging.max_gap_s`` = 0.3 s): those frames are neither bridged nor
  dropped, their actions equal the last action before the gap, and the quality report counts them
  as held.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot_units import lerobot_actions

from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector
from lerobot_handshadow.convert.pipeline import convert_recordings
from lerobot_handshadow.convert.retarget.trajectory import Trajectory
from lerobot_handshadow.convert.sample.builtin import SampleConfig

FPS = 15.0
GAP = tuple(range(20, 29))
"""Frames without a hand: 9 frames = 0.6 s at 15 fps."""


def _actions(root: Path, repo_id: str) -> tuple[np.ndarray, np.ndarray]:
    table = LeRobotDataset(repo_id, root=root).hf_dataset.with_format("numpy")
    return np.asarray(table["action"], np.float64), np.asarray(table["frame_index"])


def test_written_actions_are_lerobots_reading_of_the_joint_angles(converted_dataset) -> None:
    """Dataset actions vs LeRobot's normalisation of the trajectory's own joint angles: the ticks are
    rounded to whole steps, so up to half a step apart (0.044°; gripper 0.04): bound 0.1."""
    traj = converted_dataset.trajectory
    action, _ = _actions(converted_dataset.root, converted_dataset.repo_id)
    expected = lerobot_actions(traj.q_rad, traj.gripper_rad)[traj.keep]
    np.testing.assert_allclose(action, expected, atol=0.1)


@pytest.fixture(scope="module")
def long_gap(tmp_path_factory: pytest.TempPathFactory):
    from synthetic_recordings import write_ground_truth_recording

    work = tmp_path_factory.mktemp("long_gap")
    bag, landmarks, root = work / "gap.bag", work / "gap.landmarks.json", work / "dataset"
    write_ground_truth_recording(bag, landmarks, SampleConfig(duration_s=3.0, fps=FPS), drop_frames=GAP)
    config = ConvertConfig()
    assert len(GAP) / FPS >= 2 * config.gaps.bridging.max_gap_s  # longer than the bridging limit
    (report,) = convert_recordings(
        [bag], "local/long_gap", root, config, detector=ReplayDetector(landmarks), progress=False
    ).reports
    return root, report, Trajectory.load(root / "meta" / "handshadow" / "episode_000000.npz")


def test_a_gap_longer_than_the_bridging_limit_holds_the_last_action(long_gap) -> None:
    root, report, traj = long_gap
    action, frame_index = _actions(root, "local/long_gap")
    gap = np.array(GAP)
    assert traj.keep[gap].all() and not traj.bridged[gap].any(), "interior gap frames are kept, not bridged"
    assert (
        not traj.target_valid[gap].any() and traj.target_valid[gap[0] - 1] and traj.target_valid[gap[-1] + 1]
    )
    row = {int(f): k for k, f in enumerate(frame_index)}
    first = np.flatnonzero(traj.keep)[0]  # dataset frame k = recording frame first + k
    before, inside = action[row[gap[0] - 1 - first]], action[[row[g - first] for g in gap]]
    np.testing.assert_array_equal(inside, np.repeat(before[None], len(gap), axis=0))  # held, bit for bit
    after = action[row[gap[-1] + 1 - first]]
    assert np.abs(after - before).max() > 0.5, "the hand moved during the gap: the action moves on after it"
    assert report.held_frames == len(GAP) and report.bridged_frames == 0
    saved = json.loads((root / "meta" / "handshadow" / "quality.json").read_text())
    assert saved[0]["held_frames"] == len(GAP)
