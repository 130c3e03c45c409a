"""What a command's console shows: our progress bars and log lines; third-party output with ``--verbose``.

Third-party output reaches the console two ways:

- **Python logging** of other packages (LeRobot's ``Using video codec: ...``, ``py.warnings``):
  :func:`configure_logging` shows their records from ERROR up only, unless the level is DEBUG.
- **Native libraries writing to file descriptor 2** (MediaPipe, LiteRT, absl: ``Creating LiteRT
  environment``, ``Logging before InitGoogle()``, ``NORM_RECT ...``; ``GLOG_minloglevel`` and
  ``TF_CPP_MIN_LOG_LEVEL`` do not silence them): :func:`native_stderr_to_logging` points fd 2 at a
  pipe whose lines become log records of their own logger (so the rule above applies to them too),
  while Python's ``sys.stderr`` and the log handlers writing to it keep the real console.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re
import sys
import threading
from collections.abc import Iterator
from typing import Any, TextIO

OWN_LOGGERS = "lerobot_handshadow"
"""Loggers under this name are ours; every other logger is third-party."""
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
LOG_DATE_FORMAT = "%H:%M:%S"

_NATIVE_LEVELS = (  # (line prefix, level): glog/absl ("W0000 00:00:..."), TFLite/LiteRT ("WARNING: ")
    (re.compile(r"^F\d{4} |^FATAL"), logging.CRITICAL),
    (re.compile(r"^E\d{4} |^ERROR"), logging.ERROR),
    (re.compile(r"^W\d{4} |^WARNING"), logging.WARNING),
    (re.compile(r"^I\d{4} |^INFO"), logging.INFO),
)


class QuietThirdParty(logging.Filter):
    """Passes our records and third-party records from ERROR up."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.name.startswith(OWN_LOGGERS) or record.levelno >= logging.ERROR


def configure_logging(level: int) -> None:
    """Log to stderr at ``level``; below DEBUG's verbosity third-party records under ERROR are hidden.

    Python warnings are logged (``py.warnings``), so that they follow the same rule. Does nothing to a
    process whose root logger already has handlers (an application's or pytest's).
    """
    root = logging.getLogger()
    if root.handlers:
        return
    logging.basicConfig(level=level, format=LOG_FORMAT, datefmt=LOG_DATE_FORMAT)
    logging.captureWarnings(True)
    if level > logging.DEBUG:
        for handler in root.handlers:
            handler.addFilter(QuietThirdParty())


def native_level(line: str) -> int:
    """The logging level a native library's stderr line carries (WARNING when it names none)."""
    for pattern, level in _NATIVE_LEVELS:
        if pattern.match(line):
            return level
    return logging.WARNING


class _Capture:
    """fd 2 → a pipe read by a thread that logs each line; ``sys.stderr`` on a copy of the old fd 2."""

    def __init__(self, logger_name: str) -> None:
        self.logger = logging.getLogger(logger_name)
        self.old_stderr: TextIO | None = sys.stderr
        if self.old_stderr is not None:
            self.old_stderr.flush()
        self.console_fd = os.dup(2)
        read_fd, write_fd = os.pipe()
        os.dup2(write_fd, 2)
        os.close(write_fd)
        self.thread = threading.Thread(
            target=self._forward, args=(read_fd,), name="native-stderr", daemon=True
        )
        self.thread.start()
        self.new_stderr = io.TextIOWrapper(
            io.FileIO(self.console_fd, "w", closefd=False),
            encoding=getattr(self.old_stderr, "encoding", None) or "utf-8",
            errors="backslashreplace",
            line_buffering=True,
            write_through=True,
        )
        self.handlers = [h for h in _stream_handlers() if h.stream is self.old_stderr]
        for handler in self.handlers:
            handler.setStream(self.new_stderr)
        sys.stderr = self.new_stderr

    def _forward(self, read_fd: int) -> None:
        with open(read_fd, "rb", buffering=0) as pipe:
            pending = b""
            while chunk := pipe.read(65536):
                *lines, pending = (pending + chunk).split(b"\n")
                for line in lines:
                    self._log(line)
            if pending:
                self._log(pending)

    def _log(self, raw: bytes) -> None:
        line = raw.decode("utf-8", "backslashreplace").rstrip()
        if line:
            self.logger.log(native_level(line), "%s", line)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.new_stderr.flush()
        os.dup2(self.console_fd, 2)  # the pipe's last writer is gone: the thread reads to its end
        # A process started meanwhile may still hold the pipe; the thread is a daemon then.
        self.thread.join(timeout=2.0)
        sys.stderr = self.old_stderr
        for handler in self.handlers:
            if handler.stream is self.new_stderr:
                handler.setStream(self.old_stderr)
        self.new_stderr.close()
        os.close(self.console_fd)


def _stream_handlers() -> list[logging.StreamHandler[Any]]:
    """Every logger's handlers that hold a stream (not those, like ``logging.lastResort``'s kind, whose
    ``stream`` property is always the current ``sys.stderr``)."""
    loggers = [logging.getLogger(), *(
        logger for logger in logging.Logger.manager.loggerDict.values() if isinstance(logger, logging.Logger)
    )]
    return [
        h for logger in loggers for h in logger.handlers
        if isinstance(h, logging.StreamHandler) and not isinstance(getattr(type(h), "stream", None), property)
    ]


_lock = threading.Lock()
_users = 0
_capture: _Capture | None = None


@contextlib.contextmanager
def native_stderr_to_logging(logger_name: str) -> Iterator[None]:
    """Inside the block, what native code writes to fd 2 is logged (logger ``logger_name``, each line at
    the level it names) instead of reaching the console; nested and concurrent blocks share one capture,
    undone when the last one ends.

    Python's ``sys.stderr`` (progress bars, ``print(file=sys.stderr)``) and the log handlers that wrote
    to it keep writing to the console; an object that kept the old ``sys.stderr`` from before the block
    (e.g. a progress bar created earlier) writes into the capture. A process started inside the block
    inherits the captured fd 2.
    """
    global _users, _capture
    with _lock:
        if _users == 0:
            _capture = _Capture(logger_name)
        _users += 1
    try:
        yield
    finally:
        with _lock:
            _users -= 1
            if _users == 0 and _capture is not None:
                _capture.close()
                _capture = None
