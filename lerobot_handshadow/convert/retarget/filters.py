"""Temporal filters for tracks shaped ``(T, ...)`` (landmarks in px or m, joint angles in rad).

Every offline filter takes the signal ``x`` of shape ``(T, ...)`` and a bool ``valid`` mask, per
frame ``(T,)`` or per frame and item (a leading part of ``x``'s shape, e.g. ``(T, 21)`` for
landmarks ``(T, 21, 3)``). Invalid samples (and NaN elements inside valid ones) never enter a
filter: each run of consecutive valid samples of an element is filtered on its own, and invalid
samples stay NaN in the output. Filters act on every scalar channel independently, so units pass
through unchanged.

* :func:`ema` — the paper's causal exponential moving average (α = 0.8 on landmarks, 0.5 on
  joints). It lags: ``(1 − α) / α`` frames for a ramp.
* :func:`zero_lag_smooth` — the offline default: a 2nd-order Butterworth low-pass run forward and
  backward (zero phase, no lag), with odd-reflection padding and steady-state initial conditions
  so segment edges do not droop. A cutoff the frame rate cannot carry (at or above
  ``MAX_CUTOFF_OF_NYQUIST`` of ``fps / 2``, e.g. the 6 Hz default at 6 fps) is lowered to that
  limit, with one logged note per (cutoff, fps): every default works at every camera rate.
* :class:`OneEuroFilter` — a causal, adaptive streaming filter (Casiez et al., CHI 2012) for a
  live mode: little jitter when still, little lag when moving.
* :class:`SmoothingConfig` + :func:`smooth` — choose one of the above by configuration.
* :func:`estimate_lag_frames` — how many frames a filtered track trails its input.

The recursions are sequential in time but vectorised over all channels and all their runs at once
(:func:`map_runs`).
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

logger = logging.getLogger(__name__)

SmoothingMethod = Literal["zero_lag", "ema", "one_euro", "none"]
MAX_CUTOFF_OF_NYQUIST = 0.8
"""Highest zero-lag cutoff used, as a fraction of the Nyquist frequency ``fps / 2`` (at 15 fps:
6 Hz, the landmark default; at 6 fps: 2.4 Hz)."""


def valid_runs(valid: np.ndarray) -> np.ndarray:
    """``(K, 2)`` int array of ``[start, stop)`` index pairs of the runs of True in a 1-D mask."""
    mask = np.asarray(valid, dtype=bool).ravel()
    edges = np.diff(np.concatenate(([0], mask.view(np.int8), [0])))
    return np.stack((np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)), axis=1)


def _check_track(x: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=np.float64)
    valid = np.asarray(valid, dtype=bool)
    if x.ndim == 0:
        raise ValueError("x must have a time axis: expected shape (T, ...), got a scalar")
    if valid.ndim == 0 or valid.shape != x.shape[: valid.ndim]:
        raise ValueError(
            f"valid must have shape ({x.shape[0]},), one flag per frame of x, or a leading part of x's shape "
            f"{x.shape} (one flag per frame and item), got {valid.shape}"
        )
    return x, valid


def _per_element(valid: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``valid`` (a leading part of ``x``'s shape) broadcast over the remaining axes of ``x``."""
    return valid.reshape(valid.shape + (1,) * (x.ndim - valid.ndim))


def _element_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of True down each column of a ``(T, N)`` mask: ``(column, start, stop)``, three ``(K,)``
    int arrays ordered by column, then start (``[start, stop)`` rows)."""
    edges = np.diff(np.asarray(mask, dtype=np.int8).T, axis=1, prepend=0, append=0)
    column, start = np.nonzero(edges == 1)
    return column, start, np.nonzero(edges == -1)[1]


def map_runs(
    x: np.ndarray, valid: np.ndarray, fn: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> np.ndarray:
    """Apply ``fn(runs, length)`` to the runs of consecutive valid samples of all elements together.

    A sample enters only when its frame (or item: ``valid`` may be per frame and item) is valid and
    it is finite. ``runs`` is ``(L, K)``: run ``k`` down column ``k`` from row 0, rows past its
    ``length[k]`` repeat its last sample; ``fn`` returns an array of that shape whose first
    ``length[k]`` rows of each column are the filtered run. Runs are batched by length (lengths
    within a factor of 2 per call), so the padding costs at most as much as the runs themselves.
    Returns ``x``'s shape, NaN where a sample was not used.
    """
    x, valid = _check_track(x, valid)
    T = x.shape[0]
    flat = x.reshape(T, -1)
    mask = (_per_element(valid, x) & np.isfinite(x)).reshape(T, -1)
    out = np.full_like(flat, np.nan)
    column, start, stop = _element_runs(mask)
    length = stop - start
    octave = np.frexp(length)[1]  # 2^(octave−1) ≤ length < 2^octave
    for batch in np.unique(octave):
        k = np.flatnonzero(octave == batch)
        i = np.arange(int(length[k].max()))[:, None]
        rows = start[k] + np.minimum(i, length[k] - 1)
        inside = i < length[k]
        filtered = fn(flat[rows, column[k]], length[k])
        out[rows[inside], np.broadcast_to(column[k], inside.shape)[inside]] = filtered[inside]
    return out.reshape(x.shape)


def _reverse_runs(runs: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Each column ``k`` of ``runs`` ``(L, K)`` reversed within its first ``length[k]`` rows; rows past
    that are 0."""
    i = np.arange(runs.shape[0])[:, None]
    out = runs[np.clip(length - 1 - i, 0, None), np.arange(runs.shape[1])]
    out[i >= length] = 0.0
    return out


def _dc_initial_state(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """State of a transposed direct-form-II filter at rest under a constant unit input."""
    gain = b.sum() / a.sum()
    return np.cumsum((b[1:] - a[1:] * gain)[::-1])[::-1]


def _lfilter(b: np.ndarray, a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """IIR filter ``(b, a)`` (``a[0] == 1``) along axis 0 of ``(L, N)``, started at rest at ``x[0]``
    (transposed direct form II)."""
    order = len(a) - 1
    feedback = list(a[1:])
    z = list(_dc_initial_state(b, a)[:, None] * x[0])
    y = []
    for bx in zip(*(b[:, None, None] * x), strict=True):  # bx[k] = b[k] · x[n]
        y_n = bx[0] + z[0]
        y.append(y_n)
        z = [bx[k + 1] - feedback[k] * y_n + z[k + 1] for k in range(order - 1)] + [
            bx[order] - feedback[-1] * y_n
        ]
    return np.array(y)


def ema(x: np.ndarray, valid: np.ndarray, alpha: float) -> np.ndarray:
    """Causal EMA ``y_t = α·x_t + (1 − α)·y_{t−1}``, restarted at ``y = x`` on each valid run.

    ``alpha`` in (0, 1]: 1 is no smoothing. Units and shape of ``x`` (``(T, ...)``) are kept;
    ``valid`` is per frame ``(T,)`` or per frame and item (a leading part of ``x``'s shape).
    """
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"ema alpha must be in (0, 1], got {alpha}")
    b = np.array([alpha, 0.0])
    a = np.array([1.0, alpha - 1.0])
    return map_runs(x, valid, lambda runs, _length: _lfilter(b, a, runs))


def butterworth2(cutoff_hz: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Digital 2nd-order Butterworth low-pass ``(b, a)`` (bilinear transform, pre-warped)."""
    if not 0.0 < cutoff_hz < fps / 2.0:
        raise ValueError(f"cutoff_hz must be in (0, fps/2) = (0, {fps / 2.0:g}) Hz, got {cutoff_hz:g} Hz")
    k = math.tan(math.pi * cutoff_hz / fps)
    norm = 1.0 / (1.0 + math.sqrt(2.0) * k + k * k)
    b0 = k * k * norm
    b = np.array([b0, 2.0 * b0, b0])
    a = np.array([1.0, 2.0 * (k * k - 1.0) * norm, (1.0 - math.sqrt(2.0) * k + k * k) * norm])
    return b, a


def _filtfilt(b: np.ndarray, a: np.ndarray, runs: np.ndarray, length: np.ndarray, pad: int) -> np.ndarray:
    """Zero-phase forward-backward filtering of the runs ``(L, K)`` (see :func:`map_runs`).

    The line through each run's end samples is removed first and added back after, and the
    residual (zero at both ends) is extended by odd reflection of ``min(pad, length − 1)`` samples
    at each end: straight lines pass exactly and the ends carry no start-up transient. Runs shorter
    than 3 samples are returned as they are.
    """
    column = np.arange(runs.shape[1])
    i = np.arange(runs.shape[0])[:, None]
    ramp = i * (1.0 / np.maximum(length - 1, 1))  # 0 → 1 along each run (as np.linspace), 1 at its end
    ramp[length - 1, column] = 1.0
    first, last = runs[0], runs[length - 1, column]
    line = first + (last - first) * ramp
    r = runs - line
    # Odd reflection: padded[j] is −r[pad − j] before the run, r[j − pad] on it, −r[2·length + pad − 2 − j]
    # after it, and 0 past the padded length.
    pad_k = np.minimum(pad, length - 1)
    padded_length = length + 2 * pad_k
    j = np.arange(int(padded_length.max()))[:, None]
    lead, tail = j < pad_k, j >= pad_k + length
    src = np.where(lead, pad_k - j, np.where(tail, 2 * length + pad_k - 2 - j, j - pad_k))
    padded = r[np.clip(src, 0, length - 1), column]
    padded = np.where(lead | tail, -padded, padded)
    padded[j >= padded_length] = 0.0
    y = _lfilter(b, a, _reverse_runs(_lfilter(b, a, padded), padded_length))  # y is time-reversed
    out = y[np.clip(length + pad_k - 1 - i, 0, None), column] + line
    return np.where(length < 3, runs, out)


def usable_cutoff_hz(cutoff_hz: float, fps: float) -> float:
    """``cutoff_hz``, lowered to ``MAX_CUTOFF_OF_NYQUIST · fps / 2`` when above it (noted once)."""
    limit_hz = MAX_CUTOFF_OF_NYQUIST * fps / 2.0
    if cutoff_hz <= limit_hz:
        return cutoff_hz
    _note_lowered_cutoff(cutoff_hz, fps, limit_hz)
    return limit_hz


@functools.cache
def _note_lowered_cutoff(cutoff_hz: float, fps: float, limit_hz: float) -> None:
    logger.info(
        "smoothing cutoff %g Hz is not below the Nyquist frequency of %g fps (%g Hz): using %g Hz "
        "(%g of Nyquist); set a lower cutoff_hz to choose another",
        cutoff_hz,
        fps,
        fps / 2.0,
        limit_hz,
        MAX_CUTOFF_OF_NYQUIST,
    )


def zero_lag_smooth(x: np.ndarray, valid: np.ndarray, fps: float, cutoff_hz: float) -> np.ndarray:
    """Non-causal, zero-phase low-pass of a constant-rate track ``(T, ...)`` sampled at ``fps``.

    Forward-backward 2nd-order Butterworth: the combined response is −6 dB at ``cutoff_hz`` and
    has no phase lag. Each valid run is detrended by the line through its end samples and padded
    by odd reflection (one cutoff period, at most the run length − 1): straight-line motion
    passes unchanged up to the run's edges, whose end samples stay at their raw values (as with
    any odd-padded forward-backward filter). Runs of one or two samples are returned as they are.
    A cutoff too high for ``fps`` is lowered (:func:`usable_cutoff_hz`). ``valid`` is per frame
    ``(T,)`` or per frame and item (a leading part of ``x``'s shape); all runs of all elements are
    filtered in one vectorised pass.
    """
    if fps <= 0.0:
        raise ValueError(f"fps must be positive, got {fps}")
    if cutoff_hz <= 0.0:
        raise ValueError(f"cutoff_hz must be positive, got {cutoff_hz:g} Hz")
    cutoff_hz = usable_cutoff_hz(cutoff_hz, fps)
    b, a = butterworth2(cutoff_hz, fps)
    pad = math.ceil(fps / cutoff_hz)
    return map_runs(x, valid, lambda runs, length: _filtfilt(b, a, runs, length, pad))


def _smoothing_factor(cutoff_hz: np.ndarray | float, dt_s: float) -> np.ndarray | float:
    tau_s = 1.0 / (2.0 * math.pi * cutoff_hz)
    return 1.0 / (1.0 + tau_s / dt_s)


class OneEuroFilter:
    """Causal one-euro filter over arrays of any fixed shape, one sample per call.

    Per element, the cutoff rises with the filtered speed: ``f_c = min_cutoff_hz +
    beta·|dx/dt|``, so ``beta`` is in Hz per (unit of x / s). Elements that are NaN are output
    as NaN and restart their state when they come back; :meth:`reset` restarts everything
    (e.g. when the hand is lost).
    """

    def __init__(self, min_cutoff_hz: float = 1.0, beta: float = 0.0, d_cutoff_hz: float = 1.0) -> None:
        if min_cutoff_hz <= 0.0 or d_cutoff_hz <= 0.0 or beta < 0.0:
            raise ValueError(
                "OneEuroFilter needs min_cutoff_hz > 0, d_cutoff_hz > 0 and beta >= 0, got "
                f"min_cutoff_hz={min_cutoff_hz}, d_cutoff_hz={d_cutoff_hz}, beta={beta}"
            )
        self.min_cutoff_hz = min_cutoff_hz
        self.beta = beta
        self.d_cutoff_hz = d_cutoff_hz
        self.reset()

    def reset(self) -> None:
        self._x_hat: np.ndarray | None = None
        self._dx_hat: np.ndarray | None = None
        self._t_s: float | None = None

    def __call__(self, x: np.ndarray, t_s: float) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if self._x_hat is None or self._dx_hat is None or self._t_s is None:
            self._x_hat, self._dx_hat, self._t_s = x.copy(), np.zeros_like(x), t_s
            return x.copy()
        if x.shape != self._x_hat.shape:
            raise ValueError(f"OneEuroFilter got shape {x.shape} after {self._x_hat.shape}; reset() first")
        dt_s = t_s - self._t_s
        if dt_s <= 0.0:
            raise ValueError(f"OneEuroFilter needs increasing t_s: got {t_s} after {self._t_s}")
        finite = np.isfinite(x)
        restart = finite & ~np.isfinite(self._x_hat)
        dx = np.where(restart, 0.0, (x - self._x_hat) / dt_s)
        dx_hat = self._dx_hat + _smoothing_factor(self.d_cutoff_hz, dt_s) * (dx - self._dx_hat)
        dx_hat = np.where(restart, 0.0, dx_hat)
        alpha = _smoothing_factor(self.min_cutoff_hz + self.beta * np.abs(dx_hat), dt_s)
        x_hat = np.where(restart, x, self._x_hat + alpha * (x - self._x_hat))
        self._x_hat = np.where(finite, x_hat, np.nan)
        self._dx_hat = np.where(finite, dx_hat, 0.0)
        self._t_s = t_s
        return self._x_hat.copy()


def one_euro(
    x: np.ndarray, valid: np.ndarray, t_s: np.ndarray, min_cutoff_hz: float, beta: float, d_cutoff_hz: float
) -> np.ndarray:
    """Run :class:`OneEuroFilter` causally over a recorded track ``(T, ...)`` at times ``t_s`` (T,) s;
    each element restarts where a valid run of it begins (``valid`` per frame, or per frame and item)."""
    x, valid = _check_track(x, valid)
    x = np.where(_per_element(valid, x), x, np.nan)
    f = OneEuroFilter(min_cutoff_hz, beta, d_cutoff_hz)
    return np.array([f(sample, float(t)) for sample, t in zip(x, t_s, strict=True)]).reshape(x.shape)


@dataclass
class SmoothingConfig:
    """Which temporal filter :func:`smooth` applies, and its parameters."""

    method: SmoothingMethod = "zero_lag"
    """``zero_lag`` (offline default), ``ema`` (the paper), ``one_euro`` (causal) or ``none``."""
    cutoff_hz: float = 6.0
    """zero_lag: −6 dB frequency of the forward-backward Butterworth (lowered, with a note, where
    the frame rate cannot carry it: :func:`usable_cutoff_hz`)."""
    ema_alpha: float = 0.8
    """ema: weight of the new sample (the paper: 0.8 for landmarks, 0.5 for joints)."""
    one_euro_min_cutoff_hz: float = 1.0
    """one_euro: cutoff when still (lower = less jitter, more lag)."""
    one_euro_beta: float = 0.05
    """one_euro: cutoff increase (Hz) per unit/s of speed; suits pixels, use ≈ 10 for metres."""
    one_euro_d_cutoff_hz: float = 1.0
    """one_euro: cutoff of the speed estimate."""

    def __post_init__(self) -> None:
        methods = ("zero_lag", "ema", "one_euro", "none")
        if self.method not in methods:
            raise ValueError(f"SmoothingConfig.method must be one of {methods}, got {self.method!r}")
        positive = {"cutoff_hz": self.cutoff_hz, "one_euro_min_cutoff_hz": self.one_euro_min_cutoff_hz,
                    "one_euro_d_cutoff_hz": self.one_euro_d_cutoff_hz}
        bad = {key: value for key, value in positive.items() if not value > 0}
        if bad or not 0 < self.ema_alpha <= 1 or not self.one_euro_beta >= 0:
            raise ValueError(
                f"SmoothingConfig: cutoffs must be > 0 (got {bad or 'ok'}), ema_alpha in (0, 1] (got "
                f"{self.ema_alpha}) and one_euro_beta >= 0 (got {self.one_euro_beta})"
            )


def smooth(x: np.ndarray, valid: np.ndarray, t_s: np.ndarray, config: SmoothingConfig) -> np.ndarray:
    """Smooth a constant-rate track ``(T, ...)`` (timestamps ``t_s`` (T,), s) as ``config`` says.

    ``valid`` is per frame ``(T,)`` or per frame and item (a leading part of ``x``'s shape, e.g.
    ``(T, 21)`` for landmarks ``(T, 21, 3)``)."""
    x, valid = _check_track(x, valid)
    t_s = np.asarray(t_s, dtype=np.float64)
    if t_s.shape != (x.shape[0],):
        raise ValueError(f"t_s must have shape ({x.shape[0]},) like x's first axis, got {t_s.shape}")
    dt_s = np.diff(t_s)
    if np.any(dt_s <= 0.0):
        bad = int(np.flatnonzero(dt_s <= 0.0)[0])
        raise ValueError(f"t_s must increase strictly: t_s[{bad + 1}]={t_s[bad + 1]} after {t_s[bad]}")
    if config.method == "none":
        return np.where(_per_element(valid, x), x, np.nan)
    if config.method == "ema":
        return ema(x, valid, config.ema_alpha)
    if config.method == "one_euro":
        return one_euro(
            x, valid, t_s, config.one_euro_min_cutoff_hz, config.one_euro_beta, config.one_euro_d_cutoff_hz
        )
    if len(t_s) < 2:
        return np.where(_per_element(valid, x), x, np.nan)
    return zero_lag_smooth(x, valid, 1.0 / float(np.median(dt_s)), config.cutoff_hz)


def estimate_lag_frames(
    reference: np.ndarray,
    filtered: np.ndarray,
    max_shift_frames: float = 5.0,
    resolution_frames: float = 0.01,
) -> float:
    """Time shift (frames) by which ``filtered`` trails ``reference`` (both ``(T, ...)``).

    Returns the ``s`` minimising the mean squared difference between ``reference[t]`` and
    ``filtered`` linearly interpolated at ``t + s``, searched on a grid of ``resolution_frames``
    within ``±max_shift_frames``; positive when ``filtered`` lags. The smooth ``filtered`` track
    is the one interpolated (interpolating a noisy one would favour half-frame shifts), and the
    same samples are compared at every shift: frames ``t`` where ``reference[t]`` and
    ``filtered[t − m … t + m]`` are finite, ``m = ceil(max_shift_frames) + 1``.
    """
    ref = np.asarray(reference, dtype=np.float64)
    out = np.asarray(filtered, dtype=np.float64)
    if ref.shape != out.shape or ref.ndim == 0:
        raise ValueError(f"reference and filtered need the same (T, ...) shape, got {ref.shape}, {out.shape}")
    T = ref.shape[0]
    ref, out = ref.reshape(T, -1), out.reshape(T, -1)
    m = math.ceil(max_shift_frames) + 1
    finite_out = np.isfinite(out).all(axis=1)
    window_ok = np.zeros(T, dtype=bool)
    if 2 * m < T:
        bad = np.concatenate(([0], np.cumsum(~finite_out)))
        window_ok[m : T - m] = (bad[2 * m + 1 :] - bad[: T - 2 * m]) == 0
    use = window_ok & np.isfinite(ref).all(axis=1)
    if not use.any():
        raise ValueError(
            f"no frame of reference has filtered finite within ±{m} frames around it (T={T}): "
            "the tracks are too short or too sparse to estimate a lag"
        )
    t = np.flatnonzero(use).astype(np.float64)
    n_steps = math.floor(max_shift_frames / resolution_frames)
    shifts = np.arange(-n_steps, n_steps + 1) * resolution_frames
    cost = np.empty(shifts.shape)
    for k, shift in enumerate(shifts):
        src = t + shift
        i0 = np.floor(src).astype(int)
        frac = (src - i0)[:, None]
        shifted = (1.0 - frac) * out[i0] + frac * out[i0 + 1]
        cost[k] = np.mean((ref[use] - shifted) ** 2)
    return round(float(shifts[int(np.argmin(cost))]), 9)
