"""The console: native stderr becomes log records, and a default conversion shows only our own lines."""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from bag_helpers import hand_video_bag

from lerobot_handshadow.console import QuietThirdParty, native_level, native_stderr_to_logging

REPO = Path(__file__).resolve().parents[1]
OUR_LINE = re.compile(r"^\d\d:\d\d:\d\d (DEBUG|INFO|WARNING|ERROR|CRITICAL) lerobot_handshadow[\w.]*: ")
BAR = re.compile(r"^\s*(detect|write) \S+\.bag")
"""A progress bar of the converter's two processes (tqdm redraws it after each carriage return)."""


def test_native_writes_to_fd2_are_logged_while_python_stderr_keeps_the_console(
    capfd: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.DEBUG, logger="native_test")
    before = os.fstat(2)
    with native_stderr_to_logging("native_test"), native_stderr_to_logging("native_test"):  # nested
        os.write(2, b"W0000 00:00:1797585005.27 11985 inference_runner_litert.cc:1433] not aligned\n")
        os.write(2, b"INFO: Created TensorFlow Lite XNNPACK delegate for CPU.\nno newline at the end")
        print("a progress bar", file=sys.stderr)
    after = os.fstat(2)
    assert (before.st_dev, before.st_ino) == (after.st_dev, after.st_ino), "fd 2 is restored"
    os.write(2, b"native again\n")
    err = capfd.readouterr().err
    assert "a progress bar" in err and "native again" in err
    assert "aligned" not in err and "XNNPACK" not in err
    assert [(r.levelno, r.getMessage()[:5]) for r in caplog.records if r.name == "native_test"] == [
        (logging.WARNING, "W0000"), (logging.INFO, "INFO:"), (logging.WARNING, "no ne"),
    ]


def test_native_levels_and_the_third_party_filter() -> None:
    assert native_level("E0000 00:00:1.0 1 x.cc:1] failed") == logging.ERROR
    assert native_level("F0000 00:00:1.0 1 x.cc:1] Check failed") == logging.CRITICAL
    assert native_level("ERROR: tensor") == logging.ERROR
    assert native_level("I0000 00:00:1.0 1 gl_context.cc:1] ok") == logging.INFO

    def passes(name: str, level: int) -> bool:
        return QuietThirdParty().filter(logging.LogRecord(name, level, __file__, 1, "m", None, None))

    assert passes("lerobot_handshadow.convert.observe", logging.INFO)
    assert not passes("lerobot.configs.video", logging.INFO)
    assert not passes("mediapipe", logging.WARNING)
    assert passes("mediapipe", logging.ERROR)


def _third_party_lines(stderr: str) -> list[str]:
    segments = (s for line in stderr.splitlines() for s in line.split("\r"))
    return [s for s in segments if s.strip() and not OUR_LINE.match(s) and not BAR.match(s)]


@pytest.mark.slow
def test_a_default_conversion_prints_no_third_party_lines(
    hand_video: Path, hand_model_path: Path, tmp_path: Path
) -> None:
    """The real command on 20 frames of the real hand video with MediaPipe: without ``--verbose``
    stderr holds only our log lines and progress bars; with it, MediaPipe's native lines and
    LeRobot's are there, as log records."""
    bag = tmp_path / "hand.bag"
    hand_video_bag(hand_video, bag, n_frames=20)
    config = tmp_path / "model.yaml"
    config.write_text(f"detector: {{model_path: {hand_model_path}}}\n")
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "PYTHONPATH": str(REPO)}

    def convert(name: str, *extra: str) -> subprocess.CompletedProcess[str]:
        cmd = [sys.executable, "-m", "lerobot_handshadow.convert", "--bag", str(bag),
               "--repo-id", f"t/{name}", "--root", str(tmp_path / name), "--config", str(config), *extra]
        proc = subprocess.run(cmd, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 0, proc.stderr[-3000:]
        return proc

    quiet = convert("quiet")
    assert "detect hand.bag" in quiet.stderr and "write hand.bag" in quiet.stderr  # the bars are kept
    assert _third_party_lines(quiet.stderr) == [], quiet.stderr[-3000:]

    verbose = _third_party_lines(convert("verbose", "--verbose", "--no-progress").stderr)
    assert any(" mediapipe: " in line and "LiteRT" in line for line in verbose), verbose[:20]
    assert any(" lerobot.configs.video: Using video codec" in line for line in verbose), verbose[:20]
    assert not any(line.startswith(("INFO: ", "W0000")) for line in verbose), "native lines are log records"
