"""Offline retargeting of a whole hand track: landmarks (camera frame) → follower actions.

Order (each step one stage module): bridge short gaps and smooth each landmark in 3-D in the
camera frame → camera→base transform (a moving camera, ``camera.mode: marker``: each frame's own
transform first, then bridging and smoothing in the base frame; frames without a camera pose
count as frames without a hand) → gripper target pose per frame → IK (warm-started
frame to frame) → gripper angle → joint-space smoothing and velocity limits → gap policy
(long gaps hold the last action; leading/trailing frames without an accepted hand are trimmed) →
follower units.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.lift import LiftStatus
from lerobot_handshadow.convert.observe import HandObservations
from lerobot_handshadow.convert.recording.frame_gate import episode_frames
from lerobot_handshadow.convert.retarget.camera_motion import CameraPoseTrack
from lerobot_handshadow.convert.retarget.filters import smooth
from lerobot_handshadow.convert.retarget.gaps import bridge_gaps
from lerobot_handshadow.convert.retarget.gripper import gripper_angles, opening_angles
from lerobot_handshadow.convert.retarget.hand_pose import gripper_targets_from_landmarks
from lerobot_handshadow.convert.retarget.joint_smoothing import smooth_joints
from lerobot_handshadow.convert.retarget.trajectory import FRAME_REASONS, Trajectory
from lerobot_handshadow.robot.ik import solve_ik_trajectory
from lerobot_handshadow.robot.kinematics import SerialChain
from lerobot_handshadow.robot.so101 import ActionUnits, joints_to_action
from lerobot_handshadow.types import RigidTransform

MIN_LANDMARK_FRACTION = 0.5
"""A bridged frame needs at least this fraction of landmarks, like a detected one (the paper's rule)."""


def bridge_and_smooth_landmarks(
    obs: HandObservations, config: ConvertConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per landmark: bridge short gaps, then smooth, in the camera frame (all landmarks at once).

    Returns ``p_cam_m`` (T, 21, 3), ``landmark_ok`` (T, 21) and ``bridged`` (T,) (frames without
    an accepted hand that now have one).
    """
    valid = obs.landmark_valid & obs.hand_accepted[:, None]
    bridging = config.gaps.bridging
    x, filled = bridge_gaps(obs.t_s, obs.p_cam_m, valid, bridging.max_gap_s, bridging.method)
    ok = valid | filled
    p_cam = smooth(x, ok, obs.t_s, config.landmark_smoothing)
    bridged = ~obs.hand_accepted & (ok.mean(axis=1) >= MIN_LANDMARK_FRACTION)
    ok &= (obs.hand_accepted | bridged)[:, None]
    p_cam[~ok] = np.nan
    return p_cam, ok, bridged


def hold_last(q6: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill frames without a value (``valid`` False) by holding the last valid one (the first for
    leading frames). ``q6`` (T, D); nothing to hold from when no frame is valid."""
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        return q6
    last = np.maximum.accumulate(np.where(valid, np.arange(len(valid)), -1))
    last[last < 0] = idx[0]
    return q6[last]


def frame_reasons(
    obs: HandObservations, target_valid: np.ndarray, degenerate: np.ndarray, below_floor: np.ndarray,
    reachable: np.ndarray, camera_valid: np.ndarray | None = None,
) -> np.ndarray:
    """(T,) int8 index into :data:`FRAME_REASONS` for every frame (first matching reason wins;
    ``camera_valid``: a moving camera's frames with a pose, the others without a target have none)."""
    code = {name: np.int8(k) for k, name in enumerate(FRAME_REASONS)}
    seen = obs.detected if obs.any_detection is None else obs.any_detection | obs.detected
    status = obs.lift_status
    if status is None:
        status = np.where(obs.hand_accepted, LiftStatus.OK, LiftStatus.NO_DEPTH).astype(np.int8)
    reason = np.full(len(target_valid), code["landmarks missing"], dtype=np.int8)
    reason[degenerate] = code["degenerate frame"]
    reason[obs.detected & (status == LiftStatus.REJECTED)] = code["lift fit rejected"]
    no_depth = (status == LiftStatus.NO_DEPTH) | ((status == LiftStatus.NO_SHAPE) & ~obs.hand_accepted)
    reason[obs.detected & no_depth] = code["no depth at the hand"]  # NO_SHAPE: the paper's 50 % rule
    if camera_valid is not None:
        reason[~camera_valid] = code["no camera pose"]
    reason[seen & ~obs.detected] = code["rejected by selection"]
    reason[~seen] = code["no detection"]
    reached = np.where(reachable, code["target"], code["unreachable"])
    has = np.where(below_floor, code["below the floor"], reached)
    return np.where(target_valid, has, reason).astype(np.int8)


def retarget(
    obs: HandObservations,
    config: ConvertConfig,
    chain: SerialChain,
    cam_to_base: RigidTransform | CameraPoseTrack,
    fps: float,
) -> Trajectory:
    """Turn one recording's hand observations into a Trajectory with follower actions.

    ``cam_to_base``: the fixed camera pose, or a moving camera's per-frame poses."""
    if isinstance(cam_to_base, CameraPoseTrack):  # landmarks to the base frame frame by frame first
        camera = cam_to_base
        obs_base = replace(
            obs, p_cam_m=camera.apply(obs.p_cam_m), hand_accepted=obs.hand_accepted & camera.valid
        )
        p_base, ok, bridged = bridge_and_smooth_landmarks(obs_base, config)
        accepted = obs_base.hand_accepted
    else:
        camera = CameraPoseTrack.still(cam_to_base, len(obs.t_s))
        p_cam, ok, bridged = bridge_and_smooth_landmarks(obs, config)
        p_base = cam_to_base.apply(p_cam)
        accepted = obs.hand_accepted
    targets = gripper_targets_from_landmarks(p_base, ok, config.hand_pose)
    T_target, target_valid = targets.T_base_tool, targets.valid
    phi_rad, _ = opening_angles(p_base, ok, config.gripper)
    gripper_raw = gripper_angles(phi_rad, config.gripper)
    ik = solve_ik_trajectory(chain, T_target, target_valid, np.zeros(chain.n_joints), config.ik)
    q6_raw = np.concatenate([ik.q_rad, gripper_raw[:, None]], axis=1)
    q6_raw[~target_valid] = np.nan
    q6_smooth = smooth_joints(q6_raw, target_valid, fps, config.joint_smoothing)
    q6 = hold_last(q6_smooth, target_valid)
    keep = episode_frames(accepted, config.gaps.trim_ends)
    action = joints_to_action(q6[:, :5], q6[:, 5], ActionUnits(config.output.units))
    return Trajectory(
        t_s=obs.t_s,
        t_color_s=obs.t_color_s,
        t_depth_s=obs.t_depth_s,
        uv_px=obs.uv_px,
        detected=obs.detected,
        p_cam_m=obs.p_cam_m,
        hand_accepted=obs.hand_accepted,
        p_base_m=p_base,
        bridged=bridged,
        target_pose_base=T_target,
        target_valid=target_valid,
        q_ik_rad=ik.q_rad,
        gripper_raw_rad=gripper_raw,
        ik_position_error_m=ik.position_error_m,
        ik_orientation_error_rad=ik.orientation_error_rad,
        ik_reachable=ik.reachable,
        q_rad=q6[:, :5],
        gripper_rad=q6[:, 5],
        action=action,
        keep=keep,
        lift_status=obs.lift_status,
        lift_consistent=obs.lift_consistent,
        lift_residual_m=obs.lift_residual_m,
        target_path=targets.path,
        frame_reason=frame_reasons(obs, target_valid, targets.degenerate & ~target_valid, ik.clamped_to_floor,
                                   ik.reachable, camera.valid),
        T_base_cam=camera.T_base_cam,
        camera_pose_valid=camera.valid,
    )
