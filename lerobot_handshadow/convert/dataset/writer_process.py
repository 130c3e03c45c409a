"""Starting the dataset writer process before anything else is imported.

The writer process (:mod:`episode_writer`) imports LeRobot (with torch, 5–7 s of CPU), the converter's
longest fixed cost; on a short recording it is the last thing to finish. This module needs only the
standard library, so that the command line can start the process first thing (:func:`warm_writer`)
and the import overlaps the parent's own imports, MediaPipe's start and pass 1. The process gets its
dataset (``DatasetSpec``) later, from the :class:`~episode_writer.EpisodeWriter` that takes it.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
from collections.abc import Iterator
from multiprocessing.connection import Connection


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
            args=(child_conn, progress, self.log_level),
            name="handshadow-writer",
            daemon=True,
        )
        self.process.start()
        child_conn.close()

    def stop(self) -> None:
        """End a process that was never given a dataset: it has written nothing, so it is not waited for."""
        self.process.terminate()
        self.process.join()
        self.conn.close()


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


def _child_entry(conn: Connection, progress: bool, log_level: int) -> None:
    from lerobot_handshadow.convert.dataset.writer_child import child_main

    child_main(conn, progress, log_level)
