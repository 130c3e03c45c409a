"""Gripper joint angle from the thumb–index opening (REFERENCE §1 step 6).

``φ`` = angle at the MCP midpoint ``c`` (the paper's target position) between ``thumb tip − c``
and ``index tip − c``, clamped to ``[0, φ_max]``. Modes:

* ``"normal"``: gripper angle = ``φ``;
* ``"offset"``: gripper angle = ``φ + offset_rad`` (paper: −0.175 rad);
* ``"binary"``: fully open (``max_rad``) or closed (``min_rad``), ``φ`` against ``binary_threshold_rad``
  with a hysteresis band so values near the threshold do not chatter;

then clamped to ``[min_rad, max_rad]``. Fallbacks per frame: tips (4, 8) → knuckles (thumb IP 3,
index DIP 7) → hold the last output → mid-open ``(min_rad + max_rad) / 2`` before any valid angle.
When tracking is lost the gripper holds; it never opens by itself. Angles are the gripper joint's
radians (``so101.joints_to_action`` maps them to follower units).

Offline, a whole track is done at once: :func:`opening_angles` (φ of every frame) then
:func:`gripper_angles` (mapping, hysteresis and hold as array operations); :class:`GripperEstimator`
is the same frame by frame for streaming use.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Literal

import numpy as np

from lerobot_handshadow.types import NUM_LANDMARKS

THUMB_MCP, THUMB_IP, THUMB_TIP, INDEX_MCP, INDEX_DIP, INDEX_TIP = 2, 3, 4, 5, 7, 8


@dataclass(frozen=True)
class GripperConfig:
    """Gripper estimation parameters (paper defaults)."""

    mode: Literal["normal", "binary", "offset"] = "offset"
    """``"offset"`` is the paper's pipeline (φ − 0.175 rad); ``"normal"`` passes φ through."""
    phi_max_rad: float = math.pi / 2
    """``φ`` is clamped to ``[0, phi_max_rad]`` first."""
    offset_rad: float = -0.175
    """Added to ``φ`` in ``"offset"`` mode."""
    min_rad: float = 0.087
    """Final clamp, lower (closed)."""
    max_rad: float = 1.658
    """Final clamp, upper (open)."""
    binary_threshold_rad: float = math.radians(60.0)
    """``"binary"``: ``φ`` above opens, below closes."""
    binary_hysteresis_rad: float = math.radians(8.0)
    """``"binary"``: full width of the dead band centred on the threshold."""
    min_vector_m: float = 1e-3
    """Tip/knuckle closer than this to ``c`` makes the angle undefined (falls back)."""

    def __post_init__(self) -> None:
        if self.mode not in ("normal", "binary", "offset"):
            raise ValueError(f"GripperConfig.mode must be 'normal', 'binary' or 'offset', got {self.mode!r}")
        if not self.min_rad < self.max_rad:
            raise ValueError(f"GripperConfig needs min_rad < max_rad, got {self.min_rad} and {self.max_rad}")
        if self.binary_hysteresis_rad < 0.0:
            raise ValueError(
                f"GripperConfig.binary_hysteresis_rad must be ≥ 0, got {self.binary_hysteresis_rad}"
            )

    @property
    def mid_open_rad(self) -> float:
        return 0.5 * (self.min_rad + self.max_rad)


class GripperSource(StrEnum):
    """Where a frame's gripper angle came from."""

    TIPS = "tips"
    KNUCKLES = "knuckles"
    HOLD = "hold"
    DEFAULT = "default"


@dataclass(frozen=True)
class GripperEstimate:
    angle_rad: float
    """Gripper joint angle (rad)."""
    source: GripperSource
    phi_rad: float | None
    """The measured, clamped opening angle this frame (None when held / default)."""


def opening_angles(
    p_m: np.ndarray, valid: np.ndarray, config: GripperConfig = GripperConfig()
) -> tuple[np.ndarray, np.ndarray]:
    """``φ`` of every frame of a track: landmarks ``p_m`` (T, 21, 3) in any metric frame with ``valid``
    (T, 21) (a non-finite landmark counts as missing).

    Returns ``phi_rad`` (T,), clamped to ``[0, φ_max]``, NaN where neither the tips nor the knuckles
    (nor both MCPs) give an angle, and ``from_tips`` (T,) bool (else from the knuckles).
    """
    p_m, valid = np.asarray(p_m, dtype=np.float64), np.asarray(valid, dtype=bool)
    if p_m.ndim != 3 or p_m.shape[1:] != (NUM_LANDMARKS, 3) or valid.shape != p_m.shape[:2]:
        raise ValueError(
            f"expected landmarks (T, 21, 3) and valid (T, 21), got {p_m.shape} and {valid.shape}"
        )
    valid = valid & np.isfinite(p_m).all(axis=2)
    c = 0.5 * (p_m[:, THUMB_MCP] + p_m[:, INDEX_MCP])
    has_vertex = valid[:, THUMB_MCP] & valid[:, INDEX_MCP]
    phi = np.full(len(p_m), np.nan)
    from_tips = np.zeros(len(p_m), dtype=bool)
    for a, b, tips in ((THUMB_TIP, INDEX_TIP, True), (THUMB_IP, INDEX_DIP, False)):
        u, v = p_m[:, a] - c, p_m[:, b] - c
        nu, nv = np.sqrt(np.vecdot(u, u)), np.sqrt(np.vecdot(v, v))  # as `u @ u` on one frame
        with np.errstate(divide="ignore", invalid="ignore"):
            angle = np.arccos(np.clip(np.vecdot(u, v) / (nu * nv), -1.0, 1.0))
        use = np.isnan(phi) & has_vertex & valid[:, a] & valid[:, b]
        use &= np.minimum(nu, nv) >= config.min_vector_m
        phi[use] = np.minimum(np.maximum(angle[use], 0.0), config.phi_max_rad)
        from_tips |= use & tips
    return phi, from_tips


def opening_angle(p_m: np.ndarray, valid: np.ndarray, config: GripperConfig = GripperConfig()) -> tuple[
    float, GripperSource
] | None:
    """``φ`` (rad, clamped to ``[0, φ_max]``) from tips, else knuckles, with its source; None when
    neither pair (nor both MCPs) is valid. ``p_m`` (21, 3) in any metric frame."""
    p_m, valid = np.asarray(p_m, dtype=np.float64), np.asarray(valid, dtype=bool)
    if p_m.shape != (NUM_LANDMARKS, 3) or valid.shape != (NUM_LANDMARKS,):
        raise ValueError(f"expected landmarks (21, 3) and valid (21,), got {p_m.shape} and {valid.shape}")
    phi, from_tips = opening_angles(p_m[None], valid[None], config)
    if np.isnan(phi[0]):
        return None
    return float(phi[0]), GripperSource.TIPS if from_tips[0] else GripperSource.KNUCKLES


def _continuous_angle(phi: np.ndarray | float, config: GripperConfig) -> np.ndarray | float:
    """The normal / offset mapping of ``φ``, clamped to ``[min_rad, max_rad]``."""
    angle = phi + config.offset_rad if config.mode == "offset" else phi
    return np.minimum(np.maximum(angle, config.min_rad), config.max_rad)


def _binary_decision(phi: np.ndarray | float, config: GripperConfig) -> np.ndarray:
    """Binary mode: 1 (open) above the hysteresis band, 0 (closed) below it, −1 (keep) inside."""
    half = 0.5 * config.binary_hysteresis_rad
    above, below = phi > config.binary_threshold_rad + half, phi < config.binary_threshold_rad - half
    return np.where(above, 1, np.where(below, 0, -1))


class GripperEstimator:
    """Stateful per-frame gripper angle (hold on loss, binary hysteresis)."""

    def __init__(self, config: GripperConfig = GripperConfig()) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget the held angle and the binary state (a new recording)."""
        self._last_rad: float | None = None
        self._binary_open: bool | None = None

    def _map(self, phi: float) -> float:
        cfg = self.config
        if cfg.mode == "binary":
            decision = int(_binary_decision(phi, cfg))
            if self._binary_open is None:
                self._binary_open = phi >= cfg.binary_threshold_rad
            elif decision >= 0:
                self._binary_open = bool(decision)
            return cfg.max_rad if self._binary_open else cfg.min_rad
        return float(_continuous_angle(phi, cfg))

    def update(self, p_m: np.ndarray | None, valid: np.ndarray | None) -> GripperEstimate:
        """One frame: landmarks (21, 3) in a metric frame and their validity, or None when no hand."""
        measured = None if p_m is None or valid is None else opening_angle(p_m, valid, self.config)
        if measured is not None:
            phi, source = measured
            self._last_rad = self._map(phi)
            return GripperEstimate(self._last_rad, source, phi)
        if self._last_rad is not None:
            return GripperEstimate(self._last_rad, GripperSource.HOLD, None)
        return GripperEstimate(self.config.mid_open_rad, GripperSource.DEFAULT, None)


def gripper_angles(phi_rad: np.ndarray, config: GripperConfig = GripperConfig()) -> np.ndarray:
    """Gripper joint angles (T,) rad of a whole track of openings ``phi_rad`` (T,) (NaN: no measurement),
    what :class:`GripperEstimator` gives frame by frame from a fresh state: the mode's mapping (binary:
    with hysteresis, the first measurement opens at or above the threshold), the last output held
    where ``φ`` is missing, mid-open before the first measurement."""
    phi_rad = np.asarray(phi_rad, dtype=np.float64)
    measured = np.isfinite(phi_rad)
    index = np.arange(len(phi_rad))
    if config.mode == "binary":
        decision = np.where(measured, _binary_decision(phi_rad, config), -1)
        if measured.any():
            first = int(np.argmax(measured))
            decision[first] = int(phi_rad[first] >= config.binary_threshold_rad)
        last = np.maximum.accumulate(np.where(decision >= 0, index, -1))
        mapped = np.where(decision[np.maximum(last, 0)] == 1, config.max_rad, config.min_rad)
    else:
        last = np.maximum.accumulate(np.where(measured, index, -1))
        mapped = _continuous_angle(phi_rad[np.maximum(last, 0)], config)
    return np.where(last >= 0, mapped, config.mid_open_rad)


def estimate_gripper(
    p_m: np.ndarray, valid: np.ndarray, config: GripperConfig = GripperConfig()
) -> tuple[np.ndarray, list[GripperSource]]:
    """Whole recording: landmarks (T, 21, 3), validity (T, 21) → angles (T,) rad and sources."""
    phi_rad, from_tips = opening_angles(p_m, valid, config)
    measured = np.isfinite(phi_rad)
    seen = np.maximum.accumulate(measured)
    code = np.where(measured, np.where(from_tips, 0, 1), np.where(seen, 2, 3))
    order = (GripperSource.TIPS, GripperSource.KNUCKLES, GripperSource.HOLD, GripperSource.DEFAULT)
    return gripper_angles(phi_rad, config), [order[k] for k in code]


def phi_for_angle(angle_rad: float, config: GripperConfig = GripperConfig()) -> float:
    """Inverse of the normal/offset mapping: the smallest opening ``φ`` that yields ``angle_rad``
    (0, tips together, for the closed clamp; binary mode inverts like normal). Raises when
    ``angle_rad`` is outside what the clamps allow."""
    shift = config.offset_rad if config.mode == "offset" else 0.0
    lo = max(config.min_rad, shift)
    hi = min(config.max_rad, config.phi_max_rad + shift)
    if not lo - 1e-9 <= angle_rad <= hi + 1e-9:
        raise ValueError(
            f"gripper angle {angle_rad:.4f} rad is not producible in {config.mode!r} mode: "
            f"the clamps allow [{lo:.4f}, {hi:.4f}] rad"
        )
    if angle_rad <= config.min_rad:
        return 0.0
    return min(max(angle_rad - shift, 0.0), config.phi_max_rad)
