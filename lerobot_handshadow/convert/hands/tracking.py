"""Which detected hand to follow, and keeping its identity stable (the paper's swap correction).

Per-frame detector labels flicker: MediaPipe calls a right hand "Left" in a few percent of the
frames (5.6% in the paper), and with two hands in view the labels can swap. Without swap
correction (the paper's public implementation) the followed hand is chosen per frame by label,
so one wrong label drops or switches the hand.

With ``swap_correction`` the :class:`HandSelector` keeps a short-lived track per hand. Each
frame it matches detections to tracks by the distance of their palm centres (image pixels,
relative to the hand's size, so it works at any distance from the camera). A track's identity
(``"Left"`` / ``"Right"``) is set by its first label and changes only when at least
``switch_votes`` of its last ``vote_window`` labels say otherwise (hysteresis); so a momentary
left/right label flip never switches the followed hand. The followed detection is returned with
its corrected label. Tracks unseen for more than ``max_lost_s`` are dropped.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.types import NUM_LANDMARKS, HandDetection, HandTrack

FollowMode = Literal["right", "left", "most_confident"]

PALM_LANDMARKS = (0, 5, 9, 13, 17)
"""Wrist and the four finger MCPs: their mean is the palm centre."""


@dataclass
class HandSelectionConfig:
    """Which hand to follow and how its identity is stabilised."""

    follow: FollowMode = "right"
    """Anatomical ``right`` or ``left`` hand, or the ``most_confident`` one (kept while seen)."""
    swap_correction: bool = True
    """Stabilise identity by spatial continuity + label hysteresis (False: per-frame labels)."""
    max_jump: float = 1.5
    """Largest palm-centre motion between frames of one hand, in hand sizes (wrist → middle MCP)."""
    vote_window: int = 15
    """Number of recent labels a track's identity is voted on."""
    switch_votes: int = 12
    """Opposite labels needed within ``vote_window`` before a track's identity changes."""
    max_lost_s: float = 0.5
    """A track not matched for longer than this is forgotten."""

    def __post_init__(self) -> None:
        if self.follow not in ("right", "left", "most_confident"):
            raise ValueError(
                f"HandSelectionConfig.follow must be 'right', 'left' or 'most_confident', got {self.follow!r}"
            )
        if not 0 < self.switch_votes <= self.vote_window:
            raise ValueError(
                f"HandSelectionConfig needs 0 < switch_votes <= vote_window, got {self.switch_votes} and "
                f"{self.vote_window}"
            )
        if self.max_jump <= 0.0 or self.max_lost_s < 0.0:
            raise ValueError(
                f"HandSelectionConfig needs max_jump > 0 and max_lost_s >= 0, got {self.max_jump}, "
                f"{self.max_lost_s}"
            )


def palm_centre_px(uv_px: np.ndarray) -> np.ndarray:
    """Palm centre (…, 2) px of landmarks (…, 21, 2): mean of the wrist and finger MCPs (NaN ones
    ignored)."""
    return _palm_centre_px(uv_px[..., PALM_LANDMARKS, :])


def hand_size_px(uv_px: np.ndarray) -> np.ndarray:
    """Hand size (…,) px: the larger of wrist → middle MCP and index MCP → pinky MCP."""
    return _hand_size_px(uv_px[..., PALM_LANDMARKS, :])


def _palm_centre_px(palm_px: np.ndarray) -> np.ndarray:
    """:func:`palm_centre_px` of the :data:`PALM_LANDMARKS` (…, 5, 2) px."""
    if np.isnan(palm_px).any():
        return np.nanmean(palm_px, axis=-2)
    return palm_px.sum(axis=-2) / len(PALM_LANDMARKS)  # nanmean's sum and division, without its overhead


def _hand_size_px(palm_px: np.ndarray) -> np.ndarray:
    """:func:`hand_size_px` of the :data:`PALM_LANDMARKS` (…, 5, 2) px: middle MCP − wrist, pinky
    MCP − index MCP."""
    length_width = _length_px(palm_px[..., (2, 4), :] - palm_px[..., (0, 1), :])
    return np.fmax(length_width[..., 0], length_width[..., 1])


def _length_px(d_px: np.ndarray) -> np.ndarray:
    """Euclidean length (…,) of vectors (…, 2) px: ``np.linalg.norm(d_px, axis=-1)``'s arithmetic
    without its overhead."""
    return np.sqrt(np.add.reduce(d_px * d_px, axis=-1))


@dataclass(eq=False)
class _Track:
    """One hand followed across frames (compared by identity)."""

    centre_px: np.ndarray
    size_px: float
    identity: str
    last_t_s: float
    votes: deque[str] = field(default_factory=deque)


class HandSelector:
    """Stateful choice of the followed hand, one frame at a time (``t_s`` increasing)."""

    def __init__(self, config: HandSelectionConfig | None = None) -> None:
        self.config = config or HandSelectionConfig()
        self.reset()

    def reset(self) -> None:
        """Forget all tracks (start of a new recording)."""
        self._tracks: list[_Track] = []
        self._followed: _Track | None = None

    @property
    def _target_label(self) -> str | None:
        return {"right": "Right", "left": "Left"}.get(self.config.follow)

    def update(self, detections: list[HandDetection], t_s: float) -> HandDetection | None:
        """The followed hand among this frame's ``detections`` (label corrected), or None."""
        if not self.config.swap_correction:
            return self._select_by_label(detections)
        matched = self._associate(detections, t_s)
        chosen = self._choose(matched)
        self._followed = chosen[0] if chosen else None
        if chosen is None:
            return None
        track, detection = chosen
        if detection.handedness == track.identity:
            return detection
        return replace(detection, handedness=track.identity)

    def _select_by_label(self, detections: list[HandDetection]) -> HandDetection | None:
        target = self._target_label
        candidates = [d for d in detections if target is None or d.handedness == target]
        return max(candidates, key=lambda d: d.score) if candidates else None

    def _associate(self, detections: list[HandDetection], t_s: float) -> list[tuple[_Track, HandDetection]]:
        """Match detections to tracks (greedy by palm distance), update them, start new tracks."""
        cfg = self.config
        self._tracks = [tr for tr in self._tracks if t_s - tr.last_t_s <= cfg.max_lost_s]
        if self._followed is not None and self._followed not in self._tracks:
            self._followed = None
        if not detections:
            return []
        palm = np.array([d.uv_px for d in detections])[:, PALM_LANDMARKS]
        centres = _palm_centre_px(palm)
        sizes = _hand_size_px(palm).tolist()
        pairs: list[tuple[_Track, HandDetection]] = []
        free = [True] * len(detections)
        if self._tracks:
            track_centres = np.array([tr.centre_px for tr in self._tracks])
            track_sizes = np.array([tr.size_px for tr in self._tracks])
            dist = _length_px(track_centres[:, None, :] - centres[None, :, :])
            dist = np.where(dist <= cfg.max_jump * track_sizes[:, None], dist, np.inf)  # NaN → inf too
            taken = [False] * len(self._tracks)
            flat_dist = dist.ravel().tolist()
            for flat in np.argsort(dist, axis=None).tolist():  # (track, detection) pairs, nearest first
                k, j = divmod(flat, len(detections))
                if not math.isfinite(flat_dist[flat]):
                    break
                if free[j] and not taken[k]:
                    free[j], taken[k] = False, True
                    self._update_track(self._tracks[k], detections[j], centres[j], sizes[j], t_s)
                    pairs.append((self._tracks[k], detections[j]))
        for j in (j for j, unmatched in enumerate(free) if unmatched):
            track = _Track(centres[j], sizes[j], detections[j].handedness, t_s, deque(maxlen=cfg.vote_window))
            track.votes.append(detections[j].handedness)
            self._tracks.append(track)
            pairs.append((track, detections[j]))
        return pairs

    def _update_track(
        self, track: _Track, detection: HandDetection, centre_px: np.ndarray, size_px: float, t_s: float
    ) -> None:
        track.centre_px, track.size_px, track.last_t_s = centre_px, float(size_px), t_s
        track.votes.append(detection.handedness)
        opposite = len(track.votes) - track.votes.count(track.identity)
        if opposite >= self.config.switch_votes:
            track.identity = detection.handedness
            track.votes.clear()
            track.votes.append(detection.handedness)

    def _choose(self, matched: list[tuple[_Track, HandDetection]]) -> tuple[_Track, HandDetection] | None:
        target = self._target_label
        if target is None:  # most_confident: keep the followed hand while it is seen
            for track, detection in matched:
                if track is self._followed:
                    return track, detection
            return max(matched, key=lambda pair: pair[1].score, default=None)
        candidates = [pair for pair in matched if pair[0].identity == target]
        for track, detection in candidates:
            if track is self._followed:
                return track, detection
        return max(candidates, key=lambda pair: pair[1].score, default=None)


def track_hand(
    detector: HandDetector,
    frames: Iterable[tuple[float, np.ndarray]],
    config: HandSelectionConfig | None = None,
) -> HandTrack:
    """Detect and select the followed hand over ``frames`` of ``(t_s, color_rgb)``."""
    selector = HandSelector(config)
    t_list: list[float] = []
    chosen: list[HandDetection | None] = []
    for t_s, color_rgb in frames:
        t_list.append(float(t_s))
        chosen.append(selector.update(detector.detect(color_rgb, t_s), t_s))
    T = len(chosen)
    uv_px = np.full((T, NUM_LANDMARKS, 2), np.nan)
    score = np.full(T, np.nan)
    detected = np.array([d is not None for d in chosen], dtype=bool)
    if detected.any():
        uv_px[detected] = np.stack([d.uv_px for d in chosen if d is not None])
        score[detected] = [d.score for d in chosen if d is not None]
    return HandTrack(
        t_s=np.array(t_list, dtype=np.float64),
        uv_px=uv_px,
        detected=detected,
        handedness=[None if d is None else d.handedness for d in chosen],
        score=score,
    )
