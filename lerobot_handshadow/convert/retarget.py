"""Offline retargeting of a whole hand track: landmarks (camera frame) → follower actions.

Order (each step one stage module): bridge short gaps and smooth each landmark in 3-D in the
camera frame → camera→base transform → gripper target pose per frame → IK (warm-started
frame to frame) → gripper angle → joint-space smoothing and velocity limits → gap policy
(long gaps hold the last action; leading/trailing frames without a target are trimmed) →
follower units.
"""

from __future__ import annotations

import numpy as np

from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.filters import smooth
from lerobot_handshadow.convert.gaps import bridge_gaps
from lerobot_handshadow.convert.gripper import GripperEstimator
from lerobot_handshadow.convert.hand_pose import gripper_target_from_landmarks
from lerobot_handshadow.convert.joint_smoothing import smooth_joints
from lerobot_handshadow.convert.observe import HandObservations
from lerobot_handshadow.convert.trajectory import Trajectory
from lerobot_handshadow.robot.ik import solve_ik_trajectory
from lerobot_handshadow.robot.kinematics import SerialChain
from lerobot_handshadow.robot.so101 import ActionUnits, joints_to_action
from lerobot_handshadow.types import NUM_LANDMARKS, RigidTransform

MIN_LANDMARK_FRACTION = 0.5
"""A bridged frame needs at least this fraction of landmarks, like a detected one (the paper's rule)."""


def bridge_and_smooth_landmarks(
    obs: HandObservations, config: ConvertConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per landmark: bridge short gaps, then smooth, in the camera frame.

    Returns ``p_cam_m`` (T, 21, 3), ``landmark_ok`` (T, 21) and ``bridged`` (T,) (frames without
    an accepted hand that now have one).
    """
    valid = obs.landmark_valid & obs.hand_accepted[:, None]
    p_cam = np.full_like(obs.p_cam_m, np.nan)
    ok = np.zeros_like(valid)
    bridging = config.gaps.bridging
    for j in range(NUM_LANDMARKS):
        x_j, filled_j = bridge_gaps(
            obs.t_s, obs.p_cam_m[:, j], valid[:, j], bridging.max_gap_s, bridging.method
        )
        ok[:, j] = valid[:, j] | filled_j
        p_cam[:, j] = smooth(x_j, ok[:, j], obs.t_s, config.landmark_smoothing)
    bridged = ~obs.hand_accepted & (ok.mean(axis=1) >= MIN_LANDMARK_FRACTION)
    ok &= (obs.hand_accepted | bridged)[:, None]
    p_cam[~ok] = np.nan
    return p_cam, ok, bridged


def hold_and_trim(q6: np.ndarray, valid: np.ndarray, trim_ends: bool) -> tuple[np.ndarray, np.ndarray]:
    """Fill frames without a value by holding the last valid one (the first for leading frames).

    Returns the filled (T, D) array and ``keep`` (T,): all frames, or with ``trim_ends`` only those
    from the first to the last valid frame.
    """
    idx = np.flatnonzero(valid)
    keep = np.zeros(len(valid), dtype=bool)
    if len(idx) == 0:
        return q6, keep
    last = np.maximum.accumulate(np.where(valid, np.arange(len(valid)), -1))
    last[last < 0] = idx[0]
    if trim_ends:
        keep[idx[0] : idx[-1] + 1] = True
    else:
        keep[:] = True
    return q6[last], keep


def retarget(
    obs: HandObservations, config: ConvertConfig, chain: SerialChain, cam_to_base: RigidTransform, fps: float
) -> Trajectory:
    """Turn one recording's hand observations into a Trajectory with follower actions."""
    n = len(obs.t_s)
    p_cam, ok, bridged = bridge_and_smooth_landmarks(obs, config)
    p_base = cam_to_base.apply(p_cam)

    T_target = np.full((n, 4, 4), np.nan)
    target_valid = np.zeros(n, dtype=bool)
    gripper_raw = np.full(n, np.nan)
    estimator = GripperEstimator(config.gripper)
    for t in range(n):
        has_hand = bool(ok[t].any())
        target = gripper_target_from_landmarks(p_base[t], ok[t], config.hand_pose) if has_hand else None
        if target is not None:
            T_target[t], target_valid[t] = target.T_base_tool, True
        estimate = estimator.update(p_base[t] if has_hand else None, ok[t] if has_hand else None)
        gripper_raw[t] = estimate.angle_rad

    ik = solve_ik_trajectory(chain, T_target, target_valid, np.zeros(chain.n_joints), config.ik)
    q6_raw = np.concatenate([ik.q_rad, gripper_raw[:, None]], axis=1)
    q6_raw[~target_valid] = np.nan
    q6_smooth = smooth_joints(q6_raw, target_valid, fps, config.joint_smoothing)
    q6, keep = hold_and_trim(q6_smooth, target_valid, config.gaps.trim_ends)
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
    )
