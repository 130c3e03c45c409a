"""The examples in ``examples/`` run as a user runs them (real subprocesses) and say what they claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.config import load_config

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(*args: str) -> str:
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


@pytest.fixture(scope="module")
def example_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("examples") / "dataset"
    out = _run(str(EXAMPLES / "convert_with_camera_pose.py"), "--sample", "--root", str(root))
    assert f"dataset written to {root}" in out
    return root


def test_convert_with_a_custom_camera_pose(example_dataset: Path) -> None:
    """The example's look-at pose is the paper's stand, so the sample converts with targets."""
    saved = (example_dataset / "meta" / "handshadow" / "config.yaml").read_text()
    assert "position_m:" in saved and "0.475" in saved


def test_read_an_episode(example_dataset: Path) -> None:
    out = _run(str(EXAMPLES / "read_episode.py"), "--root", str(example_dataset))
    frames = int(re.search(r"episode 0: (\d+) frames at 30 fps", out).group(1))
    assert frames > 30  # a 2 s sample, trimmed to the frames with a hand
    assert re.search(r"gripper\.pos +min +[\d.]+ +max +[\d.]+", out)
    rate = float(re.search(r"valid-target rate ([\d.]+)%", out).group(1))
    assert rate > 50.0


def test_replay_in_sim(example_dataset: Path) -> None:
    """Measured on the 2 s sample: 0.061° median, 0.67° max one frame after each action (the sample's
    fastest wrist moves lag the 240 Hz position control most); bounds at about twice that."""
    out = _run(str(EXAMPLES / "replay_in_sim.py"), "--root", str(example_dataset))
    found = re.search(r"within ([\d.]+)° \(median\), ([\d.]+)° \(max\)", out)
    median_deg, max_deg = float(found.group(1)), float(found.group(2))
    assert median_deg < 0.15 and max_deg < 1.5


def test_glasses_camera_config_looks_down_at_the_workspace() -> None:
    config = load_config(EXAMPLES / "cameras" / "glasses_realsense.yaml")
    T = camera_to_base(config.camera)
    optical_axis = T.R[:, 2]
    assert np.allclose(T.t_m, [-0.35, 0.05, 0.55])
    assert optical_axis[0] > 0.5 and optical_axis[2] < -0.5  # forward and down
    assert T.R[2, 1] < -0.5  # image down (y_cam) points down in the world
