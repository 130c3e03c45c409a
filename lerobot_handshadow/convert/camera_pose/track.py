"""The camera's pose in every frame of a recording from the marker board, and its robust mean.

:func:`observe_camera_poses` runs the board estimator (:mod:`.marker`) on each frame of the
recording's constant-rate timeline (the same frames as the hand's pass 1), with the depth aligned
to the colour image only in small windows at the detected corners. :func:`robust_mean_pose`
averages the per-frame poses of a still camera: translations by a median-gated mean, rotations by
the chordal L2 mean (SVD projection of the mean matrix) of the inlier frames, and reports the
spread (mm, degrees).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from lerobot_handshadow.convert.camera_pose.marker import BoardEstimator, MarkerConfig, window_depth
from lerobot_handshadow.convert.errors import ConversionError
from lerobot_handshadow.convert.recording.base import Recording
from lerobot_handshadow.types import RigidTransform, rotation_angle_rad

logger = logging.getLogger(__name__)

OUTLIER_MIN_MM = 3.0
OUTLIER_MIN_DEG = 0.3
"""A frame's pose is an outlier of a still camera's when it is farther than max(this, 3 × 1.4826 ×
MAD) from the median position / mean orientation."""


class MarkerNotFoundError(ConversionError):
    """The marker board was not found in a recording."""


@dataclass
class CameraPoseObservations:
    """Per-frame board detections of one recording on its constant-rate timeline (T frames)."""

    t_s: np.ndarray
    """(T,) timeline time."""
    T_base_cam: np.ndarray
    """(T, 4, 4) camera optical frame → base from the board, NaN where none."""
    found: np.ndarray
    """(T,) bool: a pose was estimated."""
    n_corners: np.ndarray
    """(T,) int corners used (0 where none)."""
    reprojection_rms_px: np.ndarray
    """(T,) NaN where none."""
    depth_points: np.ndarray
    """(T,) int depth samples on the board that refined the pose."""


def observe_camera_poses(
    recording: Recording, config: MarkerConfig, fps: float, progress: bool = True
) -> CameraPoseObservations:
    """The board's camera pose in every timeline frame of ``recording``; raises
    :class:`MarkerNotFoundError` (naming the recording) when no frame shows the board."""
    estimator = BoardEstimator(config, recording.color_intrinsics)
    rows: list[tuple] = []
    nan44 = np.full((4, 4), np.nan)
    total = int(recording.duration_s * fps) + 1
    frames = recording.iter_frames(fps=fps, with_depth=config.use_depth, align=False)
    for frame in tqdm(
        frames, total=total, desc=f"marker {recording.path.name}", unit="frame", disable=not progress
    ):
        detection = estimator.detect(frame.color_rgb)
        pose = None
        if detection is not None:
            depth_at = None
            if config.use_depth and frame.depth_raw is not None:
                raw = frame.depth_raw

                def depth_at(uv_px: np.ndarray, raw: np.ndarray = raw) -> np.ndarray:
                    windows = recording.aligner.align_window_stack(raw, uv_px, config.depth_window_px)
                    return window_depth(windows)

            pose = estimator.estimate(detection, depth_at)
        if pose is None:
            rows.append((frame.t_s, nan44, False, 0, np.nan, 0))
        else:
            T = estimator.base_from_board_pose(pose).matrix
            rows.append((frame.t_s, T, True, pose.n_corners, pose.reprojection_rms_px, pose.depth_points))
    if not rows:
        raise MarkerNotFoundError(f"{recording.path}: the recording has no frames on its timeline")
    t_s, T, found, n, rms, depth_n = (np.asarray(c) for c in zip(*rows, strict=True))
    if not found.any():
        raise MarkerNotFoundError(
            f"{recording.path}: the marker board ({config.squares_x}×{config.squares_y} ChArUco, "
            f"{config.dictionary}, {config.square_m * 1e3:g} mm squares) was not found in any of its "
            f"{len(t_s)} frames; check that the print is in view, flat and well lit, and that the "
            "camera.marker settings match the print (python -m lerobot_handshadow.calibrate board prints it)"
        )
    logger.info("%s: marker board found in %d of %d frames", recording.path.name, int(found.sum()), len(t_s))
    return CameraPoseObservations(t_s, T.astype(np.float64), found, n, rms.astype(np.float64), depth_n)


def chordal_mean(R: np.ndarray) -> np.ndarray:
    """The rotation nearest (Frobenius) to the mean of (N, 3, 3) rotations."""
    U, _, Vt = np.linalg.svd(R.mean(axis=0))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


@dataclass(frozen=True)
class MeanPose:
    """A still camera's pose from many frames."""

    T_base_cam: RigidTransform
    inliers: np.ndarray
    """(N,) bool: frames that entered the mean."""
    spread_mm: float
    """RMS distance of the inlier frames' positions from the mean."""
    spread_deg: float
    """RMS angle of the inlier frames' orientations from the mean."""
    max_mm: float
    max_deg: float


def _gate(values: np.ndarray, floor: float) -> np.ndarray:
    mad = float(np.median(np.abs(values - np.median(values))))
    return values <= max(floor, float(np.median(values)) + 3.0 * 1.4826 * mad)


def robust_mean_pose(T_base_cam: np.ndarray) -> MeanPose:
    """Robust mean of (N ≥ 1, 4, 4) poses of one still camera (outlier frames rejected)."""
    t = T_base_cam[:, :3, 3]
    R = T_base_cam[:, :3, :3]
    dist_mm = np.linalg.norm(t - np.median(t, axis=0), axis=1) * 1e3
    ang_deg = np.degrees(rotation_angle_rad(chordal_mean(R), R))
    inliers = _gate(dist_mm, OUTLIER_MIN_MM) & _gate(ang_deg, OUTLIER_MIN_DEG)
    R_mean = chordal_mean(R[inliers])
    t_mean = t[inliers].mean(axis=0)
    d = np.linalg.norm(t[inliers] - t_mean, axis=1) * 1e3
    a = np.degrees(rotation_angle_rad(R_mean, R[inliers]))
    return MeanPose(
        RigidTransform(R_mean, t_mean),
        inliers,
        float(np.sqrt(np.mean(d * d))),
        float(np.sqrt(np.mean(a * a))),
        float(d.max()),
        float(a.max()),
    )
