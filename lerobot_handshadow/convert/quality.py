"""Per-episode quality report: the paper's metrics (REFERENCE §1), computed from a Trajectory."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np

from lerobot_handshadow.convert.retarget.hand_pose import TARGET_PATHS
from lerobot_handshadow.convert.retarget.trajectory import FRAME_REASONS, Trajectory
from lerobot_handshadow.robot.kinematics import SerialChain
from lerobot_handshadow.robot.so101 import MOTORS, ActionUnits, JointLimits, joints_to_action
from lerobot_handshadow.types import rotation_angle_rad

SATURATION_MARGIN_RAD = 0.05
"""A joint counts as saturated within this distance of a limit (the paper's definition)."""
PLOT_MARGINS = {"left": 0.19, "right": 0.985, "bottom": 0.05, "top": 0.985, "hspace": 0.15}
"""Subplot margins of :func:`plot_episode` (figure fractions): what ``tight_layout`` finds for its
labels, set directly, which saves drawing the figure twice (0.15–0.3 s per episode)."""
BONES: tuple[tuple[int, int], ...] = tuple(
    (0 if k == 0 else base + k - 1, base + k) for base in (1, 5, 9, 13, 17) for k in range(4)
)
"""The 20 bones of the MediaPipe hand: wrist → each finger's first joint, then along each finger."""
BONE_NAMES = tuple(f"{a}-{b}" for a, b in BONES)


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
    frames_by_reason: dict[str, int] | None = None
    """Every frame counted once by :data:`FRAME_REASONS` (why it has no target, or how its target
    was changed; ``target``: as asked)."""
    target_paths: dict[str, int] | None = None
    """Frames with a target by how the hand frame was built (``hand_pose.TARGET_PATHS``)."""
    bone_length_cv: dict[str, float] | None = None
    """Coefficient of variation (std / mean) of each bone's 3-D length over the frames with a lifted
    hand (before smoothing): a real hand's bones do not change, so this measures the lifting's
    consistency without ground truth."""
    bone_length_cv_median: float = float("nan")
    bone_length_cv_max: float = float("nan")
    """The worst bone (the median hides one badly lifted landmark: a tip read off the background)."""
    lift_residual_mm_median: float = float("nan")
    """Median |measured − fitted depth| over the landmarks that agreed with the fitted hand."""
    lift_consistent_fraction: float = float("nan")
    """Fraction of the lifted hands' landmarks whose own depth agreed with the fitted hand."""

    def to_json(self) -> dict:
        return asdict(self)


def rms_jerk(x: np.ndarray, valid: np.ndarray, fps: float) -> np.ndarray:
    """RMS of the third time derivative of ``x`` (T, D) over runs of ≥ 4 consecutive valid frames."""
    ok = valid[3:] & valid[2:-1] & valid[1:-2] & valid[:-3]
    if not ok.any():
        return np.full(x.shape[1], np.nan)
    jerk = (x[3:] - 3 * x[2:-1] + 3 * x[1:-2] - x[:-3]) * fps**3
    return np.sqrt(np.mean(jerk[ok] ** 2, axis=0))


def bone_length_cv(p_m: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """(20,) std / mean of each bone's length over the frames where both its landmarks are ``ok``
    (``p_m`` (T, 21, 3), ``ok`` (T, 21)); NaN with fewer than 2 frames."""
    a, b = np.array(BONES).T
    length = np.linalg.norm(p_m[:, b] - p_m[:, a], axis=2)
    both = ok[:, a] & ok[:, b] & np.isfinite(length)
    n = both.sum(axis=0)
    x = np.where(both, length, 0.0)
    mean = x.sum(axis=0) / np.maximum(n, 1)
    var = (np.where(both, length - mean, 0.0) ** 2).sum(axis=0) / np.maximum(n - 1, 1)
    return np.where(n >= 2, np.sqrt(var) / np.maximum(mean, 1e-12), np.nan)


def _lift_checks(traj: Trajectory) -> dict:
    """The ground-truth-free checks of the lifted landmarks (bone lengths, fit residual)."""
    ok = traj.hand_accepted[:, None] & np.isfinite(traj.p_cam_m).all(axis=2)
    cv = bone_length_cv(traj.p_cam_m, ok)
    out = {
        "bone_length_cv": dict(zip(BONE_NAMES, map(float, cv), strict=True)),
        "bone_length_cv_median": float(np.nanmedian(cv)) if np.isfinite(cv).any() else float("nan"),
        "bone_length_cv_max": float(np.nanmax(cv)) if np.isfinite(cv).any() else float("nan"),
    }
    if traj.lift_consistent is not None and traj.lift_residual_m is not None:
        cons = traj.lift_consistent & traj.hand_accepted[:, None]
        res = np.abs(traj.lift_residual_m[cons]) * 1e3
        out["lift_residual_mm_median"] = float(np.median(res)) if res.size else float("nan")
        lifted = traj.hand_accepted.sum() * traj.lift_consistent.shape[1]
        out["lift_consistent_fraction"] = float(cons.sum() / lifted) if lifted else float("nan")
    return out


def _counts(codes: np.ndarray | None, names: tuple[str, ...], where: np.ndarray) -> dict[str, int] | None:
    if codes is None:
        return None
    return {name: int(((codes == k) & where).sum()) for k, name in enumerate(names)}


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
        frames_by_reason=_counts(traj.frame_reason, FRAME_REASONS, np.ones(traj.n_frames, dtype=bool)),
        target_paths=_counts(traj.target_path, TARGET_PATHS, target),
        **_lift_checks(traj),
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
    if all(r.frames_by_reason is not None for r in reports):
        rows += [(f"frames: {name}", [str(r.frames_by_reason[name]) for r in reports])
                 for name in FRAME_REASONS]
    if all(r.target_paths is not None for r in reports):
        rows.append(("target path tips/wrist/palm", [
            "/".join(str(r.target_paths[p]) for p in TARGET_PATHS[1:]) for r in reports]))
    rows += [
        ("bone-length CV median / max (%)", [
            f"{100 * r.bone_length_cv_median:.1f} / {100 * r.bone_length_cv_max:.1f}" for r in reports]),
        ("lift residual median (mm)", [f"{r.lift_residual_mm_median:.1f}" for r in reports]),
        ("lift consistent landmarks", [f"{r.lift_consistent_fraction:.1%}" for r in reports]),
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


def load_reports(path: Path) -> list[EpisodeQuality]:
    """The reports of a ``quality.json`` (:func:`save_reports`), in episode order."""
    names = {f.name for f in fields(EpisodeQuality)}
    entries = json.loads(path.read_text())
    return [EpisodeQuality(**{k: v for k, v in entry.items() if k in names}) for entry in entries]


@dataclass(frozen=True)
class SkippedRecording:
    """A recording left out of the dataset (``--on-error skip``), with the error that stopped it."""

    recording: str
    error: str


def save_skipped(skipped: list[SkippedRecording], path: Path) -> None:
    path.write_text(json.dumps([asdict(s) for s in skipped], indent=2))


def load_skipped(path: Path) -> list[SkippedRecording]:
    """``skipped.json`` of a converted dataset (none if the file is absent)."""
    return [SkippedRecording(**s) for s in json.loads(path.read_text())] if path.is_file() else []


def format_skipped(skipped: list[SkippedRecording]) -> str:
    """One line per recording left out, for below the report's table."""
    return "\n".join(f"skipped {Path(s.recording).name}: {s.error}" for s in skipped)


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
    fig, axes = plt.subplots(len(MOTORS) + 1, 1, figsize=(9, 12.5), sharex=True)
    for k, (ax, name) in enumerate(zip(axes, MOTORS, strict=False)):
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
    reason_ax = axes[-1]
    if traj.frame_reason is not None:
        reason_ax.plot(t, traj.frame_reason, "|", ms=6, color="tab:red")
    reason_ax.set_yticks(range(len(FRAME_REASONS)), FRAME_REASONS, fontsize=6)
    reason_ax.set_ylim(-0.5, len(FRAME_REASONS) - 0.5)
    reason_ax.invert_yaxis()
    reason_ax.set_ylabel("frame", fontsize=8)
    axes[0].legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel(f"time (s), {fps:g} fps")
    fig.subplots_adjust(**PLOT_MARGINS)
    fig.savefig(path, dpi=80)
    plt.close(fig)
