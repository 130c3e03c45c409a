"""Errors of the conversion itself (bad recordings raise ``bag_reader.RecordingError``), and the
interruption that ends one: SIGINT (Ctrl-C), SIGTERM and SIGHUP alike.

The command line turns each stop signal into :class:`Interrupted` (a ``KeyboardInterrupt``, so the
cleanup that runs for Ctrl-C runs for all three) with :func:`stop_signals_interrupt`. Code that must
not be cut in the middle (starting or closing MediaPipe, the final move of the dataset) runs inside
:func:`held_interrupts`: a signal received there is raised when the block ends. After the first
interruption further stop signals are ignored, so that the cleanup it started is not cut short.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

logger = logging.getLogger(__name__)

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
"""Signals that end a conversion cleanly (SIGKILL cannot be caught: the next run cleans up)."""


class ConversionError(RuntimeError):
    """A recording cannot be turned into an episode (no hand, no valid target, ...)."""


class DatasetWriteError(ConversionError):
    """The dataset writer failed: the whole run stops (no recording can be left out of it)."""


class NoEpisodeError(ConversionError):
    """No recording of the run gave an episode; :attr:`skipped` says why for each."""

    def __init__(self, message: str, skipped: list) -> None:
        super().__init__(message)
        self.skipped = skipped
        """The recordings left out (``quality.SkippedRecording``), each with its error."""
class Interrupted(KeyboardInterrupt):
    """A stop signal ended the conversion; ``written`` is the dataset folder if it was already
    complete and in place when the signal came."""

    def __init__(self, signum: int, written: Path | None = None) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum
        self.written = written

    @property
    def exit_code(self) -> int:
        """The shell's code for a process ended by this signal (130 for SIGINT)."""
        return 128 + self.signum


class _State:
    held = 0
    """Depth of nested :func:`held_interrupts` blocks."""
    pending: int | None = None
    """The first stop signal received while held."""
    raised = False
    """An :class:`Interrupted` was raised: later signals are ignored."""


def _on_stop_signal(signum: int, _frame: object) -> None:
    if _State.raised:
        logger.warning("%s received while cleaning up; ignored", signal.Signals(signum).name)
        return
    if _State.held:
        _State.pending = _State.pending or signum
        return
    _State.raised = True
    raise Interrupted(signum)


@contextlib.contextmanager
def stop_signals_interrupt() -> Iterator[None]:
    """Inside the block (main thread only) SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted`;
    the previous handlers are restored at its end."""
    previous = {signum: signal.signal(signum, _on_stop_signal) for signum in STOP_SIGNALS}
    _State.held, _State.pending, _State.raised = 0, None, False
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


@contextlib.contextmanager
def held_interrupts() -> Iterator[None]:
    """Run the block to its end even if a stop signal comes; that signal is raised afterwards
    (as :class:`Interrupted`). Without :func:`stop_signals_interrupt` active (or outside the main
    thread) Python's own Ctrl-C handling applies unchanged."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _State.held += 1
    try:
        yield
    finally:
        _State.held -= 1
        signum, _State.pending = (_State.pending, None) if not _State.held else (None, _State.pending)
        if signum is not None:
            _State.raised = True
            raise Interrupted(signum)
