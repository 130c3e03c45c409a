"""Constant-rate timeline: output frame k is at ``t_s = k / fps`` after the first colour frame.

LeRobot stores time as ``frame_index / fps``, so recordings (whose cameras drop frames and
jitter) are resampled: frame k takes the colour frame captured nearest to ``k / fps`` and the
depth frame captured nearest to that colour frame. Both capture times are kept. A colour frame
that no output frame uses is *dropped*, one used by several is *duplicated*; both are counted
in :class:`TimelineReport`, so ``n_output_frames = n_color_frames - dropped_color +
duplicated_color``. Streaming: the inputs are iterators of ``(t_s, item)`` in capture order,
read with one item of look-ahead each; items are passed through untouched (e.g. undecoded
messages), so only the frames actually used need decoding.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

logger = logging.getLogger(__name__)

RATE_MISMATCH_REL = 0.1
"""Frame timestamps whose rate differs from the declared one by more than this fraction disagree
with it (RealSense modes, 6/15/30/60/90 fps, differ by ≥ 1.5x; jitter and drops do not move a
median interval by 10 %)."""
_TIE_S = 1e-9
"""A slot exactly half a period after the last colour frame (up to float error) is not output."""


def measured_fps(t_s: Sequence[float] | np.ndarray) -> float | None:
    """Frame rate of capture times ``t_s`` (s, ascending): 1 / the median positive interval;
    None with fewer than two distinct times."""
    dt_s = np.diff(np.asarray(t_s, dtype=np.float64))
    dt_s = dt_s[dt_s > 0]
    return None if dt_s.size == 0 else float(1.0 / np.median(dt_s))


def rate_disagrees(declared_fps: float, measured: float | None) -> bool:
    """Whether a stream's measured frame rate is not its declared one (``RATE_MISMATCH_REL``)."""
    return measured is not None and abs(measured - declared_fps) > RATE_MISMATCH_REL * declared_fps


@dataclass
class TimelineReport:
    """What the resampling did (times in seconds)."""

    fps: float
    n_output_frames: int = 0
    n_color_frames: int = 0
    """Colour frames read from the recording."""
    dropped_color: int = 0
    """Colour frames no output frame uses (camera bursts, output rate below the recording's,
    or timestamps going backwards)."""
    duplicated_color: int = 0
    """Output frames that repeat the previous output frame's colour image (camera drops,
    output rate above the recording's)."""
    max_color_offset_s: float = 0.0
    """Largest ``|t_color_s - k / fps|``: how far a used colour frame is from its slot."""
    max_depth_offset_s: float = 0.0
    """Largest ``|t_depth_s - t_color_s|`` over the output frames (colour/depth pairing)."""


@dataclass
class PairedFrame[C, D]:
    """Output frame ``index`` at timeline time ``t_s`` with its colour (and depth) item."""

    index: int
    t_s: float
    t_color_s: float
    """Capture time of ``color``, seconds since the first colour frame."""
    color: C
    t_depth_s: float
    """Capture time of ``depth`` on the same clock (NaN without depth)."""
    depth: D | None


class ConstantRateTimeline:
    """Pair timestamped colour (and depth) streams onto ``t_s = k / fps``.

    ``report`` is updated while :meth:`pair` runs and is final once it is exhausted.
    """

    def __init__(self, fps: float) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"timeline fps must be a positive number of frames per second, got {fps!r}")
        self.fps = float(fps)
        self.report = TimelineReport(fps=self.fps)

    def pair[C, D](
        self, color: Iterable[tuple[float, C]], depth: Iterable[tuple[float, D]] | None = None
    ) -> Iterator[PairedFrame[C, D]]:
        """Yield output frames 0, 1, … while some colour frame is within half a period of the slot."""
        report = self.report = TimelineReport(fps=self.fps)
        colors = _strictly_increasing(self._counted(color), "colour", self._drop_color)
        cur = next(colors, None)
        if cur is None:
            return
        t0 = cur[0]
        nxt = next(colors, None)
        cur_used = False
        depths = _strictly_increasing(depth, "depth", lambda: None) if depth is not None else None
        d_cur = next(depths, None) if depths is not None else None
        d_nxt = next(depths, None) if depths is not None else None
        half_period = 0.5 / self.fps
        k = 0
        while True:
            t_slot = t0 + k / self.fps
            while nxt is not None and abs(nxt[0] - t_slot) < abs(cur[0] - t_slot):
                report.dropped_color += not cur_used
                cur, cur_used, nxt = nxt, False, next(colors, None)
            if nxt is None and t_slot - cur[0] >= half_period - _TIE_S:
                break
            report.duplicated_color += cur_used
            cur_used = True
            t_color = cur[0]
            while d_nxt is not None and abs(d_nxt[0] - t_color) < abs(d_cur[0] - t_color):
                d_cur, d_nxt = d_nxt, next(depths, None)
            t_depth = d_cur[0] - t0 if d_cur is not None else math.nan
            report.n_output_frames = k + 1
            report.max_color_offset_s = max(report.max_color_offset_s, float(abs(t_color - t_slot)))
            if d_cur is not None:
                report.max_depth_offset_s = max(report.max_depth_offset_s, float(abs(d_cur[0] - t_color)))
            yield PairedFrame(
                index=k,
                t_s=k / self.fps,
                t_color_s=t_color - t0,
                color=cur[1],
                t_depth_s=t_depth,
                depth=d_cur[1] if d_cur is not None else None,
            )
            k += 1
        report.dropped_color += not cur_used
        if report.dropped_color or report.duplicated_color:
            logger.info(
                "timeline at %.3f fps: %d colour frames -> %d output frames (%d dropped, %d duplicated)",
                self.fps,
                report.n_color_frames,
                report.n_output_frames,
                report.dropped_color,
                report.duplicated_color,
            )

    def _counted[C](self, items: Iterable[tuple[float, C]]) -> Iterator[tuple[float, C]]:
        for item in items:
            self.report.n_color_frames += 1
            yield item

    def _drop_color(self) -> None:
        self.report.dropped_color += 1


def _strictly_increasing[T](
    items: Iterable[tuple[float, T]], stream: str, on_skip: Callable[[], None]
) -> Iterator[tuple[float, T]]:
    """Pass the items whose time is after the previous one's; skip (and log) the others."""
    last = -math.inf
    for t_s, item in items:
        if t_s > last:
            last = t_s
            yield t_s, item
        else:
            logger.warning(
                "%s frame at t=%.6f s is not after the previous one (%.6f s): skipped",
                stream,
                t_s,
                last,
            )
            on_skip()
