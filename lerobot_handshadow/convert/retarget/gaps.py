"""Bridge short gaps in a track ``(T, ...)``: frames where the hand was lost for a moment.

Interior gaps (a valid sample before and after) whose missing time is at most ``max_gap_s``
are interpolated; longer gaps, and gaps at the start or end of the recording, stay NaN and
invalid: nothing is ever extrapolated or invented. The missing time of a gap is
``t_s[next valid] − t_s[last valid] − frame period`` (``n_missing / fps`` at a constant rate:
at 30 fps the 0.3 s default bridges up to 9 missing frames).

Decision: the pipeline bridges and smooths landmarks in 3-D, in the camera optical frame, after
deprojection (``p_cam_m``), not in pixels. The depth read at a missed or occluded frame is not
trustworthy, and smoothing in 3-D also removes depth noise. The functions here and in
:mod:`~lerobot_handshadow.convert.retarget.filters` are generic over ``(T, ...)``, so they work on
``uv_px`` just as well (the paper's 2-D pixel EMA is ``filters.ema(uv_px, valid, 0.8)``).

Validity is per frame (``valid`` (T,)) or per frame and item (e.g. ``(T, 21)`` for landmarks), and
per element: a NaN element inside a valid frame (e.g. one landmark without depth) is bridged on its
own when its own gap is short enough. Every element's gaps are found and filled at once (array
operations over all elements, no loop over landmarks).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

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


def _fill_short_gaps(
    t_s: np.ndarray, x: np.ndarray, known: np.ndarray, period_s: float, config: GapBridgingConfig
) -> np.ndarray:
    """Fill the short interior gaps of every column of ``x`` ``(T, N)`` (``known`` ``(T, N)`` marks its
    usable samples), all columns at once. Returns ``x`` with NaN wherever a sample stays missing."""
    T = len(t_s)
    out = np.where(known, x, np.nan)
    index = np.arange(T)[:, None]
    prev = np.maximum.accumulate(np.where(known, index, -1), axis=0)
    nxt = np.minimum.accumulate(np.where(known, index, T)[::-1], axis=0)[::-1]
    interior = ~known & (prev >= 0) & (nxt < T)
    rows, cols = np.nonzero(interior)
    prev, nxt = prev[rows, cols], nxt[rows, cols]
    short = t_s[nxt] - t_s[prev] - period_s <= config.max_gap_s + 1e-9 * period_s
    rows, cols, prev, nxt = rows[short], cols[short], prev[short], nxt[short]
    if len(rows) == 0:
        return out
    h_s = t_s[nxt] - t_s[prev]
    w = (t_s[rows] - t_s[prev]) / h_s
    x0, x1 = x[prev, cols], x[nxt, cols]
    if config.method == "linear":
        out[rows, cols] = (1.0 - w) * x0 + w * x1
        return out
    secant = (x1 - x0) / h_s
    before = np.maximum(prev - 1, 0)
    after = np.minimum(nxt + 1, T - 1)
    has_before = (prev > 0) & known[before, cols]
    has_after = (nxt < T - 1) & known[after, cols]
    with np.errstate(invalid="ignore", divide="ignore"):
        m0 = np.where(has_before, (x0 - x[before, cols]) / (t_s[prev] - t_s[before]), secant)
        m1 = np.where(has_after, (x[after, cols] - x1) / (t_s[after] - t_s[nxt]), secant)
    w2, w3 = w * w, w * w * w
    filled = (2 * w3 - 3 * w2 + 1) * x0 + (w3 - 2 * w2 + w) * h_s * m0
    filled += (-2 * w3 + 3 * w2) * x1 + (w3 - w2) * h_s * m1
    out[rows, cols] = filled
    return out


def bridge_gaps(
    t_s: np.ndarray,
    x: np.ndarray,
    valid: np.ndarray,
    max_gap_s: float = 0.3,
    method: InterpolationMethod = "linear",
) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate short interior gaps of ``x`` ``(T, ...)`` sampled at ``t_s`` ``(T,)`` seconds.

    ``valid`` is per frame ``(T,)``, or per frame and item: a leading part of ``x``'s shape, e.g.
    ``(T, 21)`` for landmarks ``(T, 21, 3)``, where each landmark's gaps are its own. Returns
    ``(x_bridged, bridged)``: ``x_bridged`` has ``x``'s shape and unit, NaN wherever a sample stays
    missing (every item that was invalid and is not bridged is all NaN); ``bridged`` (``valid``'s
    shape) marks the invalid frames (items) that are now complete. The new validity is
    ``valid | bridged``.
    """
    config = GapBridgingConfig(max_gap_s, method)
    x = np.asarray(x, dtype=np.float64)
    t_s = np.asarray(t_s, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    T = x.shape[0] if x.ndim else 0
    if x.ndim == 0 or t_s.shape != (T,) or valid.ndim == 0 or valid.shape != x.shape[: valid.ndim]:
        raise ValueError(
            f"bridge_gaps needs x (T, ...), t_s (T,) and valid (T,) or a leading part of x's shape: got x "
            f"{x.shape}, t_s {t_s.shape}, valid {valid.shape}"
        )
    if T > 1 and np.any(np.diff(t_s) <= 0.0):
        bad = int(np.flatnonzero(np.diff(t_s) <= 0.0)[0])
        raise ValueError(f"t_s must increase strictly: t_s[{bad + 1}]={t_s[bad + 1]} after {t_s[bad]}")
    item_shape = x.shape[: valid.ndim]
    flat = x.reshape(T, -1)
    if T == 0 or flat.shape[1] == 0:
        return np.full_like(x, np.nan), np.zeros(item_shape, dtype=bool)
    period_s = float(np.median(np.diff(t_s))) if T > 1 else 0.0
    per_element = valid.reshape(item_shape + (1,) * (x.ndim - valid.ndim))
    known = (per_element & np.isfinite(x)).reshape(T, -1)
    out = _fill_short_gaps(t_s, flat, known, period_s, config).reshape(x.shape)
    complete = np.isfinite(out).reshape((*item_shape, -1)).all(axis=-1)
    bridged = ~valid & complete
    out[~valid & ~complete] = np.nan
    return out, bridged
