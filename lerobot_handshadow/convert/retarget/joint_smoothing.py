"""Joint-space smoothing of the IK output, then velocity and position limits.

``q_rad`` is (T, 6): the 5 arm joints then the gripper joint, radians, one row per frame of the
constant-rate timeline; frames with ``valid`` False are NaN and stay NaN (each run of valid frames
is processed on its own). Steps:

1. filter (``filters.py``): ``"zero_lag"`` (default, offline, no phase lag), ``"ema"`` (the paper's
   causal ``α_IK = 0.5``) or ``"none"``;
2. joint velocity limits: the track is rate-limited forwards and backwards in time and the two
   results averaged — each obeys ``|Δq| ≤ v_max·Δt``, so their mean does too, without the one-sided
   lag of a causal rate limiter;
3. joint limits (the follower's ``JointLimits``): clipping, which cannot raise a velocity.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from lerobot_handshadow.convert.retarget.filters import ema, valid_runs, zero_lag_smooth
from lerobot_handshadow.robot.so101 import MOTORS, JointLimits


@dataclass(frozen=True)
class JointSmoothingConfig:
    """How the joint trajectory is smoothed and limited."""

    method: Literal["zero_lag", "ema", "none"] = "zero_lag"
    cutoff_hz: float = 4.0
    """zero_lag: −6 dB frequency (hand motion of a pick-and-place is mostly below 2 Hz); lowered to
    ``0.8 · fps / 2`` with a note where the frame rate cannot carry it (2.4 Hz at 6 fps)."""
    ema_alpha: float = 0.5
    """ema: weight of the new sample (the paper's α_IK)."""
    max_velocity_rad_s: tuple[float, ...] = (4.0, 4.0, 4.0, 4.0, 4.0, 4.0)
    """Per joint (arm then gripper): below the STS3215's ≈ 4.7 rad/s no-load speed at 7.4 V."""
    limits: JointLimits = field(default_factory=JointLimits)
    """Position limits (the follower's calibrated range)."""

    def __post_init__(self) -> None:
        if self.method not in ("zero_lag", "ema", "none"):
            raise ValueError(
                f"JointSmoothingConfig.method must be 'zero_lag', 'ema' or 'none', got {self.method!r}"
            )
        if not self.cutoff_hz > 0 or not 0 < self.ema_alpha <= 1:
            raise ValueError(
                f"JointSmoothingConfig: cutoff_hz must be > 0 (got {self.cutoff_hz}) and ema_alpha in "
                f"(0, 1] (got {self.ema_alpha})"
            )
        if len(self.max_velocity_rad_s) != len(MOTORS) or not min(self.max_velocity_rad_s) > 0.0:
            raise ValueError(
                f"JointSmoothingConfig.max_velocity_rad_s needs {len(MOTORS)} positive values "
                f"({', '.join(MOTORS)}), got {self.max_velocity_rad_s}"
            )


def _rate_limit(x: np.ndarray, max_step: np.ndarray) -> np.ndarray:
    """Causal rate limiter along axis 0: ``y_t = y_{t−1} + clip(x_t − y_{t−1}, ±max_step)``."""
    y = np.empty_like(x)
    y[0] = y_t = x[0]
    low = -max_step
    for t in range(1, len(x)):  # np.minimum/maximum: np.clip costs several µs per call on 6 values
        y[t] = y_t = y_t + np.minimum(np.maximum(x[t] - y_t, low), max_step)
    return y


def limit_velocity(
    q_rad: np.ndarray, valid: np.ndarray, fps: float, max_velocity_rad_s: np.ndarray
) -> np.ndarray:
    """Symmetric (forward/backward averaged) rate limit per valid run; NaN frames stay NaN."""
    out = np.full_like(q_rad, np.nan)
    max_step = np.asarray(max_velocity_rad_s, dtype=np.float64) / fps
    for start, stop in valid_runs(valid):
        run = q_rad[start:stop]
        out[start:stop] = 0.5 * (_rate_limit(run, max_step) + _rate_limit(run[::-1], max_step)[::-1])
    return out


def smooth_joints(
    q_rad: np.ndarray, valid: np.ndarray, fps: float, config: JointSmoothingConfig = JointSmoothingConfig()
) -> np.ndarray:
    """Smoothed, velocity- and position-limited joint track (T, 6) (rad), NaN where not ``valid``."""
    q_rad = np.asarray(q_rad, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    if q_rad.ndim != 2 or q_rad.shape[1] != len(MOTORS) or valid.shape != q_rad.shape[:1]:
        raise ValueError(
            f"expected q_rad (T, {len(MOTORS)}) ({', '.join(MOTORS)}) and valid (T,), got {q_rad.shape} "
            f"and {valid.shape}"
        )
    if fps <= 0.0:
        raise ValueError(f"fps must be positive, got {fps}")
    valid = valid & np.isfinite(q_rad).all(axis=1)
    if config.method == "zero_lag":
        filtered = zero_lag_smooth(q_rad, valid, fps, config.cutoff_hz)
    elif config.method == "ema":
        filtered = ema(q_rad, valid, config.ema_alpha)
    else:
        filtered = np.where(valid[:, None], q_rad, np.nan)
    limited = limit_velocity(filtered, valid, fps, np.array(config.max_velocity_rad_s))
    return np.clip(limited, config.limits.lower_rad, config.limits.upper_rad)
