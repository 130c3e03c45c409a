"""Gripper angle: the paper's formula, clamps, modes, fallback hierarchy, hold on loss, hysteresis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lerobot_handshadow.convert.retarget.gripper import (
    GripperConfig,
    GripperEstimator,
    GripperSource,
    estimate_gripper,
    gripper_angles,
    opening_angle,
    opening_angles,
    phi_for_angle,
)

ALL = np.ones(21, dtype=bool)


def _hand(phi_rad: float, knuckle_phi_rad: float | None = None) -> np.ndarray:
    """Landmarks with the MCP midpoint at (0.1, 0.2, 0.3) and tips (4, 8) / knuckles (3, 7) opening by
    the given angles, symmetric about +y."""
    c = np.array([0.1, 0.2, 0.3])
    p = np.tile(c, (21, 1)) + np.random.default_rng(0).normal(0, 0.02, (21, 3))
    p[2], p[5] = c - np.array([0.02, 0, 0]), c + np.array([0.02, 0, 0])

    def ray(angle: float, length: float) -> np.ndarray:
        return length * np.array([np.sin(angle), np.cos(angle), 0.0])

    p[4], p[8] = c + ray(-phi_rad / 2, 0.07), c + ray(phi_rad / 2, 0.08)
    k = phi_rad if knuckle_phi_rad is None else knuckle_phi_rad
    p[3], p[7] = c + ray(-k / 2, 0.04), c + ray(k / 2, 0.05)
    return p


def _without(*missing: int) -> np.ndarray:
    mask = ALL.copy()
    mask[list(missing)] = False
    return mask


def test_opening_angle_is_the_angle_at_the_mcp_midpoint() -> None:
    for phi in (0.1, 0.5, 1.0, 1.4):
        measured, source = opening_angle(_hand(phi), ALL)
        assert measured == pytest.approx(phi, abs=1e-12) and source is GripperSource.TIPS
    assert opening_angle(_hand(2.2), ALL)[0] == pytest.approx(math.pi / 2)  # clamped to [0, π/2]


@pytest.mark.parametrize(("mode", "phi", "expected"), [
    ("normal", 0.8, 0.8),
    ("normal", 0.05, 0.087),  # lower clamp
    ("normal", 2.0, math.pi / 2),  # φ clamp, below the 1.658 clamp
    ("offset", 0.8, 0.8 - 0.175),
    ("offset", 0.2, 0.087),
    ("offset", 2.0, math.pi / 2 - 0.175),
    ("binary", 1.2, 1.658),
    ("binary", 0.9, 0.087),
])
def test_modes_and_clamps(mode: str, phi: float, expected: float) -> None:
    estimate = GripperEstimator(GripperConfig(mode=mode)).update(_hand(phi), ALL)
    assert estimate.angle_rad == pytest.approx(expected, abs=1e-12)
    assert estimate.source is GripperSource.TIPS


def test_fallback_hierarchy_and_hold_on_loss() -> None:
    est = GripperEstimator(GripperConfig(mode="normal"))
    first = est.update(None, None)  # nothing seen yet: mid-open
    assert first.source is GripperSource.DEFAULT and first.angle_rad == pytest.approx((0.087 + 1.658) / 2)
    assert est.update(_hand(0.6), _without(0, 1, 2, 3, 4, 5, 6, 7, 8)).source is GripperSource.DEFAULT
    tips = est.update(_hand(0.9, knuckle_phi_rad=0.4), ALL)
    assert tips.source is GripperSource.TIPS and tips.angle_rad == pytest.approx(0.9)
    knuckles = est.update(_hand(0.9, knuckle_phi_rad=0.4), _without(8))  # index tip missing
    assert knuckles.source is GripperSource.KNUCKLES and knuckles.angle_rad == pytest.approx(0.4)
    held = est.update(_hand(1.3), _without(4, 7))  # neither pair complete
    assert held.source is GripperSource.HOLD and held.angle_rad == pytest.approx(0.4)
    lost = est.update(None, None)  # tracking lost: the gripper holds, it does not open
    assert lost.source is GripperSource.HOLD and lost.angle_rad == pytest.approx(0.4)
    no_mcp = est.update(_hand(1.3), _without(2))  # no vertex
    assert no_mcp.source is GripperSource.HOLD
    est.reset()
    assert est.update(None, None).source is GripperSource.DEFAULT


def test_binary_hysteresis_does_not_chatter() -> None:
    config = GripperConfig(mode="binary", binary_threshold_rad=math.radians(60),
                           binary_hysteresis_rad=math.radians(8))
    est = GripperEstimator(config)
    near = math.radians(60) + math.radians(3.5) * np.sin(np.arange(40))  # ±3.5° around the threshold
    outputs = [est.update(_hand(phi), ALL).angle_rad for phi in [math.radians(70), *near]]
    assert set(outputs) == {config.max_rad}  # started open, stays open inside the band
    assert est.update(_hand(math.radians(55)), ALL).angle_rad == config.min_rad  # beyond the band: closes
    outputs = [est.update(_hand(phi), ALL).angle_rad for phi in near]
    assert set(outputs) == {config.min_rad}
    assert est.update(_hand(math.radians(65)), ALL).angle_rad == config.max_rad
    # Without hysteresis the same signal chatters.
    plain = GripperEstimator(GripperConfig(mode="binary", binary_hysteresis_rad=0.0))
    assert len({plain.update(_hand(phi), ALL).angle_rad for phi in near}) == 2


def test_binary_holds_its_state_when_lost() -> None:
    est = GripperEstimator(GripperConfig(mode="binary"))
    assert est.update(_hand(0.3), ALL).angle_rad == 0.087
    assert est.update(None, None).angle_rad == 0.087
    assert est.update(_hand(math.radians(62)), ALL).angle_rad == 0.087  # inside the band: stays closed


def test_estimate_gripper_over_a_recording() -> None:
    phis = [0.4, 0.6, None, 1.0, None]
    p = np.stack([_hand(phi or 0.0) for phi in phis])
    valid = np.stack([ALL if phi is not None else ~ALL for phi in phis])
    angles, sources = estimate_gripper(p, valid, GripperConfig(mode="normal"))
    np.testing.assert_allclose(angles, [0.4, 0.6, 0.6, 1.0, 1.0])
    assert sources == [GripperSource.TIPS, GripperSource.TIPS, GripperSource.HOLD, GripperSource.TIPS,
                       GripperSource.HOLD]


@pytest.mark.parametrize("mode", ["normal", "offset", "binary"])
def test_whole_track_equals_the_streaming_estimator(mode: str) -> None:
    """Offline (array operations over the track) and streaming (frame by frame) give the same angles
    and sources: tips, knuckles, hold, mid-open before the first measurement, binary hysteresis."""
    rng = np.random.default_rng(3)
    T = 80
    phis = math.radians(60.0) + math.radians(10.0) * np.sin(np.arange(T) / 4.0) + rng.normal(0, 0.02, T)
    p = np.stack([_hand(phi, knuckle_phi_rad=phi - 0.1) for phi in phis])
    valid = np.ones((T, 21), dtype=bool)
    valid[:3] = False  # nothing seen yet: mid-open
    valid[10:14, 8] = False  # index tip missing: knuckles
    valid[20:26] = False  # tracking lost: hold
    valid[30:33, [4, 7]] = False  # neither pair: hold
    p[40, 4] = np.nan  # flagged valid but not finite: as if missing (knuckles)
    config = GripperConfig(mode=mode)
    angles, sources = estimate_gripper(p, valid, config)
    est = GripperEstimator(config)
    streamed = [est.update(p[t], valid[t]) for t in range(T)]
    np.testing.assert_array_equal(angles, [e.angle_rad for e in streamed])
    assert sources == [e.source for e in streamed]
    assert set(sources) == set(GripperSource)
    if mode == "binary":  # the track crosses the band several times
        assert len(np.flatnonzero(np.diff(angles))) >= 2
    phi, from_tips = opening_angles(p, valid, config)
    np.testing.assert_array_equal(gripper_angles(phi, config), angles)
    assert not from_tips[40] and np.isfinite(phi[40])


def test_phi_for_angle_inverts_the_mapping() -> None:
    for mode in ("normal", "offset"):
        config = GripperConfig(mode=mode)
        for angle in np.linspace(0.1, 1.39, 12):
            phi = phi_for_angle(angle, config)
            recovered = GripperEstimator(config).update(_hand(phi), ALL).angle_rad
            assert recovered == pytest.approx(angle, abs=1e-12)
        assert phi_for_angle(config.min_rad, config) == 0.0  # the closed clamp: tips together
    with pytest.raises(ValueError, match="not producible"):
        phi_for_angle(1.5, GripperConfig(mode="offset"))


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="mode"):
        GripperConfig(mode="sticky")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="min_rad < max_rad"):
        GripperConfig(min_rad=1.0, max_rad=0.5)
    with pytest.raises(ValueError, match=r"\(21, 3\)"):
        opening_angle(np.zeros((20, 3)), np.ones(20, dtype=bool))
