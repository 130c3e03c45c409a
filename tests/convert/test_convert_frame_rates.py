"""Every RealSense frame rate through the CLI with the default configuration, and the warning when
a recording's frame times disagree with the rate its stream declares."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import write_recording
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from synthetic_recordings import write_ground_truth_recording

from lerobot_handshadow.convert.__main__ import main
from lerobot_handshadow.convert.pipeline import _warn_if_rate_disagrees
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.retarget.filters import _note_lowered_cutoff
from lerobot_handshadow.convert.sample.builtin import SampleConfig
from lerobot_handshadow.robot.so101 import joints_to_action

DURATION_S = 2.0


def _small_config(fps: float) -> SampleConfig:
    """The scripted pick-and-place in 2 s, at 160×120 (a D435's field of view)."""
    return SampleConfig(
        duration_s=DURATION_S, fps=fps, width=160, height=120, fx=154.0, fy=154.0, cx=79.5, cy=59.5
    )


@pytest.mark.parametrize("fps", [6, 15, 30, 60])
def test_cli_converts_at_every_camera_rate(
    fps: int, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Actions against the scripted truth. Measured, median |action − truth| (worst arm joint, °;
    gripper, 0-100 units): 6 fps 2.66, 2.9 (13 frames for the whole pick-and-place, smoothed at
    2.4 Hz); 15 fps 0.71, 4.9; 30 fps 0.85, 3.2; 60 fps 0.84, 3.4. Bounds ~2x."""
    bag, landmarks, root = tmp_path / "gt.bag", tmp_path / "gt.landmarks.json", tmp_path / "ds"
    truth = write_ground_truth_recording(bag, landmarks, _small_config(fps))
    _note_lowered_cutoff.cache_clear()
    caplog.set_level(logging.INFO)
    args = ["--bag", str(bag), "--landmarks", str(landmarks), "--repo-id", "t/fps", "--root", str(root)]
    assert main([*args, "--no-progress"]) == 0
    messages = [r.getMessage() for r in caplog.records]
    assert not [m for m in messages if "declares" in m]  # the frame times agree with the stream
    lowered = [m for m in messages if "smoothing cutoff" in m]
    if fps == 6:  # both default cutoffs (6 Hz landmarks, 4 Hz joints) are above 0.8 × 3 Hz
        assert len(lowered) == 2 and all("using 2.4 Hz" in m for m in lowered), lowered
    else:
        assert not lowered
    dataset = LeRobotDataset("t/fps", root=root)
    assert dataset.meta.fps == fps
    action = np.asarray(dataset.hf_dataset.with_format("numpy")["action"], np.float64)
    expected = joints_to_action(truth.q_rad, truth.gripper_rad)
    assert len(action) >= 0.9 * len(expected)
    error = np.abs(action - expected[: len(action)])
    assert np.median(error[:, :5], axis=0).max() < (5.5 if fps == 6 else 1.8), np.median(error, axis=0)
    assert np.median(error[:, 5]) < 10.0


def test_frame_times_that_disagree_with_the_declared_rate_are_one_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A bag whose stream says 6 fps holding 84 frames at 30 fps: a 6 fps timeline keeps 18."""
    t_s = np.arange(84) / 30
    bag = write_recording(tmp_path / "says6.bag", t_s, t_s, fps=6)
    with open_recording(bag) as rec:
        assert rec.color_fps == 6.0 and rec.measured_color_fps == pytest.approx(30.0, rel=1e-6)
        caplog.set_level(logging.WARNING)
        _warn_if_rate_disagrees(rec, 6.0)
        (warning,) = [r.getMessage() for r in caplog.records]
        assert "declares 6 fps" in warning and "33.3 ms apart (30 fps)" in warning, warning
        assert "keeps about 18 of its 84 frames" in warning and "--fps 30" in warning, warning
        assert rec.timeline().n_output_frames == 18
        caplog.clear()
        _warn_if_rate_disagrees(rec, 30.0)  # still wrong in the file: said once per conversion
        assert len(caplog.records) == 1
    agree = write_recording(
        tmp_path / "agrees.bag", t_s + np.random.default_rng(0).uniform(0, 4e-3, 84), t_s, fps=30
    )
    with open_recording(agree) as rec:
        caplog.clear()
        _warn_if_rate_disagrees(rec, 30.0)  # jitter of 4 ms is not a disagreement
        assert not caplog.records
