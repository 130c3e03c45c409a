"""FrameGate: the writer thread's streaming decisions equal the offline episode_frames rule."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from lerobot_handshadow.convert.recording.frame_gate import Fate, FrameGate, episode_frames


def test_episode_frames_trims_to_the_accepted_span() -> None:
    accepted = np.array([0, 0, 1, 0, 1, 1, 0, 0], dtype=bool)
    assert episode_frames(accepted, trim_ends=True).tolist() == [0, 0, 1, 1, 1, 1, 0, 0]
    assert episode_frames(accepted, trim_ends=False).all()
    assert not episode_frames(np.zeros(5, dtype=bool), trim_ends=True).any()


def _stream(gate: FrameGate, accepted: np.ndarray) -> list[int]:
    """Pass 1 (this thread) and the writer (another thread) over the same timeline."""
    written: list[int] = []

    def writer() -> None:
        for index in range(len(accepted)):
            fate = gate.wait(index)
            if fate is Fate.END:
                return
            if fate is Fate.WRITE:
                written.append(index)

    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    for index, ok in enumerate(accepted):
        gate.observe(index, bool(ok))
    gate.finish()
    thread.join(timeout=10)
    assert not thread.is_alive(), "the writer is still waiting after pass 1 finished"
    return written


@pytest.mark.parametrize("trim_ends", [True, False])
def test_streamed_frames_equal_the_offline_rule(trim_ends: bool) -> None:
    rng = np.random.default_rng(7)
    for _ in range(50):
        n = int(rng.integers(1, 60))
        accepted = rng.random(n) < rng.random()
        written = _stream(FrameGate(trim_ends), accepted)
        assert written == np.flatnonzero(episode_frames(accepted, trim_ends)).tolist()


def test_abort_releases_a_waiting_writer() -> None:
    gate = FrameGate(trim_ends=True)
    gate.observe(0, True)
    gate.observe(1, False)
    fates: list[Fate] = []
    thread = threading.Thread(target=lambda: fates.extend(gate.wait(i) for i in range(3)), daemon=True)
    thread.start()
    thread.join(timeout=0.2)
    assert thread.is_alive() and fates == [Fate.WRITE]  # frame 1: will a hand come back? undecided
    gate.abort()
    thread.join(timeout=10)
    assert fates == [Fate.WRITE, Fate.END, Fate.END]


def test_decided_gate_replays_a_finished_mask() -> None:
    keep = np.array([0, 1, 1, 1, 0], dtype=bool)
    gate = FrameGate.decided(keep)
    assert [gate.wait(i) for i in range(5)] == [Fate.SKIP, Fate.WRITE, Fate.WRITE, Fate.WRITE, Fate.END]
    assert FrameGate.decided(np.zeros(3, dtype=bool)).wait(0) is Fate.END
    with pytest.raises(ValueError, match="contiguous"):
        FrameGate.decided(np.array([1, 0, 1], dtype=bool))
