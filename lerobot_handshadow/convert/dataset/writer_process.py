"""Starting the dataset writer process before anything else is imported.

The writer process (:mod:`episode_writer`) imports LeRobot (with torch, 5–7 s of CPU), the converter's
longest fixed cost; on a short recording it is the last thing to finish. This module needs only the
standard library (and :mod:`~lerobot_handshadow.convert.errors`), so that the command line can start
the process first thing (:func:`warm_writer`) and the import overlaps the parent's own imports,
MediaPipe's start and pass 1. The process gets its
dataset (``DatasetSpec``) later, from the :class:`~episode_writer.EpisodeWriter` that takes it.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import os
import signal
import sys
from collections.abc import Iterator
from multiprocessing.connection import Connection

from lerobot_handshadow.convert.errors import held_interrupts


class WriterProcess:
    """The writer process, started without its dataset: it begins importing LeRobot at once and waits
    for ``("spec", DatasetSpec)`` on :attr:`conn`."""

    def __init__(self, progress: bool = True) -> None:
        context = multiprocessing.get_context("spawn")  # no fork of a process running threads
        self.conn, child_conn = context.Pipe()
        self.progress = progress
        """Whether the process shows its progress bar."""
        self.log_level = logging.getLogger().getEffectiveLevel()
        """The parent's log level when it started, the child's level."""
        self.process = context.Process(
            target=_child_entry,
            args=(child_conn, progress, self.log_level, os.getpid()),
            name="handshadow-writer",
            daemon=True,
        )
        with held_interrupts():  # a start cut short leaves a child that cannot read what it was sent
            self.process.start()
        child_conn.close()

    def stop(self) -> None:
        """End a process that was never given a dataset: it has written nothing. Closing the pipe
        ends it (it ignores stop signals, which are the parent's); it is killed if still alive 5 s on."""
        self.conn.close()
        self.process.join(timeout=5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()


_warm: list[WriterProcess] = []
"""Processes started by :func:`warm_writer` that no :class:`~episode_writer.EpisodeWriter` has taken."""


@contextlib.contextmanager
def warm_writer(progress: bool = True) -> Iterator[None]:
    """Start a writer process now, for the first ``EpisodeWriter`` made inside the block with the same
    ``progress`` and log level (:func:`take_warm`); one left unused is stopped when the block ends."""
    process = WriterProcess(progress)
    _warm.append(process)
    try:
        yield
    finally:
        if process in _warm:
            _warm.remove(process)
            process.stop()


def take_warm(progress: bool) -> WriterProcess | None:
    """A live process of :func:`warm_writer` started with ``progress`` and the current log level, which
    the caller now owns; ``None`` if there is none."""
    level = logging.getLogger().getEffectiveLevel()
    for process in _warm:
        if process.progress == progress and process.log_level == level and process.process.is_alive():
            _warm.remove(process)
            return process
    return None


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent_pid: int) -> None:
    """Stop signals are the parent's (it then closes this process); if the parent dies without
    closing it (SIGKILL, a crash), the kernel kills this process too (Linux ``PR_SET_PDEATHSIG``)."""
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:  # the parent died before the line above
        os._exit(1)


def _child_entry(conn: Connection, progress: bool, log_level: int, parent_pid: int) -> None:
    _die_with_parent(parent_pid)
    from lerobot_handshadow.convert.dataset.writer_child import child_main

    child_main(conn, progress, log_level)
