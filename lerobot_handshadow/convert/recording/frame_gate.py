"""Which timeline frames an episode contains, decided while pass 1 is still running.

The episode holds every timeline frame, or with ``trim_ends`` the frames from the first to the last
one whose hand was accepted (frames in between without a gripper target hold the nearest action).
The video writer runs concurrently with pass 1 and asks :meth:`FrameGate.wait` about each frame;
the answer blocks only until pass 1 has seen enough to know it. :func:`episode_frames` is the same
rule applied to a finished track.
"""

from __future__ import annotations

import enum
import threading

import numpy as np


class Fate(enum.Enum):
    """What the writer does with a timeline frame."""

    WRITE = "write"
    SKIP = "skip"
    """A leading frame before the first accepted hand."""
    END = "end"
    """This frame and all later ones are not in the episode (or the conversion was aborted)."""


def episode_frames(hand_accepted: np.ndarray, trim_ends: bool) -> np.ndarray:
    """(T,) bool: the timeline frames of the episode, given each frame's hand acceptance (T,)."""
    keep = np.ones(len(hand_accepted), dtype=bool)
    if trim_ends:
        idx = np.flatnonzero(hand_accepted)
        keep[:] = False
        if idx.size:
            keep[idx[0] : idx[-1] + 1] = True
    return keep


class FrameGate:
    """Thread-safe :func:`episode_frames` over a track that pass 1 is still producing.

    Pass 1 calls :meth:`observe` for frames ``0, 1, 2, ...`` in order, then :meth:`finish`; the
    writer thread calls :meth:`wait` for the same frames in order.
    """

    def __init__(self, trim_ends: bool) -> None:
        self.trim_ends = trim_ends
        self._cond = threading.Condition()
        self._first: int | None = None
        self._last: int | None = None
        self._finished = False
        self._aborted = False

    @classmethod
    def decided(cls, keep: np.ndarray) -> FrameGate:
        """A gate whose answers are the finished mask ``keep`` (T,) (e.g. ``Trajectory.keep``)."""
        gate = cls(trim_ends=True)
        idx = np.flatnonzero(keep)
        if idx.size:
            if idx.size != idx[-1] - idx[0] + 1:
                raise ValueError("an episode is one contiguous run of timeline frames")
            gate._first, gate._last = int(idx[0]), int(idx[-1])
        gate._finished = True
        return gate

    def observe(self, index: int, accepted: bool) -> None:
        """Pass 1 has processed timeline frame ``index``; ``accepted``: its hand passed the 50 % rule."""
        if not accepted:
            return
        with self._cond:
            if self._first is None:
                self._first = index
            self._last = index
            self._cond.notify_all()

    def finish(self) -> None:
        """Pass 1 has processed every frame."""
        with self._cond:
            self._finished = True
            self._cond.notify_all()

    def abort(self) -> None:
        """The conversion failed: every pending and later :meth:`wait` returns ``Fate.END``."""
        with self._cond:
            self._aborted = True
            self._cond.notify_all()

    @property
    def aborted(self) -> bool:
        """:meth:`abort` was called."""
        with self._cond:
            return self._aborted

    def wait(self, index: int) -> Fate:
        """The fate of timeline frame ``index``, blocking until it is known."""
        with self._cond:
            while True:
                if self._aborted:
                    return Fate.END
                if not self.trim_ends:
                    return Fate.WRITE
                if self._first is not None and index < self._first:
                    return Fate.SKIP
                if self._last is not None and index <= self._last:
                    return Fate.WRITE
                if self._finished:
                    return Fate.END
                self._cond.wait()
