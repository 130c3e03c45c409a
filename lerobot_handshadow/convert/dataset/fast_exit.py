"""Ending a process fast once all its work is written and reported."""

from __future__ import annotations

import logging
import os
import sys
from typing import NoReturn


def exit_now(code: int) -> NoReturn:
    """End this process once everything is written, joined and reported: logs and streams flushed,
    the interpreter's teardown skipped (≈ 0.2 s with MediaPipe loaded, ≈ 1 s with torch)."""
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
