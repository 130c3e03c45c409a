"""Temporal filters: segment handling, the paper's EMA, zero-lag smoothing, one-euro, dispatch."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from lerobot_handshadow.convert.retarget.filters import (
    MAX_CUTOFF_OF_NYQUIST,
    OneEuroFilter,
    SmoothingConfig,
    _note_lowered_cutoff,
    butterworth2,
    ema,
    estimate_lag_frames,
    one_euro,
    smooth,
    usable_cutoff_hz,
    valid_runs,
    zero_lag_smooth,
)
from lerobot_handshadow.convert.retarget.joint_smoothing import JointSmoothingConfig, smooth_joints

FPS = 30.0


def _track(T: int = 300, seed: int = 0, noise: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A (T, 21, 2) smooth 0.7 Hz motion plus white noise (px), its clean version, and t_s."""
    rng = np.random.default_rng(seed)
    t_s = np.arange(T) / FPS
    phase = rng.uniform(0, 2 * np.pi, size=(21, 2))
    clean = 100.0 + 40.0 * np.sin(2 * np.pi * 0.7 * t_s[:, None, None] + phase)
    return clean + rng.normal(0.0, noise, clean.shape), clean, t_s


def test_valid_runs() -> None:
    mask = np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], dtype=bool)
    np.testing.assert_array_equal(valid_runs(mask), [[0, 2], [4, 5], [6, 9]])
    assert valid_runs(np.zeros(4, bool)).shape == (0, 2)


def test_ema_is_the_paper_recursion_restarted_per_segment() -> None:
    x, _, _ = _track(40)
    valid = np.ones(40, bool)
    valid[15:18] = False
    x[~valid] = np.nan
    y = ema(x, valid, 0.8)
    assert np.isnan(y[15:18]).all()
    for start, stop in ((0, 15), (18, 40)):
        expected = x[start].copy()
        np.testing.assert_allclose(y[start], x[start])
        for t in range(start + 1, stop):
            expected = 0.8 * x[t] + 0.2 * expected
            np.testing.assert_allclose(y[t], expected, rtol=1e-12)


def test_ema_lag_on_a_ramp_is_one_minus_alpha_over_alpha() -> None:
    ramp = np.arange(100, dtype=float)[:, None] * 2.0
    for alpha in (0.8, 0.5):
        y = ema(ramp, np.ones(100, bool), alpha)
        np.testing.assert_allclose(ramp[50:] - y[50:], 2.0 * (1 - alpha) / alpha, rtol=1e-9)
        assert estimate_lag_frames(ramp, y) == pytest.approx((1 - alpha) / alpha, abs=0.02)


def test_zero_lag_smooth_has_no_lag_and_removes_noise() -> None:
    x, clean, _ = _track()
    valid = np.ones(len(x), bool)
    y = zero_lag_smooth(x, valid, FPS, cutoff_hz=4.0)
    assert abs(estimate_lag_frames(x, y)) < 0.05
    raw_err = np.sqrt(np.mean((x - clean) ** 2))
    smooth_err = np.sqrt(np.mean((y - clean) ** 2))
    assert smooth_err < 0.5 * raw_err
    # The EMA on the same data trails by (1 - α)/α frames.
    assert estimate_lag_frames(x, ema(x, valid, 0.5)) > 0.8


def test_zero_lag_smooth_keeps_straight_motion_to_the_segment_edges() -> None:
    line = np.linspace(0.0, 1.0, 40)[:, None] * np.array([3.0, -2.0, 0.5])
    y = zero_lag_smooth(line, np.ones(40, bool), FPS, cutoff_hz=3.0)
    np.testing.assert_allclose(y, line, atol=1e-9)


def test_zero_lag_smooth_segments_do_not_bleed_and_short_segments_survive() -> None:
    x = np.zeros((30, 3))
    x[:10] = 1.0
    x[13:] = 50.0
    x[20] = 7.0  # a single-sample segment between two gaps
    valid = np.ones(30, bool)
    valid[10:13] = False
    valid[19] = valid[21] = False
    x[~valid] = np.nan
    y = zero_lag_smooth(x, valid, FPS, cutoff_hz=5.0)
    np.testing.assert_allclose(y[:10], 1.0)
    np.testing.assert_allclose(y[13:19], 50.0)
    np.testing.assert_allclose(y[20], 7.0)
    assert np.isnan(y[~valid]).all()
    assert np.isfinite(y[valid]).all()
    two = zero_lag_smooth(np.array([[0.0], [1.0]]), np.ones(2, bool), FPS, 5.0)
    np.testing.assert_allclose(two, [[0.0], [1.0]], atol=1e-9)


def test_nan_elements_inside_valid_frames_are_filtered_separately() -> None:
    x, _, _ = _track(60)
    valid = np.ones(60, bool)
    x[20:25, 4, :] = np.nan  # one landmark missing for 5 frames, the others are fine
    y = zero_lag_smooth(x, valid, FPS, 4.0)
    assert np.isnan(y[20:25, 4]).all()
    assert np.isfinite(np.delete(y, 4, axis=1)).all()
    np.testing.assert_allclose(y[:, 3], zero_lag_smooth(x[:, 3], valid, FPS, 4.0))


@pytest.mark.parametrize("method", ["zero_lag", "ema", "one_euro"])
def test_all_runs_of_all_elements_at_once_equal_each_run_alone(method: str) -> None:
    """Runs of every length (1 sample to the whole track) in many elements, with per-item validity
    (T, 21) and NaN elements: filtered together, each run is exactly what filtering it alone gives."""
    rng = np.random.default_rng(7)
    x, _, _ = _track(150, seed=3)
    t_s = np.arange(150) / 32.0  # exact frame period: every run alone has the track's rate
    valid = rng.random((150, 21)) > 0.15  # many short runs
    valid[:, 0] = True  # one landmark seen throughout
    valid[40:90, 1] = True  # one long run among short ones
    x[60:64, 2, 1] = np.nan  # one coordinate missing inside valid frames
    config = SmoothingConfig(method, cutoff_hz=4.0, ema_alpha=0.6)
    y = smooth(x, valid, t_s, config)
    usable = valid[:, :, None] & np.isfinite(x)
    assert np.array_equal(np.isfinite(y), usable)
    for j, k in np.ndindex(21, 2):
        for start, stop in valid_runs(usable[:, j, k]):
            alone = smooth(x[start:stop, j, k], np.ones(stop - start, bool), t_s[start:stop], config)
            np.testing.assert_array_equal(y[start:stop, j, k], alone)


def test_butterworth_has_unit_dc_gain_and_rejects_bad_cutoff() -> None:
    b, a = butterworth2(5.0, FPS)
    assert b.sum() / a.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="fps/2"):
        butterworth2(15.0, FPS)
    with pytest.raises(ValueError, match="valid must have shape"):
        ema(np.zeros((5, 2)), np.ones(4, bool), 0.5)


def test_one_euro_reduces_still_jitter_and_adapts_to_speed() -> None:
    rng = np.random.default_rng(1)
    t_s = np.arange(200) / FPS
    still = 50.0 + rng.normal(0.0, 1.0, (200, 2))
    f = OneEuroFilter(min_cutoff_hz=1.0, beta=0.0)
    y = np.stack([f(s, t) for s, t in zip(still, t_s, strict=True)])
    assert np.std(np.diff(y[50:], axis=0)) < 0.3 * np.std(np.diff(still[50:], axis=0))
    ramp = (t_s * 300.0)[:, None]  # 300 px/s
    lag_slow = estimate_lag_frames(ramp, one_euro(ramp, np.ones(200, bool), t_s, 1.0, 0.0, 1.0))
    lag_fast = estimate_lag_frames(ramp, one_euro(ramp, np.ones(200, bool), t_s, 1.0, 0.05, 1.0))
    assert lag_fast < 0.5 * lag_slow


def test_one_euro_restarts_nan_elements_and_rejects_time_going_back() -> None:
    f = OneEuroFilter(1.0, 0.0)
    f(np.array([0.0, 0.0]), 0.0)
    f(np.array([10.0, np.nan]), 1 / FPS)
    out = f(np.array([10.0, 42.0]), 2 / FPS)
    assert out[1] == 42.0  # restarted, not blended with the stale state
    assert 0.0 < out[0] < 10.0
    with pytest.raises(ValueError, match="increasing t_s"):
        f(np.array([1.0, 1.0]), 1 / FPS)
    f.reset()
    np.testing.assert_array_equal(f(np.array([5.0, 6.0]), 0.0), [5.0, 6.0])


def test_smooth_dispatches_to_each_method() -> None:
    x, _, t_s = _track(90)
    valid = np.ones(90, bool)
    valid[40:45] = False
    x[~valid] = np.nan
    ema_config = SmoothingConfig("ema", ema_alpha=0.5)
    np.testing.assert_allclose(smooth(x, valid, t_s, ema_config), ema(x, valid, 0.5))
    np.testing.assert_allclose(
        smooth(x, valid, t_s, SmoothingConfig(cutoff_hz=4.0)), zero_lag_smooth(x, valid, FPS, 4.0)
    )
    np.testing.assert_allclose(
        smooth(x, valid, t_s, SmoothingConfig("one_euro")), one_euro(x, valid, t_s, 1.0, 0.05, 1.0)
    )
    np.testing.assert_array_equal(smooth(x, valid, t_s, SmoothingConfig("none")), x)
    with pytest.raises(ValueError, match="method must be one of"):
        SmoothingConfig("kalman")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="increase strictly"):
        smooth(x, valid, t_s[::-1], SmoothingConfig())


@pytest.mark.parametrize("fps", [6.0, 15.0, 30.0, 60.0, 90.0])
def test_default_smoothing_works_at_every_camera_rate(fps: float, caplog: pytest.LogCaptureFixture) -> None:
    """The 6 Hz landmark and 4 Hz joint defaults at every RealSense rate: a cutoff at or above
    0.8 × Nyquist is lowered to it with one note; lines pass, noise is reduced."""
    _note_lowered_cutoff.cache_clear()
    caplog.set_level(logging.INFO)
    t_s = np.arange(int(3 * fps)) / fps
    rng = np.random.default_rng(0)
    line = np.stack([2.0 * t_s, 0.5 - t_s], axis=1)
    noisy = line + rng.normal(0.0, 0.01, line.shape)
    valid = np.ones(len(t_s), bool)
    for _ in range(2):  # noted once per (cutoff, fps), not per call
        y = smooth(noisy, valid, t_s, SmoothingConfig())
    np.testing.assert_allclose(smooth(line, valid, t_s, SmoothingConfig()), line, atol=1e-9)
    q = np.column_stack([np.sin(t_s)] * 6) * 0.5
    q_smooth = smooth_joints(q + rng.normal(0.0, 0.01, q.shape), valid, fps, JointSmoothingConfig())
    assert np.isfinite(q_smooth).all()
    notes = [r.getMessage() for r in caplog.records if "smoothing cutoff" in r.getMessage()]
    limit_hz = MAX_CUTOFF_OF_NYQUIST * fps / 2
    expected = [c for c in (SmoothingConfig().cutoff_hz, JointSmoothingConfig().cutoff_hz) if c > limit_hz]
    assert len(notes) == len(expected), notes
    for cutoff_hz, note in zip(expected, notes, strict=True):
        assert f"cutoff {cutoff_hz:g} Hz" in note and f"using {limit_hz:g} Hz" in note
        assert usable_cutoff_hz(cutoff_hz, fps) == limit_hz
    # White noise through an ideal low-pass at f_c keeps sqrt(2·f_c / fps) of its std. Measured
    # ratio: 0.66, 0.84, 0.63, 0.43, 0.36 at 6 … 90 fps (theory 0.89, 0.89, 0.63, 0.45, 0.37).
    used_hz = usable_cutoff_hz(SmoothingConfig().cutoff_hz, fps)
    assert np.std(y - line) < 0.01 * 1.1 * np.sqrt(2 * used_hz / fps)
