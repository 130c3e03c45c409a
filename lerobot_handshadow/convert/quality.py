"""Per-episode quality report: the paper's metrics (REFERENCE §1), computed from a Trajectory."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lerobot_handshadow.convert.retarget.trajectory import Trajectory
from lerobot_handshadow.robot.kinematics import SerialChain
from lerobot_handshadow.robot.so101 import MOTORS, ActionUnits, JointLimits, joints_to_action

SATURATION_MARGIN_RAD = 0.05
"""A joint counts as saturated within this distance of a limit (the paper's definition)."""
PLOT_MARGINS = {"left": 0.12, "right": 0.985, "bottom": 0.055, "top": 0.985, "hspace": 0.15}
"""Subplot margins of :func:`plot_episode` (figure fractions): what ``tight_layout`` finds for its
labels, set directly, which saves drawing the figure twice (0.15–0.3 s per episode)."""


@dataclass
class EpisodeQuality:
    """Quality of one converted episode. Angles in degrees, lengths in millimetres."""

    recording: str
    frames_total: int
    frames_kept: int
    detection_rate: float
    valid_target_rate: float
    bridged_frames: int
    held_frames: int
    unreachable_frames: int
    ik_position_error_mm_mean: float
    ik_position_error_mm_max: float
    ik_orientation_error_deg_mean: float
    saturation_pct: dict[str, float]
    rms_jerk_raw: dict[str, float]
    """rad/s³ of the per-frame IK solution (before smoothing), over runs of frames with a target."""
    rms_jerk_smoothed: dict[str, float]
    """rad/s³ of the written actions over the same runs (held frames excluded, as in the paper)."""
    ee_jitter_mm: float
    """Mean frame-to-frame change of the commanded end-effector position."""
    ee_jitter_deg: float
    """Mean frame-to-frame change of the commanded end-effector orientation."""

    def to_json(self) -> dict:
        return asdict(self)


def rms_jerk(x: np.ndarray, valid: np.ndarray, fps: float) -> np.ndarray:
    """RMS of the third time derivative of ``x`` (T, D) over runs of ≥ 4 consecutive valid frames."""
    ok = valid[3:] & valid[2:-1] & valid[1:-2] & valid[:-3]
    if not ok.any():
        return np.full(x.shape[1], np.nan)
    jerk = (x[3:] - 3 * x[2:-1] + 3 * x[1:-2] - x[:-3]) * fps**3
    return np.sqrt(np.mean(jerk[ok] ** 2, axis=0))


def rotation_angle_rad(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle of ``R_aᵀ R_b`` for stacks of rotations (..., 3, 3)."""
    cos = (np.einsum("...ij,...ij->...", R_a, R_b) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def evaluate_episode(
    traj: Trajectory, recording: str, fps: float, chain: SerialChain, limits: JointLimits | None = None
) -> EpisodeQuality:
    """Compute the paper's metrics on one retargeted recording."""
    limits = limits or JointLimits()
    keep, target = traj.keep, traj.target_valid
    q6_raw = np.concatenate([traj.q_ik_rad, traj.gripper_raw_rad[:, None]], axis=1)
    q6 = np.concatenate([traj.q_rad, traj.gripper_rad[:, None]], axis=1)
    lower, upper = limits.lower_rad, limits.upper_rad
    kept_q = q6[keep]
    saturated = (kept_q - lower < SATURATION_MARGIN_RAD) | (upper - kept_q < SATURATION_MARGIN_RAD)
    saturation = saturated.mean(axis=0) * 100.0 if len(kept_q) else np.zeros(6)
    T_ee = chain.fk(traj.q_rad[keep]) if keep.any() else np.zeros((0, 4, 4))
    dp_mm = np.linalg.norm(np.diff(T_ee[:, :3, 3], axis=0), axis=1) * 1e3
    dR_deg = np.rad2deg(rotation_angle_rad(T_ee[:-1, :3, :3], T_ee[1:, :3, :3]))
    pos_err_mm = traj.ik_position_error_m[target] * 1e3
    rot_err_deg = np.rad2deg(traj.ik_orientation_error_rad[target])

    def stat(values: np.ndarray, fn) -> float:
        return float(fn(values)) if len(values) else float("nan")

    return EpisodeQuality(
        recording=recording,
        frames_total=traj.n_frames,
        frames_kept=int(keep.sum()),
        detection_rate=float(traj.detected.mean()) if traj.n_frames else 0.0,
        valid_target_rate=float(target.mean()) if traj.n_frames else 0.0,
        bridged_frames=int((traj.bridged & keep).sum()),
        held_frames=int((keep & ~target).sum()),
        unreachable_frames=int((target & ~traj.ik_reachable).sum()),
        ik_position_error_mm_mean=stat(pos_err_mm, np.mean),
        ik_position_error_mm_max=stat(pos_err_mm, np.max),
        ik_orientation_error_deg_mean=stat(rot_err_deg, np.mean),
        saturation_pct=dict(zip(MOTORS, map(float, saturation), strict=True)),
        rms_jerk_raw=dict(zip(MOTORS, map(float, rms_jerk(q6_raw, target, fps)), strict=True)),
        rms_jerk_smoothed=dict(zip(MOTORS, map(float, rms_jerk(q6, keep & target, fps)), strict=True)),
        ee_jitter_mm=stat(dp_mm, np.mean),
        ee_jitter_deg=stat(dR_deg, np.mean),
    )


def format_table(reports: list[EpisodeQuality]) -> str:
    """A short plain-text table, one column per episode."""
    rows: list[tuple[str, list[str]]] = [
        ("frames kept / total", [f"{r.frames_kept}/{r.frames_total}" for r in reports]),
        ("detection rate", [f"{r.detection_rate:.1%}" for r in reports]),
        ("valid-target rate", [f"{r.valid_target_rate:.1%}" for r in reports]),
        ("bridged / held frames", [f"{r.bridged_frames} / {r.held_frames}" for r in reports]),
        ("unreachable frames", [str(r.unreachable_frames) for r in reports]),
        (
            "IK pos. error mean/max (mm)",
            [f"{r.ik_position_error_mm_mean:.2f} / {r.ik_position_error_mm_max:.2f}" for r in reports],
        ),
        ("IK orient. error mean (deg)", [f"{r.ik_orientation_error_deg_mean:.2f}" for r in reports]),
        (
            "EE jitter (mm / deg per frame)",
            [f"{r.ee_jitter_mm:.2f} / {r.ee_jitter_deg:.2f}" for r in reports],
        ),
        ("max saturation (%)", [f"{max(r.saturation_pct.values()):.1f}" for r in reports]),
    ]
    rows += [
        (
            f"RMS jerk {m} raw→smooth",
            [f"{r.rms_jerk_raw[m]:.1f}→{r.rms_jerk_smoothed[m]:.1f}" for r in reports],
        )
        for m in MOTORS
    ]
    header = ["metric", *[f"episode {i}" for i in range(len(reports))]]
    table = [header, *[[name, *vals] for name, vals in rows]]
    widths = [max(len(row[c]) for row in table) for c in range(len(header))]
    lines = ["  ".join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)) for row in table]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def save_reports(reports: list[EpisodeQuality], path: Path) -> None:
    """``quality.json``: one entry per episode, in episode order, with its ``episode_index``."""
    entries = [{"episode_index": k, **r.to_json()} for k, r in enumerate(reports)]
    path.write_text(json.dumps(entries, indent=2))


def plot_episode(
    traj: Trajectory, fps: float, path: Path, units: ActionUnits = ActionUnits.DEGREES
) -> None:
    """PNG: each joint's per-frame IK solution vs the written action, in the action's ``units``
    (gripper 0–100), invalid frames shaded."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    q6_raw = joints_to_action(traj.q_ik_rad, traj.gripper_raw_rad, units)
    q6 = joints_to_action(traj.q_rad, traj.gripper_rad, units)
    arm_unit = "deg" if units == ActionUnits.DEGREES else "-100..100"
    t = traj.t_s
    fig, axes = plt.subplots(len(MOTORS), 1, figsize=(9, 11), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, MOTORS, strict=True)):
        ax.fill_between(
            t,
            0,
            1,
            where=~traj.target_valid,
            transform=ax.get_xaxis_transform(),
            color="0.85",
            label="no target",
        )
        ax.plot(t, q6_raw[:, k], ".", ms=2, color="tab:orange", label="IK per frame")
        ax.plot(np.where(traj.keep, t, np.nan), q6[:, k], color="tab:blue", lw=1.2, label="action")
        ax.set_ylabel(f"{name}\n({arm_unit if k < len(MOTORS) - 1 else '0-100'})")
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel(f"time (s), {fps:g} fps")
    fig.subplots_adjust(**PLOT_MARGINS)
    fig.savefig(path, dpi=80)
    plt.close(fig)
