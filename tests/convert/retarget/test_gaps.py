"""Gap bridging: injected gaps below, at and above the 0.3 s limit; edges; per-element gaps."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_handshadow.convert.retarget.gaps import GapBridgingConfig, bridge_gaps

FPS = 30.0


def _with_gaps(T: int, gaps: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    valid = np.ones(T, bool)
    for start, stop in gaps:
        valid[start:stop] = False
    return np.arange(T) / FPS, valid


@pytest.mark.parametrize("method", ["linear", "hermite"])
def test_gaps_below_at_and_above_the_limit(method: str) -> None:
    # Missing runs: 3 leading, 5 (0.167 s), 9 (0.300 s, at the limit), 10 (0.333 s), 2 trailing.
    gaps = [(0, 3), (20, 25), (40, 49), (70, 80), (98, 100)]
    t_s, valid = _with_gaps(100, gaps)
    p_cam_m = np.stack([0.1 + 0.5 * t_s, -0.2 * t_s, 0.6 + 0.0 * t_s], axis=1)[:, None, :].repeat(21, axis=1)
    x = p_cam_m.copy()
    x[~valid] = 1e6  # garbage in invalid frames must be ignored, not interpolated from
    out, bridged = bridge_gaps(t_s, x, valid, max_gap_s=0.3, method=method)  # type: ignore[arg-type]
    expected = np.zeros(100, bool)
    expected[20:25] = expected[40:49] = True
    np.testing.assert_array_equal(bridged, expected)
    np.testing.assert_allclose(out[expected], p_cam_m[expected], atol=1e-12)  # a line is recovered exactly
    np.testing.assert_array_equal(out[valid], p_cam_m[valid])
    assert np.isnan(out[~valid & ~expected]).all()


def test_limit_scales_with_frame_rate_and_config_validates() -> None:
    t_s = np.arange(60) / 60.0
    valid = np.ones(60, bool)
    valid[10:28] = False  # 18 frames at 60 fps = 0.3 s
    valid[35:54] = False  # 19 frames
    _, bridged = bridge_gaps(t_s, np.sin(t_s), valid)
    assert bridged[10:28].all() and not bridged[35:54].any()
    with pytest.raises(ValueError, match="max_gap_s"):
        GapBridgingConfig(max_gap_s=-1.0)
    with pytest.raises(ValueError, match="'linear' or 'hermite'"):
        bridge_gaps(t_s, np.sin(t_s), valid, method="spline")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="valid"):
        bridge_gaps(t_s, np.sin(t_s), valid[:-1])


def test_hermite_follows_curved_motion_better_than_linear() -> None:
    t_s, valid = _with_gaps(90, [(30, 38)])
    phase = 2 * np.pi * 0.8 * t_s
    uv_px = np.stack([320 + 80 * np.sin(phase), 240 + 60 * np.cos(phase)], axis=1)
    lin, _ = bridge_gaps(t_s, uv_px, valid, method="linear")
    her, _ = bridge_gaps(t_s, uv_px, valid, method="hermite")
    err_lin = np.abs(lin[30:38] - uv_px[30:38]).max()
    err_her = np.abs(her[30:38] - uv_px[30:38]).max()
    assert err_her < 0.25 * err_lin


def test_a_single_landmark_missing_inside_valid_frames_is_bridged_alone() -> None:
    t_s = np.arange(50) / FPS
    valid = np.ones(50, bool)
    x = np.stack([t_s, 2 * t_s], axis=1)[:, None, :].repeat(21, axis=1)
    x[10:14, 8] = np.nan  # index tip without depth for 4 frames: short, bridged
    x[20:40, 4] = np.nan  # thumb tip for 20 frames: too long, stays NaN
    out, bridged = bridge_gaps(t_s, x, valid)
    assert not bridged.any()  # no frame was invalid
    np.testing.assert_allclose(out[10:14, 8], np.stack([t_s[10:14], 2 * t_s[10:14]], axis=1))
    assert np.isnan(out[20:40, 4]).all()
    assert np.isfinite(np.delete(out, 4, axis=1)).all()


@pytest.mark.parametrize("method", ["linear", "hermite"])
def test_per_landmark_validity_bridges_each_landmark_as_alone(method: str) -> None:
    """``valid`` (T, 21): every landmark's gaps are its own, exactly as bridging it alone."""
    rng = np.random.default_rng(1)
    t_s = np.arange(120) / FPS
    x = np.cumsum(rng.normal(0.0, 0.01, (120, 21, 3)), axis=0)
    valid = rng.random((120, 21)) > 0.2
    valid[30:45, 3] = False  # 15 frames: too long
    valid[60:66, 4] = False  # 6 frames: bridged
    x[80:82, 5, 2] = np.nan  # one coordinate without depth inside valid frames
    out, bridged = bridge_gaps(t_s, x, valid, max_gap_s=0.3, method=method)  # type: ignore[arg-type]
    assert bridged.shape == (120, 21)
    for j in range(21):
        alone, bridged_alone = bridge_gaps(t_s, x[:, j], valid[:, j], max_gap_s=0.3, method=method)  # type: ignore[arg-type]
        np.testing.assert_array_equal(out[:, j], alone)
        np.testing.assert_array_equal(bridged[:, j], bridged_alone)
    assert bridged[60:66, 4].all() and not bridged[30:45, 3].any()
