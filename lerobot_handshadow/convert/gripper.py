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


def opening_angle(p_m: np.ndarray, valid: np.ndarray, config: GripperConfig = GripperConfig()) -> tuple[
    float, GripperSource
] | None:
    """``φ`` (rad, clamped to ``[0, φ_max]``) from tips, else knuckles, with its source; None when
    neither pair (nor both MCPs) is valid. ``p_m`` (21, 3) in any metric frame."""
    if p_m.shape != (NUM_LANDMARKS, 3) or valid.shape != (NUM_LANDMARKS,):
        raise ValueError(f"expected landmarks (21, 3) and valid (21,), got {p_m.shape} and {valid.shape}")
    if not (valid[THUMB_MCP] and valid[INDEX_MCP]):
        return None
    c = 0.5 * (p_m[THUMB_MCP] + p_m[INDEX_MCP])
    pairs = ((THUMB_TIP, INDEX_TIP, GripperSource.TIPS), (THUMB_IP, INDEX_DIP, GripperSource.KNUCKLES))
    for a, b, source in pairs:
        if not (valid[a] and valid[b]):
            continue
        u, v = p_m[a] - c, p_m[b] - c
        nu, nv = math.sqrt(u @ u), math.sqrt(v @ v)
        if min(nu, nv) < config.min_vector_m:
            continue
        phi = math.acos(max(-1.0, min(1.0, float(u @ v) / (nu * nv))))
        return min(max(phi, 0.0), config.phi_max_rad), source
    return None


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
            half = 0.5 * cfg.binary_hysteresis_rad
            if self._binary_open is None:
                self._binary_open = phi >= cfg.binary_threshold_rad
            elif self._binary_open and phi < cfg.binary_threshold_rad - half:
                self._binary_open = False
            elif not self._binary_open and phi > cfg.binary_threshold_rad + half:
                self._binary_open = True
            return cfg.max_rad if self._binary_open else cfg.min_rad
        angle = phi + cfg.offset_rad if cfg.mode == "offset" else phi
        return min(max(angle, cfg.min_rad), cfg.max_rad)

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


def estimate_gripper(
    p_m: np.ndarray, valid: np.ndarray, config: GripperConfig = GripperConfig()
) -> tuple[np.ndarray, list[GripperSource]]:
    """Whole recording: landmarks (T, 21, 3), validity (T, 21) → angles (T,) rad and sources."""
    estimator = GripperEstimator(config)
    estimates = [estimator.update(p, v) for p, v in zip(p_m, valid, strict=True)]
    return np.array([e.angle_rad for e in estimates]), [e.source for e in estimates]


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
