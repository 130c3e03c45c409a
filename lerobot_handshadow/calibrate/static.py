"""A still camera's pose from a recording of the marker board: per-frame poses, robust mean, YAML."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from lerobot_handshadow.convert.camera_pose.marker import MarkerConfig
from lerobot_handshadow.convert.camera_pose.track import MeanPose, observe_camera_poses, robust_mean_pose
from lerobot_handshadow.convert.recording.sources import open_recording

logger = logging.getLogger(__name__)


def calibrate_recording(
    bag: Path, config: MarkerConfig, fps: float | None = None, progress: bool = True
) -> tuple[MeanPose, int, int]:
    """``T_base_cam`` of the still camera that recorded ``bag``: the robust mean over the frames that
    show the board. Returns the pose, the frames with a pose and the frames in the recording."""
    with open_recording(bag) as recording:
        observations = observe_camera_poses(recording, config, fps or recording.color_fps, progress)
    mean = robust_mean_pose(observations.T_base_cam[observations.found])
    return mean, int(observations.found.sum()), len(observations.t_s)


def camera_yaml(mean: MeanPose, bag: Path, frames: int, total: int) -> str:
    """The camera YAML (a ``matrix`` preset, ``configs/cameras`` format) with its provenance."""
    rows = "\n".join(f"  - [{', '.join(f'{v:.9f}' for v in row)}]" for row in mean.T_base_cam.matrix)
    inliers = int(mean.inliers.sum())
    return (
        "# Camera pose T_base_cam (camera optical frame -> SO-101 base frame, metres), estimated by\n"
        f"# python -m lerobot_handshadow.calibrate from {bag}:\n"
        f"# the marker board in {frames} of {total} frames, mean of {inliers} frames; spread (RMS) "
        f"{mean.spread_mm:.2f} mm, {mean.spread_deg:.3f} deg\n"
        f"# (max {mean.max_mm:.2f} mm, {mean.max_deg:.3f} deg).\n"
        "# Use it with  camera: {preset: <this file>}  in the converter's config.\n"
        f"matrix:\n{rows}\n"
    )


def write_camera_yaml(path: Path, mean: MeanPose, bag: Path, frames: int, total: int) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(camera_yaml(mean, bag, frames, total))
    position = np.round(mean.T_base_cam.t_m, 4).tolist()
    logger.info("wrote %s (camera at %s m in the base frame)", path, position)
