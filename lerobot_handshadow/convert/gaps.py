"""Bridge short gaps in a track ``(T, ...)``: frames where the hand was lost for a moment.

Interior gaps (a valid sample before and after) whose missing time is at most ``max_gap_s``
are interpolated; longer gaps, and gaps at the start or end of the recording, stay NaN and
invalid: nothing is ever extrapolated or invented. The missing time of a gap is
``t_s[next valid] − t_s[last valid] − frame period`` (``n_missing / fps`` at a constant rate:
at 30 fps the 0.3 s default bridges up to 9 missing frames).

Decision: the pipeline bridges and smooths landmarks in 3-D, in the camera optical frame, after
deprojection (``p_cam_m``), not in pixels. The depth read at a missed or occluded frame is not
trustworthy, and smoothing in 3-D also removes depth noise. The functions here and in
:mod:`~lerobot_handshadow.convert.filters` are generic over ``(T, ...)``, so they work on
``uv_px`` just as well (the paper's 2-D pixel EMA is ``filters.ema(uv_px, valid, 0.8)``).

Validity is per frame (``valid``) and per element: a NaN element inside a valid frame (e.g. one
landmark without depth) is bridged on its own when its own gap is short enough.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from lerobot_handshadow.convert.filters import valid_runs

InterpolationMethod = Literal["linear", "hermite"]


@dataclass
class GapBridgingConfig:
    """How :func:`bridge_gaps` fills short gaps."""

    max_gap_s: float = 0.3
    """Longest missing time (s) that is interpolated; longer gaps stay missing."""
    method: InterpolationMethod = "linear"
    """``linear``, or ``hermite``: cubic Hermite with end slopes from the neighbouring frames."""

    def __post_init__(self) -> None:
        if self.max_gap_s < 0.0:
            raise ValueError(f"GapBridgingConfig.max_gap_s must be >= 0 s, got {self.max_gap_s}")
        if self.method not in ("linear", "hermite"):
            raise ValueError(f"GapBridgingConfig.method must be 'linear' or 'hermite', got {self.method!r}")


def _fill_pattern(
    t_s: np.ndarray, x: np.ndarray, known: np.ndarray, period_s: float, config: GapBridgingConfig
) -> np.ndarray:
    """Fill the short interior gaps of ``x`` ``(T, N)`` whose columns share the mask ``known`` ``(T,)``."""
    T = len(t_s)
    fill = np.zeros(T, dtype=bool)
    for start, stop in valid_runs(~known):
        if start == 0 or stop == T:
            continue
        if t_s[stop] - t_s[start - 1] - period_s <= config.max_gap_s + 1e-9 * period_s:
            fill[start:stop] = True
    out = np.where(known[:, None], x, np.nan)
    if not fill.any():
        return out
    index = np.arange(T)
    prev = np.maximum.accumulate(np.where(known, index, 0))[fill]
    nxt = np.minimum.accumulate(np.where(known, index, T - 1)[::-1])[::-1][fill]
    h_s = t_s[nxt] - t_s[prev]
    w = ((t_s[fill] - t_s[prev]) / h_s)[:, None]
    x0, x1 = x[prev], x[nxt]
    if config.method == "linear":
        out[fill] = (1.0 - w) * x0 + w * x1
        return out
    secant = (x1 - x0) / h_s[:, None]
    before = np.maximum(prev - 1, 0)
    after = np.minimum(nxt + 1, T - 1)
    has_before = ((prev > 0) & known[before])[:, None]
    has_after = ((nxt < T - 1) & known[after])[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        m0 = np.where(has_before, (x0 - x[before]) / (t_s[prev] - t_s[before])[:, None], secant)
        m1 = np.where(has_after, (x[after] - x1) / (t_s[after] - t_s[nxt])[:, None], secant)
    w2, w3 = w * w, w * w * w
    hs = h_s[:, None]
    out[fill] = (2 * w3 - 3 * w2 + 1) * x0 + (w3 - 2 * w2 + w) * hs * m0
    out[fill] += (-2 * w3 + 3 * w2) * x1 + (w3 - w2) * hs * m1
    return out


def bridge_gaps(
    t_s: np.ndarray,
    x: np.ndarray,
    valid: np.ndarray,
    max_gap_s: float = 0.3,
    method: InterpolationMethod = "linear",
) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate short interior gaps of ``x`` ``(T, ...)`` sampled at ``t_s`` ``(T,)`` seconds.

    Returns ``(x_bridged, bridged)``: ``x_bridged`` has ``x``'s shape and unit, NaN wherever a
    sample stays missing (every frame that was invalid and is not bridged is all NaN);
    ``bridged`` ``(T,)`` bool marks the frames that were invalid and are now filled. The new
    per-frame validity is ``valid | bridged``.
    """
    config = GapBridgingConfig(max_gap_s, method)
    x = np.asarray(x, dtype=np.float64)
    t_s = np.asarray(t_s, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    T = x.shape[0] if x.ndim else 0
    if x.ndim == 0 or t_s.shape != (T,) or valid.shape != (T,):
        raise ValueError(
            f"bridge_gaps needs x (T, ...), t_s (T,) and valid (T,): got x {x.shape}, "
            f"t_s {t_s.shape}, valid {valid.shape}"
        )
    if T > 1 and np.any(np.diff(t_s) <= 0.0):
        bad = int(np.flatnonzero(np.diff(t_s) <= 0.0)[0])
        raise ValueError(f"t_s must increase strictly: t_s[{bad + 1}]={t_s[bad + 1]} after {t_s[bad]}")
    flat = x.reshape(T, -1)
    out = np.full_like(flat, np.nan)
    if T == 0 or flat.shape[1] == 0:
        return out.reshape(x.shape), np.zeros(T, dtype=bool)
    period_s = float(np.median(np.diff(t_s))) if T > 1 else 0.0
    known = valid[:, None] & np.isfinite(flat)
    patterns, inverse = np.unique(known, axis=1, return_inverse=True)
    inverse = inverse.reshape(-1)
    for group in range(patterns.shape[1]):
        cols = np.flatnonzero(inverse == group)
        out[:, cols] = _fill_pattern(t_s, flat[:, cols], patterns[:, group], period_s, config)
    complete = np.isfinite(out).all(axis=1)
    bridged = ~valid & complete
    out[~valid & ~complete] = np.nan
    return out.reshape(x.shape), bridged
