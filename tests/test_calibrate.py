"""``python -m lerobot_handshadow.calibrate``: the printed board at true scale, a still camera's pose
from a rendered recording of the board (the real CLI, the real bag reader and depth aligner), and
a recording without the board refused with its name.

The recording is the built-in sample's ray-cast render (hand, block, wood table, the board's page
as a supersampled decal on the table) seen from the ``paper_stand`` pose, 9 frames over the 4 s
task, so the hand hides part of the board in some of them.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig, camera_to_base
from lerobot_handshadow.convert.camera_pose.marker import M_PER_INCH, BoardEstimator, MarkerConfig
from lerobot_handshadow.convert.sample.builtin import SampleConfig, write_sample_recording
from lerobot_handshadow.types import Intrinsics

ROOT = Path(__file__).resolve().parents[1]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "lerobot_handshadow.calibrate", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )


@pytest.fixture(scope="module")
def board_bag(tmp_path_factory: pytest.TempPathFactory):
    bag = tmp_path_factory.mktemp("calibrate") / "board.bag"
    truth = write_sample_recording(bag, SampleConfig(duration_s=4.0, fps=2.0, marker=MarkerConfig()))
    return bag, truth


def test_board_png_is_true_scale(tmp_path: Path) -> None:
    """The PNG says its resolution; at that resolution a square is exactly ``square_m``."""
    result = _run("board", "--out", str(tmp_path / "board.png"), "--dpi", "200")
    assert result.returncode == 0, result.stderr
    image = Image.open(tmp_path / "board.png")
    dpi = image.info["dpi"][0]
    config = MarkerConfig()
    px_per_m = dpi / M_PER_INCH
    assert image.size[0] / px_per_m == pytest.approx(0.297, abs=0.001)  # A4 landscape
    page = np.asarray(image)
    detection = BoardEstimator(config, Intrinsics(page.shape[1], page.shape[0], 1.0, 1.0, 0.0, 0.0)).detect(
        page
    )
    rows = detection.uv_px.reshape(config.squares_y - 1, config.squares_x - 1, 2)
    np.testing.assert_allclose(np.diff(rows[..., 0], axis=1), config.square_m * px_per_m, atol=0.1)
    assert "print at 100 %" in image.info["Description"]


def test_board_pdf_page_is_the_paper(tmp_path: Path) -> None:
    """The PDF's page is A4 landscape (841.9 × 595.3 pt), so printing at 100 % gives true scale."""
    result = _run("board", "--out", str(tmp_path / "board.png"), "--pdf")
    assert result.returncode == 0, result.stderr
    pdf = (tmp_path / "board.pdf").read_bytes()
    box = re.search(rb"/MediaBox \[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", pdf)
    assert box is not None
    width_pt, height_pt = (float(v) for v in box.groups())
    assert width_pt == pytest.approx(297 / 25.4 * 72, abs=0.5)
    assert height_pt == pytest.approx(210 / 25.4 * 72, abs=0.5)


def test_static_calibration_recovers_the_camera_pose(board_bag, tmp_path: Path) -> None:
    """Robust mean over the frames that show the board (the hand covers part of it): measured
    0.21 mm, 0.017° from the renderer's pose over 8 frames with OpenCV 4.13, 0.73 mm, 0.065° over 7
    with OpenCV 4.14 (whose ArUco detector drops the most covered view); bounds 1.5 mm, 0.13° (≈ 2×
    the worse; the issue asks 3 mm / 0.3°). The YAML is a camera preset the converter reads."""
    bag, truth = board_bag
    out = tmp_path / "my_camera.yaml"
    result = _run("--bag", str(bag), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "spread" in result.stdout and "mm" in result.stdout
    T = camera_to_base(CameraPoseConfig(preset=str(out))).matrix
    dt_mm = np.linalg.norm(T[:3, 3] - truth.T_base_cam[:3, 3]) * 1e3
    cos = (np.trace(T[:3, :3].T @ truth.T_base_cam[:3, :3]) - 1.0) / 2.0
    dr_deg = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    assert dt_mm < 1.5 and dr_deg < 0.13, (dt_mm, dr_deg)


def test_recording_without_the_board_is_refused_by_name(tmp_path: Path) -> None:
    bag = tmp_path / "no_board.bag"
    write_sample_recording(bag, SampleConfig(duration_s=0.4, fps=5.0))
    result = _run("--bag", str(bag), "--out", str(tmp_path / "cam.yaml"))
    assert result.returncode == 2
    assert str(bag) in result.stderr and "marker board" in result.stderr and "not found" in result.stderr
    assert not (tmp_path / "cam.yaml").exists()
