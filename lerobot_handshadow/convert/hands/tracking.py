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
    """Palm centre (…, 2) px of landmarks (…, 21, 2): mean of the wrist and finger MCPs."""
    return np.nanmean(uv_px[..., PALM_LANDMARKS, :], axis=-2)


def hand_size_px(uv_px: np.ndarray) -> np.ndarray:
    """Hand size (…,) px: the larger of wrist → middle MCP and index MCP → pinky MCP."""
    length = np.linalg.norm(uv_px[..., 9, :] - uv_px[..., 0, :], axis=-1)
    width = np.linalg.norm(uv_px[..., 17, :] - uv_px[..., 5, :], axis=-1)
    return np.fmax(length, width)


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
        uv = np.stack([d.uv_px for d in detections])
        centres = palm_centre_px(uv)
        sizes = hand_size_px(uv)
        pairs: list[tuple[_Track, HandDetection]] = []
        free = np.ones(len(detections), dtype=bool)
        if self._tracks:
            track_centres = np.stack([tr.centre_px for tr in self._tracks])
            track_sizes = np.array([tr.size_px for tr in self._tracks])
            dist = np.linalg.norm(track_centres[:, None, :] - centres[None, :, :], axis=-1)
            dist = np.where(dist <= cfg.max_jump * track_sizes[:, None], dist, np.inf)  # NaN → inf too
            taken = np.zeros(len(self._tracks), dtype=bool)
            for flat in np.argsort(dist, axis=None):
                k, j = np.unravel_index(flat, dist.shape)
                if not np.isfinite(dist[k, j]):
                    break
                if free[j] and not taken[k]:
                    free[j], taken[k] = False, True
                    self._update_track(self._tracks[k], detections[j], centres[j], sizes[j], t_s)
                    pairs.append((self._tracks[k], detections[j]))
        for j in np.flatnonzero(free):
            track = _Track(centres[j], float(sizes[j]), detections[j].handedness, t_s,
                           deque(maxlen=cfg.vote_window))
            track.votes.append(detections[j].handedness)
            self._tracks.append(track)
            pairs.append((track, detections[j]))
        return pairs

    def _update_track(
        self, track: _Track, detection: HandDetection, centre_px: np.ndarray, size_px: float, t_s: float
    ) -> None:
        track.centre_px, track.size_px, track.last_t_s = centre_px, float(size_px), t_s
        track.votes.append(detection.handedness)
        opposite = sum(vote != track.identity for vote in track.votes)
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
