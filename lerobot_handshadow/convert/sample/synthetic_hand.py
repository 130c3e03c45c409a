"""A synthetic right (or left) hand whose landmarks ask for a given gripper pose and opening.

The inverse of ``hand_pose`` + ``gripper``, for tests and the built-in sample recording. An
anatomical hand is built in a palm frame (metres; x towards the little finger, y from the wrist
towards the fingers, z out of the back of the hand; right hand): wrist, MCP knuckles, bone lengths
of an adult hand, the index finger and thumb in a pad-to-pad pinch that opens with one posture
parameter ``s ∈ [0, 1]`` (0: tips touching, 1: thumb spread in an "L" with a straight index), the
other three fingers curled beside it. ``s`` is solved for (regula falsi) so that the gripper estimator
reads exactly the requested opening; the hand is then moved rigidly so that its paper hand frame,
mapped through ``hand_pose.R_HAND_TOOL`` and the tool offset, is exactly the requested tool pose.
Because the hand-frame construction commutes with rigid motions the recovery is exact.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lerobot_handshadow.convert.retarget.gripper import GripperConfig, opening_angle, phi_for_angle
from lerobot_handshadow.convert.retarget.hand_pose import HandPoseConfig, hand_frame, hand_tool_rotation
from lerobot_handshadow.types import NUM_LANDMARKS

_ALL_VALID = np.ones(NUM_LANDMARKS, dtype=bool)


@dataclass(frozen=True)
class HandAnatomy:
    """Adult right-hand geometry in the palm frame (m, degrees), MediaPipe landmark layout."""

    mcp_m: tuple[tuple[float, float, float], ...] = (
        (-0.024, 0.088, 0.0), (-0.002, 0.091, 0.002), (0.018, 0.085, 0.0), (0.035, 0.074, -0.004),
    )
    """Index, middle, ring, little finger MCP knuckles."""
    phalanx_m: tuple[tuple[float, float, float], ...] = (
        (0.040, 0.024, 0.020), (0.045, 0.028, 0.021), (0.042, 0.027, 0.020), (0.032, 0.020, 0.018),
    )
    """Proximal, middle, distal phalanx lengths (MCP→PIP→DIP→tip) per finger."""
    spread_deg: tuple[float, ...] = (-6.0, 0.0, 6.0, 13.0)
    """Finger abduction about the palm normal (positive towards the little finger)."""
    flex_pinch_deg: tuple[tuple[float, float, float], ...] = (
        (42.0, 48.0, 14.0), (55.0, 65.0, 30.0), (62.0, 70.0, 34.0), (66.0, 72.0, 34.0),
    )
    """MCP, PIP, DIP flexion with the tips touching (s = 0)."""
    flex_open_deg: tuple[tuple[float, float, float], ...] = (
        (8.0, 8.0, 4.0), (22.0, 30.0, 15.0), (30.0, 38.0, 18.0), (36.0, 42.0, 20.0),
    )
    """MCP, PIP, DIP flexion fully open (s = 1)."""
    thumb_cmc_m: tuple[float, float, float] = (-0.028, 0.030, -0.014)
    thumb_bones_m: tuple[float, float, float] = (0.040, 0.032, 0.028)
    """Thumb metacarpal (CMC→MCP), proximal (MCP→IP) and distal (IP→tip) lengths."""
    thumb_metacarpal_pinch: tuple[float, float, float] = (-0.35, 0.85, -0.45)
    thumb_metacarpal_open: tuple[float, float, float] = (-0.85, 0.50, -0.15)
    """Metacarpal directions (normalised internally) when pinching / open."""
    thumb_tip_gap_m: tuple[float, float, float] = (0.0, 0.0, -0.004)
    """Thumb tip relative to the index tip when the pads touch."""
    thumb_tip_open_m: tuple[float, float, float] = (-0.125, 0.072, -0.028)
    """Thumb tip in the spread "L" posture (s = 1)."""
    thumb_bend_hint: tuple[float, float, float] = (-0.5, 0.0, 0.85)
    """The thumb IP joint bows towards this side (back of the hand, radial)."""


@dataclass(frozen=True)
class SyntheticHandConfig:
    """A synthetic hand consistent with the retargeting configuration."""

    hand_pose: HandPoseConfig = field(default_factory=HandPoseConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    handedness: Literal["Right", "Left"] = "Right"
    scale: float = 1.0
    """Uniform hand size factor (1.0 = adult average)."""
    anatomy: HandAnatomy = field(default_factory=HandAnatomy)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _finger(mcp: np.ndarray, bones: np.ndarray, spread_deg: float, flex_deg: np.ndarray) -> np.ndarray:
    """(3, 3) PIP, DIP, tip of a finger flexing towards the palm (−z) with an abduction."""
    theta = np.radians(np.cumsum(flex_deg))
    psi = np.radians(spread_deg)
    dirs = np.stack([np.sin(psi) * np.cos(theta), np.cos(psi) * np.cos(theta), -np.sin(theta)], axis=1)
    return mcp + np.cumsum(bones[:, None] * dirs, axis=0)


def _two_link(base: np.ndarray, target: np.ndarray, a: float, b: float, hint: np.ndarray) -> np.ndarray:
    """Middle joint of a 2-link chain from ``base`` reaching ``target`` (clamped), bowing to ``hint``."""
    reach = target - base
    r = float(np.clip(np.linalg.norm(reach), abs(a - b) + 1e-6, a + b - 1e-6))
    u = _unit(reach)
    v = _unit(hint - (hint @ u) * u)
    cos_alpha = (a * a + r * r - b * b) / (2.0 * a * r)
    return base + a * (cos_alpha * u + np.sqrt(max(0.0, 1.0 - cos_alpha**2)) * v)


def anatomical_hand(s: float, anatomy: HandAnatomy = HandAnatomy()) -> np.ndarray:
    """(21, 3) right-hand landmarks in the palm frame (m) for pinch aperture ``s ∈ [0, 1]``."""
    an = anatomy
    p = np.zeros((NUM_LANDMARKS, 3))
    for k in range(4):
        flex = (1.0 - s) * np.array(an.flex_pinch_deg[k]) + s * np.array(an.flex_open_deg[k])
        mcp = np.array(an.mcp_m[k])
        p[5 + 4 * k] = mcp
        p[6 + 4 * k : 9 + 4 * k] = _finger(mcp, np.array(an.phalanx_m[k]), an.spread_deg[k], flex)
    cmc = np.array(an.thumb_cmc_m)
    meta_pinch = _unit(np.array(an.thumb_metacarpal_pinch))
    meta = _unit((1.0 - s) * meta_pinch + s * _unit(np.array(an.thumb_metacarpal_open)))
    mcp = cmc + an.thumb_bones_m[0] * meta
    tip_target = (1.0 - s) * (p[8] + np.array(an.thumb_tip_gap_m)) + s * np.array(an.thumb_tip_open_m)
    ip = _two_link(mcp, tip_target, an.thumb_bones_m[1], an.thumb_bones_m[2], np.array(an.thumb_bend_hint))
    p[1], p[2], p[3] = cmc, mcp, ip
    p[4] = ip + an.thumb_bones_m[2] * _unit(tip_target - ip)
    return p


def _aperture_for_phi(phi_rad: float, config: SyntheticHandConfig) -> float:
    """The aperture ``s`` whose tips open by ``phi_rad`` (0 if the closed pinch is already wider):
    φ(s) rises monotonically, so the Illinois (regula falsi) method brackets and converges in ~10 steps."""

    def residual(s: float) -> float:
        measured = opening_angle(anatomical_hand(s, config.anatomy), _ALL_VALID, config.gripper)
        if measured is None:
            raise ValueError("synthetic hand: a fingertip lies on the knuckle midpoint; check HandAnatomy")
        return measured[0] - phi_rad

    lo, hi = 0.0, 1.0
    f_lo, f_hi = residual(lo), residual(hi)
    if f_lo >= 0.0:
        return 0.0
    if f_hi < 0.0:
        raise ValueError(
            f"opening φ = {phi_rad:.3f} rad is wider than the synthetic hand opens ({f_hi + phi_rad:.3f} rad)"
        )
    side = 0
    for _ in range(60):
        s = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
        f = residual(s)
        if abs(f) < 1e-13 or hi - lo < 1e-14:
            return s
        if f < 0.0:
            lo, f_lo = s, f
            f_hi, side = (f_hi * 0.5, -1) if side == -1 else (f_hi, -1)
        else:
            hi, f_hi = s, f
            f_lo, side = (f_lo * 0.5, 1) if side == 1 else (f_lo, 1)
    return s


def hand_landmarks_for_gripper(
    T_base_tool: np.ndarray, opening_rad: float, config: SyntheticHandConfig = SyntheticHandConfig()
) -> np.ndarray:
    """(21, 3) base-frame landmarks (m) of a hand asking for tool pose ``T_base_tool`` (4, 4) and
    gripper joint angle ``opening_rad`` under ``config.hand_pose`` / ``config.gripper``."""
    T_base_tool = np.asarray(T_base_tool, dtype=np.float64)
    if T_base_tool.shape != (4, 4):
        raise ValueError(f"T_base_tool must be a 4×4 pose, got shape {T_base_tool.shape}")
    s = _aperture_for_phi(phi_for_angle(opening_rad, config.gripper), config)
    p_palm = anatomical_hand(s, config.anatomy) * config.scale
    if config.handedness == "Left":
        p_palm[:, 0] *= -1.0
    frame = hand_frame(p_palm, _ALL_VALID, config.hand_pose)
    if frame is None:
        raise ValueError("synthetic hand: degenerate hand frame; check SyntheticHandConfig.anatomy")
    c_palm, R_palm_hand, _ = frame
    R_base_tool = T_base_tool[:3, :3]
    R_base_hand = R_base_tool @ hand_tool_rotation(config.hand_pose.thumb_jaw).T
    c_base = T_base_tool[:3, 3] - R_base_tool @ np.asarray(config.hand_pose.tool_offset_m, dtype=np.float64)
    return c_base + (p_palm - c_palm) @ (R_base_hand @ R_palm_hand.T).T
