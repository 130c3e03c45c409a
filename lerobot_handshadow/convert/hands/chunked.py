"""Several tracking detectors on consecutive chunks of one video, stitched without seams.

A tracking detector (MediaPipe in VIDEO mode) is sequential: each frame's search starts from the
last frame's hand. To use several cores, the frames are cut into chunks of ``chunk_frames`` and
chunk ``k`` goes to detector ``k mod n``, which first sees the ``warmup_frames`` frames before the
chunk, so that it has found the hand when the chunk starts. That *speculative* track is used only
if, on the last warm-up frame, it agrees with the track that ends there (:func:`detections_agree`:
the same hands, landmarks within ``tolerance_px``): the two trackers are then in the same state and
switching is seamless. Otherwise the detector that produced the previous chunk carries on through
this chunk (its tracker holds the sequential state) and the speculative track is dropped. So the
output is a continuous track: each chunk is either the sequential continuation or a tracker that
had caught up with it, never a fresh search that landed elsewhere.

Where trackers do not agree (e.g. MediaPipe on a rendered hand), every speculative chunk is wasted
work that takes CPU from the rest of the converter. So after ``r`` rejected hand-offs in a row the
speculative detectors back off: the next speculation waits until ``2 ** r`` chunks (at most
``backoff_max_chunks``) after the last rejected one, and those chunks are simply detected by the
sequential tracker. An accepted hand-off resets the count. The decision for chunk ``k`` depends only
on the outcomes of chunks up to ``k − n`` (known by then), so the output does not depend on timing.

Colour frames only go in; detections come out in order. Memory: ``n + 1`` chunks of frames.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import CancelledError, Future, ThreadPoolExecutor
from dataclasses import dataclass
from itertools import batched

import numpy as np

from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.types import HandDetection, RGBDFrame

Detections = list[HandDetection]
_SKIPPED = "skipped"
"""The ``warm`` result of a chunk its speculative detector backed off from."""


def detections_agree(a: Detections, b: Detections, tolerance_px: float) -> bool:
    """Whether two trackers see the same hands in one frame: as many hands, with equal handedness,
    each hand of ``a`` having one in ``b`` whose landmarks are on average within ``tolerance_px``."""
    if len(a) != len(b):
        return False
    for hand in a:
        errors_px = [
            float(np.linalg.norm(hand.uv_px - other.uv_px, axis=1).mean())
            for other in b
            if other.handedness == hand.handedness
        ]
        if not errors_px or min(errors_px) > tolerance_px:
            return False
    return True


@dataclass
class ChunkStats:
    """How the chunks of one run were stitched."""

    chunks: int = 0
    handoffs: int = 0
    """Chunk starts where a speculative track agreed and took over."""
    continued: int = 0
    """Chunk starts where it did not, and the previous detector detected the chunk again."""
    skipped: int = 0
    """Chunk starts not speculated on (backing off after rejected hand-offs): the previous detector
    went on through the chunk."""


class _Board:
    """Futures keyed by chunk, created on first use by whichever side asks first."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._futures: dict[tuple[str, int], Future] = {}

    def __call__(self, kind: str, k: int) -> Future:
        with self._lock:
            return self._futures.setdefault((kind, k), Future())

    def resolve(self, kind: str, k: int, value: object) -> None:
        future = self(kind, k)
        with self._lock:
            if not future.done():
                future.set_result(value)

    def fail(self, err: BaseException) -> None:
        """Wake every waiter with ``err``."""
        with self._lock:
            for future in self._futures.values():
                if not future.done():
                    future.set_exception(err)

    def forget(self, k: int) -> None:
        """Drop chunk ``k``'s detections once emitted (its small verdict stays: a dropped
        speculative job may still ask for it)."""
        with self._lock:
            for kind in ("warm", "final"):
                self._futures.pop((kind, k), None)


class ChunkedDetection:
    """Iterate ``(frame, detections)`` in order, detected by ``detectors`` on interleaved chunks.

    ``detectors`` are fresh instances of one kind (each used by one worker thread). Iterate once;
    closing early (or an error in a detector) stops the workers. :attr:`stats` is complete at the end.
    ``backoff_max_chunks`` caps the back-off after rejected hand-offs (0: always speculate).
    """

    def __init__(
        self,
        frames: Iterator[RGBDFrame],
        detectors: Sequence[HandDetector],
        chunk_frames: int,
        warmup_frames: int,
        tolerance_px: float,
        backoff_max_chunks: int = 0,
    ) -> None:
        if len(detectors) < 2:
            raise ValueError(f"ChunkedDetection needs at least 2 detectors, got {len(detectors)}")
        if not 1 <= warmup_frames < chunk_frames:
            raise ValueError(
                f"ChunkedDetection needs 1 <= warmup_frames < chunk_frames, got {warmup_frames} and "
                f"{chunk_frames}"
            )
        self._frames = frames
        self._detectors = list(detectors)
        self._chunk_frames = chunk_frames
        self._warmup_frames = warmup_frames
        self._tolerance_px = tolerance_px
        self._backoff_max_chunks = backoff_max_chunks
        self._streaks: dict[int, tuple[int, int]] = {0: (0, 0)}
        """Per chunk whose start is decided: consecutive rejected hand-offs up to it, and the last
        chunk speculated on (0: none)."""
        self._chunks: dict[int, list[RGBDFrame]] = {}
        self._warmups: dict[int, list[RGBDFrame]] = {}
        """Per chunk: the frames before it that its speculative detector sees first."""
        self._board = _Board()
        self._stop = threading.Event()
        self._owns_chunk = [-1] * len(detectors)
        """Per detector: the chunk its tracker is the sequential one at the start of (-1: none)."""
        self._owns_chunk[0] = 0
        self._stats_lock = threading.Lock()
        self.stats = ChunkStats()

    def __iter__(self) -> Iterator[tuple[RGBDFrame, Detections]]:
        n = len(self._detectors)
        workers = [ThreadPoolExecutor(1, thread_name_prefix=f"handshadow-detect{i}") for i in range(n)]
        next_out = 0
        try:
            for k, chunk in enumerate(batched(self._frames, self._chunk_frames)):
                self._chunks[k] = list(chunk)
                if k:
                    self._warmups[k] = self._chunks[k - 1][-self._warmup_frames :]
                self.stats.chunks = k + 1
                workers[k % n].submit(self._guard, self._job, k, k % n)
                while k - next_out >= n:
                    yield from self._emit(next_out)
                    next_out += 1
            self._board.resolve("warm", self.stats.chunks, None)  # no chunk after the last one
            while next_out < self.stats.chunks:
                yield from self._emit(next_out)
                next_out += 1
        finally:
            self._stop.set()
            self._board.fail(CancelledError("chunked detection closed"))
            for worker in workers:
                worker.shutdown(wait=True, cancel_futures=True)

    def _emit(self, k: int) -> Iterator[tuple[RGBDFrame, Detections]]:
        detections = self._board("final", k).result()
        frames = self._chunks.pop(k)
        self._warmups.pop(k, None)
        self._board.forget(k)
        yield from zip(frames, detections, strict=True)

    def _guard(self, job: Callable[[int, int], None], k: int, d: int) -> None:
        try:
            job(k, d)
        except BaseException as err:  # handed to the iterating thread through the futures
            self._board.fail(err)

    def _detect(self, d: int, frames: Sequence[RGBDFrame]) -> list[Detections]:
        detector, out = self._detectors[d], []
        for frame in frames:
            if self._stop.is_set():
                raise CancelledError("chunked detection closed")
            out.append(detector.detect(frame.color_rgb, frame.t_s))
        return out

    def _job(self, k: int, d: int) -> None:
        """Chunk ``k`` on detector ``d``: as the sequential tracker, or speculatively after a warm-up."""
        if self._owns_chunk[d] == k:
            self._produce(k, d, self._detect(d, self._chunks[k]))
            return
        if not self._speculate(k):
            self._board.resolve("warm", k, _SKIPPED)
            return
        self._board.resolve("warm", k, self._detect(d, self._warmups[k])[-1])
        detections = self._detect(d, self._chunks[k])
        if self._board("accepted", k).result():
            self._produce(k, d, detections)

    def _speculate(self, k: int) -> bool:
        """Whether to speculate on chunk ``k``, from the outcomes of the chunks up to ``k − n``."""
        known = k - len(self._detectors)
        if self._backoff_max_chunks == 0 or known < 1:
            return True
        self._board("decided", known).result()  # outcomes are decided in chunk order
        rejected, last = self._streaks[known]
        return rejected == 0 or k - last > min(2**rejected, self._backoff_max_chunks)

    def _decide(self, k: int, outcome: str) -> None:
        """Record how chunk ``k`` started: ``own`` (its detector was the sequential one), ``accepted``,
        ``rejected`` or ``skipped``."""
        rejected, last = self._streaks[k - 1]
        if outcome in ("accepted", "rejected"):
            rejected, last = (rejected + 1 if outcome == "rejected" else 0), k
        with self._stats_lock:
            self._streaks[k] = rejected, last
            if outcome == "accepted":
                self.stats.handoffs += 1
            elif outcome == "rejected":
                self.stats.continued += 1
            elif outcome == "skipped":
                self.stats.skipped += 1
        self._board.resolve("decided", k, outcome)

    def _produce(self, k: int, d: int, detections: list[Detections]) -> None:
        """``d`` holds the final detections of chunk ``k`` and the sequential tracker state at its end:
        hand over to the next chunk's speculative track, or detect that chunk too."""
        n = len(self._detectors)
        while True:
            self._board.resolve("final", k, detections)
            k += 1
            if k % n == d:  # the next chunk is this detector's own: it simply goes on
                self._owns_chunk[d] = k
                self._decide(k, "own")
                return
            warm = self._board("warm", k).result()
            if warm is None:  # k was the last chunk
                return
            skipped = warm is _SKIPPED
            accepted = not skipped and detections_agree(detections[-1], warm, self._tolerance_px)
            self._decide(k, "skipped" if skipped else "accepted" if accepted else "rejected")
            self._board.resolve("accepted", k, accepted)
            if accepted:
                return
            detections = self._detect(d, self._chunks[k])
