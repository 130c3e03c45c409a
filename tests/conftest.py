"""Shared fixtures: the read-only ``../shared`` material (skips cleanly when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_DATASETS_OFFLINE", "1")
os.environ.setdefault("WANDB_MODE", "disabled")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("HANDSHADOW_SHARED", REPO.parent / "shared"))


def _shared_path(relative: str) -> Path:
    path = SHARED / relative
    if not path.exists():
        pytest.skip(f"{path} is absent: the read-only ../shared material is only beside CI checkouts")
    return path


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    return _shared_path(".")


@pytest.fixture(scope="session")
def sdk_bag() -> Path:
    """The real RealSense SDK recording (2 depth frames, 1 colour frame, no hand)."""
    return _shared_path("data/realsense/single_depth_color_640x480.bag")


@pytest.fixture(scope="session")
def hand_video() -> Path:
    """A real right-hand video, 621 frames, 1280×720, 30 fps, no depth."""
    return _shared_path("data/hands/human_hand_video.mp4")


@pytest.fixture(scope="session")
def thumbs_up() -> tuple[Path, Path]:
    """A real thumbs-up photo and MediaPipe's expected landmarks for it."""
    return _shared_path("data/hands/thumbs-up.png"), _shared_path("data/hands/thumbs-up.landmarks.json")


@pytest.fixture(scope="session")
def official_urdf() -> Path:
    """The official SO-101 URDF with its STL meshes."""
    return _shared_path("robots/so101/so101_new_calib.urdf")


@pytest.fixture(scope="session")
def hand_model_path() -> Path:
    """The provisioned MediaPipe hand_landmarker.task (scripts/setup.sh provisions it)."""
    from lerobot_handshadow.convert.hands.hand_model import ensure_hand_model

    return ensure_hand_model()


@pytest.fixture(scope="session")
def converted_dataset(tmp_path_factory: pytest.TempPathFactory):
    """A dataset converted by the real pipeline from a ground-truth recording (15 fps, 640×480).

    Landmarks come from a replay file of the true pixels (the MediaPipe path is tested on the
    real hand video and on the rendered sample); three frames have no hand, to exercise bridging.
    """
    from types import SimpleNamespace

    from synthetic_recordings import write_ground_truth_recording

    from lerobot_handshadow.convert.config import ConvertConfig
    from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector
    from lerobot_handshadow.convert.pipeline import convert_recordings
    from lerobot_handshadow.convert.retarget.trajectory import Trajectory
    from lerobot_handshadow.convert.sample.builtin import SampleConfig

    work = tmp_path_factory.mktemp("converted")
    bag, landmarks, root = work / "gt.bag", work / "gt.landmarks.json", work / "dataset"
    truth = write_ground_truth_recording(
        bag, landmarks, SampleConfig(duration_s=4.0, fps=15.0), drop_frames=(20, 21)
    )
    result = convert_recordings(
        [bag],
        "local/handshadow_gt",
        root,
        ConvertConfig(),
        detector=ReplayDetector(landmarks),
        progress=False,
    )
    trajectory = Trajectory.load(root / "meta" / "handshadow" / "episode_000000.npz")
    return SimpleNamespace(
        root=root,
        repo_id="local/handshadow_gt",
        bag=bag,
        landmarks=landmarks,
        truth=truth,
        trajectory=trajectory,
        reports=result.reports,
        fps=15,
    )
