"""Per-frame result of retargeting one recording, saved beside the dataset for previews and audits."""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

FRAME_REASONS = (
    "target", "no detection", "rejected by selection", "no depth at the hand", "lift fit rejected",
    "degenerate frame", "landmarks missing", "below the floor", "unreachable", "no camera pose",
)
"""``Trajectory.frame_reason`` values: the frame had a target as asked; or why it had none (no hand
detected; detected but not the followed one; too little depth at the hand; the lift's fit rejected;
the hand frame degenerate; thumb/index knuckles missing); or its target was changed (raised to the
IK's floor; not reachable, moved to the nearest reachable point); or a moving camera
(``camera.mode: marker``) had no pose (the marker board lost for longer than the gaps bridge)."""


@dataclass
class Trajectory:
    """T frames on the recording's constant-rate timeline. NaN marks missing values.

    Frames: ``cam`` = colour camera optical frame, ``base`` = SO-101 base_link; metres, radians.
    """

    t_s: np.ndarray
    """(T,) timeline time ``index / fps``."""
    t_color_s: np.ndarray
    """(T,) capture time of the colour image used for the frame."""
    t_depth_s: np.ndarray
    """(T,) capture time of the depth image paired with it."""
    uv_px: np.ndarray
    """(T, 21, 2) detected pixel landmarks of the followed hand."""
    detected: np.ndarray
    """(T,) bool: the followed hand was detected."""
    p_cam_m: np.ndarray
    """(T, 21, 3) deprojected landmarks, before bridging and smoothing."""
    hand_accepted: np.ndarray
    """(T,) bool: enough landmarks had valid depth (the paper's 50 % rule)."""
    p_base_m: np.ndarray
    """(T, 21, 3) bridged + smoothed landmarks in the base frame."""
    bridged: np.ndarray
    """(T,) bool: the frame's hand was interpolated across a short gap."""
    target_pose_base: np.ndarray
    """(T, 4, 4) requested ``gripper_frame_link`` pose."""
    target_valid: np.ndarray
    """(T,) bool: a gripper target exists for the frame."""
    q_ik_rad: np.ndarray
    """(T, 5) IK solution per frame before joint smoothing."""
    gripper_raw_rad: np.ndarray
    """(T,) gripper joint angle before smoothing."""
    ik_position_error_m: np.ndarray
    """(T,) ``‖FK(q_ik) − target‖`` position."""
    ik_orientation_error_rad: np.ndarray
    """(T,) rotation angle between FK(q_ik) and the target."""
    ik_reachable: np.ndarray
    """(T,) bool: the target was reachable (not moved to the nearest reachable point)."""
    q_rad: np.ndarray
    """(T, 5) final arm joints (smoothed; long gaps hold the last value)."""
    gripper_rad: np.ndarray
    """(T,) final gripper joint angle."""
    action: np.ndarray
    """(T, 6) follower action (``so101_follower`` units)."""
    keep: np.ndarray
    """(T,) bool: frame is written to the episode (leading/trailing frames without a hand trimmed)."""
    lift_status: np.ndarray | None = None
    """(T,) int8 ``lift.LiftStatus`` of each frame (None in files written before the lift stage)."""
    lift_consistent: np.ndarray | None = None
    """(T, 21) bool: the landmark's measured depth agreed with the fitted hand."""
    lift_residual_m: np.ndarray | None = None
    """(T, 21) measured − fitted depth of each landmark centre (m), NaN without depth or fit."""
    target_path: np.ndarray | None = None
    """(T,) int8 index into ``hand_pose.TARGET_PATHS`` (how the hand frame was built; 0 = no target)."""
    frame_reason: np.ndarray | None = None
    """(T,) int8 index into :data:`FRAME_REASONS`."""
    T_base_cam: np.ndarray | None = None
    """(T, 4, 4) the camera's pose used in each frame (constant for a fixed camera; NaN where a
    moving camera had no pose)."""
    camera_pose_valid: np.ndarray | None = None
    """(T,) bool: the frame had a camera pose (False: held like a frame without a hand)."""

    @property
    def n_frames(self) -> int:
        return len(self.t_s)

    def save(self, path: Path) -> None:
        arrays = {f.name: getattr(self, f.name) for f in fields(self)}
        np.savez_compressed(path, **{k: v for k, v in arrays.items() if v is not None})

    @classmethod
    def load(cls, path: Path) -> Trajectory:
        """Read a saved trajectory; the optional arrays missing from older files are None."""
        with np.load(path) as data:
            return cls(**{f.name: data[f.name] for f in fields(cls) if f.name in data.files})
