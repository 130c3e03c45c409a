"""Pass 1 over a recording: detect the followed hand and lift its landmarks to 3-D (camera frame).

Streaming: frames are decoded in one background thread and detected in another, while this
thread selects the hand of each frame, then aligns depth and lifts the landmarks (``lift``: the
detector's metric hand fitted to the depth, or the paper's per-landmark deprojection) a few frames
at a time; only
per-frame landmark arrays are kept (≈ 1 kB/frame), so memory stays flat in recording length. Depth
is aligned to the colour image only in the landmark windows the deprojection reads, for
``ObserveConfig.align_batch_frames`` frames in one call (``DepthAligner.align_window_stacks``).

With several detectors (one MediaPipe instance per CPU core) the timeline is cut into chunks and
each detector tracks every ``n``-th chunk after a short warm-up; a chunk's track is used only if it
has caught up with the previous chunk's track, else the previous chunk's detector carries on
(:mod:`lerobot_handshadow.convert.hands.chunked`), so the stitched track has no seams. Selection,
alignment and deprojection stay sequential, in timeline order.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from lerobot_handshadow.convert.depth.deproject import DeprojectConfig
from lerobot_handshadow.convert.hands.chunked import ChunkedDetection, ChunkStats
from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.lift import LiftConfig, LiftStatus
from lerobot_handshadow.convert.lift.hands import bone_depths, lift_hands
from lerobot_handshadow.convert.recording.base import Recording
from lerobot_handshadow.convert.recording.prefetch import prefetch
from lerobot_handshadow.convert.recording.timeline import TimelineReport
from lerobot_handshadow.types import NUM_LANDMARKS, HandDetection, RGBDFrame

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ObserveConfig:
    """How pass 1 spreads hand detection over CPU cores."""

    detect_workers: int = 2
    """Detector instances run in parallel, one per CPU core (1 = one detector, strictly sequential).
    With 2, pass 1 on a real hand runs ≈ 1.9× as fast on two cores (README, Performance); chunks are
    stitched only where two trackers agree, so the track matches the sequential one within
    ``handoff_tolerance_px`` at each seam, and where they do not, it is the sequential track."""
    chunk_frames: int = 60
    """Timeline frames per chunk handed to one detector (2 s at 30 fps)."""
    warmup_frames: int = 8
    """Frames before a chunk that its detector sees first, to find the hand (1 ≤ warmup < chunk)."""
    handoff_tolerance_px: float = 1.0
    """A chunk's track takes over if, on the last warm-up frame, its landmarks are on average within
    this distance of the previous chunk's (colour pixels); else that chunk is detected again."""
    backoff_max_chunks: int = 16
    """After ``r`` rejected hand-offs in a row, the next speculative chunk waits until ``2 ** r``
    chunks, at most this many, after the last rejected one: a recording whose trackers never agree
    (a rendered hand) costs about what one detector does. 0: always speculate."""
    prefetch_frames: int = 8
    """Decoded frames buffered ahead by the decoding thread."""
    align_batch_frames: int = 8
    """Frames whose landmark windows are aligned to depth in one call: numpy's per-call cost is then
    shared (≈ 0.6 → 0.2 ms/frame, README Performance). Results, and ``on_frame``, come this many
    frames late."""

    def __post_init__(self) -> None:
        if self.detect_workers < 1:
            raise ValueError(f"ObserveConfig.detect_workers must be >= 1, got {self.detect_workers}")
        if not 1 <= self.warmup_frames < self.chunk_frames:
            raise ValueError(
                f"ObserveConfig needs 1 <= warmup_frames < chunk_frames, got {self.warmup_frames} and "
                f"{self.chunk_frames}"
            )
        if self.backoff_max_chunks < 0:
            raise ValueError(f"ObserveConfig.backoff_max_chunks must be >= 0, got {self.backoff_max_chunks}")
        if self.align_batch_frames < 1:
            raise ValueError(f"ObserveConfig.align_batch_frames must be >= 1, got {self.align_batch_frames}")
        if not self.handoff_tolerance_px >= 0:
            raise ValueError(
                f"ObserveConfig.handoff_tolerance_px must be >= 0 pixels, got {self.handoff_tolerance_px}"
            )


@dataclass
class HandObservations:
    """Per-frame detections of the followed hand on the recording's constant-rate timeline."""

    t_s: np.ndarray
    """(T,) timeline time."""
    t_color_s: np.ndarray
    """(T,) colour capture time."""
    t_depth_s: np.ndarray
    """(T,) paired depth capture time."""
    uv_px: np.ndarray
    """(T, 21, 2) pixel landmarks, NaN where no hand."""
    detected: np.ndarray
    """(T,) bool."""
    p_cam_m: np.ndarray
    """(T, 21, 3) camera-frame landmarks, NaN where no valid depth."""
    landmark_valid: np.ndarray
    """(T, 21) bool: the landmark has a 3-D position."""
    hand_accepted: np.ndarray
    """(T,) bool: the hand has 3-D landmarks (``lift.method: depth``: the paper's 50 % rule passed;
    ``fit``: the shape fit was accepted)."""
    any_detection: np.ndarray | None = None
    """(T,) bool: the detector found some hand (followed or not)."""
    lift_status: np.ndarray | None = None
    """(T,) int8 :class:`~lerobot_handshadow.convert.lift.LiftStatus` of the frame."""
    lift_consistent: np.ndarray | None = None
    """(T, 21) bool: the landmark's own depth agreed with the fitted hand (``fit``; with ``depth``:
    the landmark had a depth)."""
    lift_residual_m: np.ndarray | None = None
    """(T, 21) measured − fitted depth of each landmark centre (m; NaN without a depth or a fit)."""
    timeline: TimelineReport | None = None
    """How the recording was resampled onto the constant-rate timeline."""
    chunks: ChunkStats | None = None
    """How parallel detectors' chunks were stitched (None with one detector)."""


def detect_frames(
    frames: Generator[RGBDFrame], detectors: Sequence[HandDetector], config: ObserveConfig
) -> tuple[Generator[tuple[RGBDFrame, list[HandDetection]]], ChunkStats | None]:
    """``(frame, detections)`` in timeline order, detected in background threads (so that the
    caller's per-frame work overlaps the next detection), and with several detectors the statistics
    of how their chunks were stitched (complete once the iterator is exhausted)."""
    if len(detectors) == 1:
        detector = detectors[0]
        detected = ((frame, detector.detect(frame.color_rgb, frame.t_s)) for frame in frames)
        return prefetch(detected, config.prefetch_frames), None
    chunked = ChunkedDetection(
        frames, detectors, config.chunk_frames, config.warmup_frames, config.handoff_tolerance_px,
        config.backoff_max_chunks,
    )
    return iter(chunked), chunked.stats  # type: ignore[return-value]  (a generator)


def _lift(
    batch: list[tuple[RGBDFrame, HandDetection | None, bool]],
    recording: Recording,
    deproject: DeprojectConfig,
    lift: LiftConfig,
    columns: dict[str, list],
    on_frame: Callable[[int, bool], None] | None,
) -> None:
    """Align and lift the chosen hands of ``batch`` (frame, followed hand, any hand detected; in
    timeline order), append each frame's row to ``columns``, call ``on_frame``, and empty ``batch``."""
    depths = [frame.depth_raw for frame, hand, _ in batch if hand is not None]
    hands = [hand for _, hand, _ in batch if hand is not None]
    lifted = iter(())
    if hands:
        uvs = np.stack([hand.uv_px for hand in hands])
        windows = recording.aligner.align_window_stacks(depths, uvs, deproject.window_px)
        bones = bone_depths(recording.aligner, depths, uvs, deproject, lift)
        worlds = [hand.p_world_m for hand in hands]
        lifted = iter(lift_hands(uvs, worlds, windows, recording.color_intrinsics, deproject, lift, bones))
    for frame, hand, seen in batch:
        uv = np.full((NUM_LANDMARKS, 2), np.nan)
        p_cam = np.full((NUM_LANDMARKS, 3), np.nan)
        valid = ok = np.zeros(NUM_LANDMARKS, dtype=bool)
        residual = np.full(NUM_LANDMARKS, np.nan)
        accepted, status = False, LiftStatus.NO_HAND
        if hand is not None:
            uv = hand.uv_px
            p_cam, valid, accepted, status, ok, residual = next(lifted)
        row = (frame.t_s, frame.t_color_s, frame.t_depth_s, uv, hand is not None, p_cam, valid,
               accepted, seen, status, ok, residual)
        for key, value in zip(columns, row, strict=True):
            columns[key].append(value)
        if on_frame is not None:
            on_frame(frame.index, accepted)
    batch.clear()


def observe_hand(
    recording: Recording,
    detector: HandDetector | Sequence[HandDetector],
    selector: HandSelector,
    deproject: DeprojectConfig,
    fps: float,
    progress: bool = True,
    config: ObserveConfig | None = None,
    on_frame: Callable[[int, bool], None] | None = None,
    lift: LiftConfig | None = None,
) -> HandObservations:
    """Detect, select and lift (``lift``, default :class:`LiftConfig`) the followed hand in every
    timeline frame of ``recording``.

    ``detector``: one detector, or several independent instances of the same kind (fresh, VIDEO
    mode) to run in parallel on interleaved chunks of the timeline. ``on_frame(index, accepted)``
    is called after each frame, in timeline order (e.g. :meth:`FrameGate.observe`).
    """
    config = config or ObserveConfig()
    lift = lift or LiftConfig()
    detectors = [detector] if isinstance(detector, HandDetector) else list(detector)
    if not detectors:
        raise ValueError("observe_hand needs at least one hand detector")
    columns: dict[str, list] = {
        k: [] for k in ("t", "tc", "td", "uv", "det", "p", "ok", "acc", "seen", "status", "cons", "res")
    }
    frames = prefetch(recording.iter_frames(fps=fps, with_depth=True, align=False), config.prefetch_frames)
    total = int(recording.duration_s * fps) + 1
    detected, chunk_stats = detect_frames(frames, detectors, config)
    batch: list[tuple[RGBDFrame, HandDetection | None, bool]] = []
    try:
        for frame, detections in tqdm(
            detected, total=total, desc=f"detect {recording.path.name}",
            unit="frame", disable=not progress
        ):
            batch.append((frame, selector.update(detections, frame.t_s), bool(detections)))
            if len(batch) == config.align_batch_frames:
                _lift(batch, recording, deproject, lift, columns, on_frame)
        _lift(batch, recording, deproject, lift, columns, on_frame)
    finally:
        # Stop the detection and reading threads before anything propagates: the traceback keeps
        # the generators alive, and a detector closed while its thread still detects crashes MediaPipe.
        detected.close()
        frames.close()
    if not columns["t"]:
        raise ValueError(f"{recording.path}: the recording has no frames on its timeline")
    no_shape = sum(1 for status in columns["status"] if status == LiftStatus.NO_SHAPE)
    if no_shape:
        logger.warning(
            "%s: the detector gave no metric hand shape in %d frames; they were lifted with the paper's "
            "per-landmark deprojection (lift.method: depth)", recording.path.name, no_shape,
        )
    if chunk_stats is not None:
        logger.info(
            "%s: %d detectors on %d chunks: %d handed over, %d detected again by the previous detector, "
            "%d not speculated on (backing off)",
            recording.path.name, len(detectors), chunk_stats.chunks, chunk_stats.handoffs,
            chunk_stats.continued, chunk_stats.skipped,
        )
    report = recording.last_report
    if report is not None and (report.dropped_color or report.duplicated_color):
        logger.warning(
            "%s: %d colour frames dropped, %d duplicated to keep %g fps (max offset %.1f ms)",
            recording.path.name,
            report.dropped_color,
            report.duplicated_color,
            fps,
            report.max_color_offset_s * 1e3,
        )
    return HandObservations(
        timeline=report,
        chunks=chunk_stats,
        t_s=np.asarray(columns["t"]),
        t_color_s=np.asarray(columns["tc"]),
        t_depth_s=np.asarray(columns["td"]),
        uv_px=np.asarray(columns["uv"]),
        detected=np.asarray(columns["det"]),
        p_cam_m=np.asarray(columns["p"]),
        landmark_valid=np.asarray(columns["ok"]),
        hand_accepted=np.asarray(columns["acc"]),
        any_detection=np.asarray(columns["seen"]),
        lift_status=np.asarray(columns["status"], dtype=np.int8),
        lift_consistent=np.asarray(columns["cons"]),
        lift_residual_m=np.asarray(columns["res"]),
    )
