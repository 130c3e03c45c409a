"""LeRobot's own readers and tools on a converted dataset: torchcodec decoding (system FFmpeg),
``StreamingLeRobotDataset``, ``lerobot-info`` and ``lerobot-edit-dataset``'s ``info``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

IMAGE = "observation.images.egocentric"


def test_lerobot_info_finds_ffmpeg_and_torchcodec() -> None:
    """The set-up leaves a machine where LeRobot's decoder loads: ``lerobot-info`` exits 0 and
    reports the system FFmpeg and a torchcodec version (N/A or a traceback without FFmpeg)."""
    proc = subprocess.run(
        [str(Path(sys.executable).with_name("lerobot-info"))], capture_output=True, text=True, timeout=300,
        stdin=subprocess.DEVNULL, env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = dict(line[2:].split(": ", 1) for line in proc.stdout.splitlines() if line.startswith("- "))
    assert info["FFmpeg version"] != "N/A", proc.stdout
    assert info["Torchcodec version"][:1].isdigit(), proc.stdout
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]


def test_torchcodec_decodes_the_dataset_as_pyav_does(converted_dataset) -> None:
    """LeRobot's default decoder (torchcodec) reads our videos: the same frames as PyAV, within
    rounding of the colour conversion (measured: mean |diff| 0.0 on the sample's h264 video, 3 frames)."""
    kwargs = {"repo_id": converted_dataset.repo_id, "root": converted_dataset.root}
    torchcodec = LeRobotDataset(**kwargs, video_backend="torchcodec")
    pyav = LeRobotDataset(**kwargs, video_backend="pyav")
    for index in (0, len(pyav) // 2, len(pyav) - 1):
        a, b = torchcodec[index][IMAGE].numpy(), pyav[index][IMAGE].numpy()
        assert a.shape == b.shape == (3, 480, 640)
        assert np.abs(a - b).mean() < 2 / 255


def test_streaming_lerobot_dataset_reads_every_frame(converted_dataset) -> None:
    from lerobot.datasets.streaming_dataset import StreamingLeRobotDataset

    stream = StreamingLeRobotDataset(converted_dataset.repo_id, root=converted_dataset.root, shuffle=False)
    frames = list(stream)
    reference = LeRobotDataset(converted_dataset.repo_id, root=converted_dataset.root)
    assert len(frames) == len(reference)
    by_index = {int(f["index"]): f for f in frames}
    assert sorted(by_index) == list(range(len(reference)))
    middle = len(reference) // 2
    np.testing.assert_allclose(by_index[middle]["action"].numpy(), reference[middle]["action"].numpy())
    assert tuple(by_index[middle][IMAGE].shape) == (3, 480, 640)
    assert np.abs(by_index[middle][IMAGE].numpy() - reference[middle][IMAGE].numpy()).mean() < 2 / 255


def test_lerobot_edit_dataset_info_describes_the_dataset(converted_dataset) -> None:
    """``lerobot-edit-dataset --operation.type=info`` loads the dataset with LeRobot's default decoder:
    exit 0, our counts, and no torchcodec traceback (about 105 lines of it without FFmpeg)."""
    proc = subprocess.run(
        [str(Path(sys.executable).with_name("lerobot-edit-dataset")),
         f"--repo_id={converted_dataset.repo_id}", f"--root={converted_dataset.root}",
         "--operation.type=info", "--operation.show_features=true"],
        capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    frames = int(converted_dataset.trajectory.keep.sum())
    assert "Total episode: 1" in proc.stdout
    assert f"Total frame(Actual Count): {frames}({frames})" in proc.stdout
    assert f'"{IMAGE}"' in proc.stdout and "Traceback" not in proc.stderr, proc.stderr[-3000:]
