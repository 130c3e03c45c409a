"""A moving camera's per-frame pose ``T_base_cam(t)``: the board's raw poses filtered over time.

The raw per-frame poses (:func:`~lerobot_handshadow.convert.camera_pose.track.observe_camera_poses`)
are written as 6 numbers per frame — the position (m) and the rotation vector (rad) of the
rotation relative to their chordal mean (head motion stays far from the ±180° wrap) — then short
losses of the board are bridged with the hand's gap length rule (:mod:`.gaps`,
``gaps.bridging.max_gap_s``; cubic Hermite by default, ``camera_motion.bridging_method``) and
the track is smoothed (:mod:`.filters`, ``camera_motion.smoothing``). Frames still without a pose
(the board lost for longer) are invalid: the retargeting treats them like frames without a hand.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from lerobot_handshadow.convert.camera_pose.track import CameraPoseObservations, chordal_mean
from lerobot_handshadow.convert.retarget.filters import SmoothingConfig, smooth
from lerobot_handshadow.convert.retarget.gaps import GapBridgingConfig, InterpolationMethod, bridge_gaps
from lerobot_handshadow.types import RigidTransform


@dataclass
class CameraMotionConfig:
    """Temporal filtering of a moving camera's per-frame poses (``camera.mode: marker``)."""

    smoothing: SmoothingConfig = field(default_factory=lambda: SmoothingConfig(cutoff_hz=6.0))
    """Applied to position and rotation vector; the zero-lag 6 Hz default passes head motion
    (≤ 2 Hz) within 0.1 % and takes off part of the per-frame detection jitter."""
    bridging_method: InterpolationMethod = "hermite"
    """How a short loss of the board is bridged (its longest length is the hand's
    ``gaps.bridging.max_gap_s``): ``hermite`` follows a turning head (a 0.2 s loss in a 0.6 Hz,
    ±15° turn: ≈ 0.3° worst error, ``linear`` ≈ 1.7°)."""

    def __post_init__(self) -> None:
        if self.bridging_method not in ("linear", "hermite"):
            raise ValueError(
                f"camera_motion.bridging_method must be 'linear' or 'hermite', got {self.bridging_method!r}"
            )


@dataclass
class CameraPoseTrack:
    """``T_base_cam`` per frame (T frames)."""

    T_base_cam: np.ndarray
    """(T, 4, 4) camera optical frame → base, NaN where invalid."""
    valid: np.ndarray
    """(T,) bool: the frame has a pose (measured or bridged)."""
    bridged: np.ndarray
    """(T,) bool: the pose was interpolated across a short loss of the board."""

    @staticmethod
    def still(T_base_cam: RigidTransform, n_frames: int) -> CameraPoseTrack:
        """A camera that does not move."""
        return CameraPoseTrack(
            np.repeat(T_base_cam.matrix[None], n_frames, axis=0),
            np.ones(n_frames, bool),
            np.zeros(n_frames, bool),
        )

    def apply(self, p_cam_m: np.ndarray) -> np.ndarray:
        """(T, N, 3) camera-frame points of each frame → base frame (NaN in invalid frames)."""
        R, t = self.T_base_cam[:, :3, :3], self.T_base_cam[:, :3, 3]
        return np.einsum("tij,tnj->tni", R, p_cam_m) + t[:, None, :]

    def mean(self) -> RigidTransform:
        """The pose averaged over the valid frames (chordal mean rotation, mean position)."""
        T = self.T_base_cam[self.valid]
        return RigidTransform(chordal_mean(T[:, :3, :3]), T[:, :3, 3].mean(axis=0))


def _rotvec(R: np.ndarray) -> np.ndarray:
    return np.stack([cv2.Rodrigues(r)[0].ravel() for r in R]) if len(R) else np.zeros((0, 3))


def filter_camera_poses(
    observations: CameraPoseObservations, bridging: GapBridgingConfig, config: CameraMotionConfig
) -> CameraPoseTrack:
    """Bridge short losses, then smooth the raw per-frame poses (see the module docstring)."""
    found = observations.found
    T = observations.T_base_cam
    n = len(found)
    R_ref = chordal_mean(T[found, :3, :3])
    x = np.full((n, 6), np.nan)
    x[found, :3] = T[found, :3, 3]
    x[found, 3:] = _rotvec(np.einsum("ji,tjk->tik", R_ref, T[found, :3, :3]))
    x_bridged, bridged = bridge_gaps(observations.t_s, x, found, bridging.max_gap_s, config.bridging_method)
    valid = found | bridged
    x_smooth = smooth(x_bridged, valid, observations.t_s, config.smoothing)
    out = np.full((n, 4, 4), np.nan)
    idx = np.flatnonzero(valid)
    out[idx] = np.eye(4)
    out[idx, :3, 3] = x_smooth[idx, :3]
    rel = np.stack([cv2.Rodrigues(v)[0] for v in x_smooth[idx, 3:]]) if len(idx) else np.zeros((0, 3, 3))
    out[idx, :3, :3] = R_ref @ rel
    return CameraPoseTrack(out, valid, bridged)
