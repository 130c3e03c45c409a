"""Joint smoothing: zero-lag default, the paper's EMA, velocity and joint limits, missing frames."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_handshadow.convert.retarget.joint_smoothing import (
    JointSmoothingConfig,
    limit_velocity,
    smooth_joints,
)
from lerobot_handshadow.robot.so101 import JointLimits

FPS = 30.0


def _trajectory(n: int = 240, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Smooth 0.5 Hz joint motion (T, 6) and a copy with 1° of IK jitter."""
    t = np.arange(n) / FPS
    phases = np.linspace(0, 2, 6)
    clean = 0.5 * np.sin(2 * np.pi * 0.5 * t[:, None] + phases) + np.array([0, -0.3, 0.4, 0.6, 0, 0.8])
    noisy = clean + np.random.default_rng(seed).normal(0, np.radians(1.0), clean.shape)
    return clean, noisy


def _best_lag_frames(reference: np.ndarray, signal: np.ndarray) -> int:
    lags = range(-5, 6)
    errors = [np.nanmean((np.roll(reference, lag, axis=0) - signal)[10:-10] ** 2) for lag in lags]
    return list(lags)[int(np.argmin(errors))]


def test_zero_lag_default_reduces_jitter_without_lag() -> None:
    clean, noisy = _trajectory()
    valid = np.ones(len(clean), dtype=bool)
    out = smooth_joints(noisy, valid, FPS)
    raw_rms = np.sqrt(np.mean((noisy - clean)[10:-10] ** 2))
    smooth_rms = np.sqrt(np.mean((out - clean)[10:-10] ** 2))
    assert smooth_rms < 0.5 * raw_rms
    assert _best_lag_frames(clean, out) == 0


def test_paper_ema_option_smooths_with_a_lag() -> None:
    clean, noisy = _trajectory()
    valid = np.ones(len(clean), dtype=bool)
    out = smooth_joints(noisy, valid, FPS, JointSmoothingConfig(method="ema", ema_alpha=0.5))
    assert np.sqrt(np.mean((np.diff(out, axis=0)) ** 2)) < np.sqrt(np.mean(np.diff(noisy, axis=0) ** 2))
    assert _best_lag_frames(clean, out) == 1  # (1 − α)/α = 1 frame for α = 0.5
    ramp = np.outer(np.arange(60), np.full(6, 0.01))
    lagged = smooth_joints(ramp, np.ones(60, dtype=bool), FPS, JointSmoothingConfig(method="ema"))
    np.testing.assert_allclose((ramp - lagged)[20:], 0.01, atol=1e-7)


def test_velocity_limits_are_respected() -> None:
    q = np.zeros((60, 6))
    q[30:] = 1.0  # a 1 rad jump in one frame (IK flipping branch, a bad detection)
    v_max = np.array([2.0, 2.0, 3.0, 3.0, 4.0, 1.0])
    config = JointSmoothingConfig(method="none", max_velocity_rad_s=tuple(v_max))
    out = smooth_joints(q, np.ones(60, dtype=bool), FPS, config)
    assert (np.abs(np.diff(out, axis=0)) * FPS <= v_max + 1e-9).all()
    np.testing.assert_allclose(out[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(out[-1], 1.0, atol=1e-12)
    assert abs(out[29:31, 0].mean() - 0.5) < 0.05  # symmetric: centred on the jump, no one-sided lag
    slow = np.outer(np.arange(60), np.full(6, 0.01))  # 0.3 rad/s: untouched
    np.testing.assert_allclose(limit_velocity(slow, np.ones(60, dtype=bool), FPS, v_max), slow)


def test_joint_limits_are_enforced() -> None:
    limits = JointLimits()
    q = np.tile(limits.upper_rad + 0.3, (40, 1))
    q[:20] = limits.lower_rad - 0.3
    fast = JointSmoothingConfig(max_velocity_rad_s=(100.0,) * 6)
    out = smooth_joints(q, np.ones(40, dtype=bool), FPS, fast)
    assert (out >= limits.lower_rad - 1e-12).all() and (out <= limits.upper_rad + 1e-12).all()
    np.testing.assert_allclose(out[0], limits.lower_rad)
    np.testing.assert_allclose(out[-1], limits.upper_rad)


def test_missing_frames_stay_missing_and_split_runs() -> None:
    clean, noisy = _trajectory(120)
    valid = np.ones(120, dtype=bool)
    valid[50:60] = False
    noisy[50:60] = 5.0  # garbage where there was no target: must not leak
    out = smooth_joints(noisy, valid, FPS)
    assert np.isnan(out[50:60]).all()
    assert np.isfinite(out[valid]).all()
    assert np.abs(out[valid] - clean[valid]).max() < np.radians(3.0)
    partial = noisy.copy()
    partial[70, 2] = np.nan  # a frame with a NaN joint counts as missing
    assert np.isnan(smooth_joints(partial, np.ones(120, dtype=bool), FPS)[70]).all()


def test_bad_inputs_are_reported() -> None:
    with pytest.raises(ValueError, match=r"\(T, 6\)"):
        smooth_joints(np.zeros((10, 5)), np.ones(10, dtype=bool), FPS)
    with pytest.raises(ValueError, match="6 positive values"):
        JointSmoothingConfig(max_velocity_rad_s=(1.0,) * 5)
    with pytest.raises(ValueError, match="method"):
        JointSmoothingConfig(method="kalman")  # type: ignore[arg-type]
