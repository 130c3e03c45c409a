"""configs/*.yaml are real, loadable configurations of the converter."""

from __future__ import annotations

from pathlib import Path

import draccus
import pytest

from lerobot_handshadow.convert.config import ConvertConfig, dump_config, load_config

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_default_yaml_documents_exactly_the_defaults() -> None:
    assert load_config(CONFIGS / "default.yaml") == ConvertConfig()


def test_dump_round_trips(tmp_path: Path) -> None:
    config = load_config(CONFIGS / "paper.yaml")
    path = tmp_path / "roundtrip.yaml"
    path.write_text(dump_config(config))
    assert load_config(path) == config


def test_paper_yaml_overrides_only_what_it_names() -> None:
    paper, default = load_config(CONFIGS / "paper.yaml"), ConvertConfig()
    assert paper.joint_smoothing.method == "ema" and paper.joint_smoothing.ema_alpha == 0.5
    assert paper.landmark_smoothing.method == "ema" and paper.landmark_smoothing.ema_alpha == 0.8
    assert paper.deproject.window_px == 1 and paper.gaps.bridging.max_gap_s == 0.0
    assert paper.output.units == "range_m100_100" and paper.hand_pose.tool_offset_m == (0.0, 0.0, 0.0)
    assert paper.ik == default.ik and paper.camera == default.camera and paper.selection == default.selection


def test_bad_config_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("joint_smoothing:\n  methd: ema\n")
    with pytest.raises(draccus.utils.DecodingError, match="methd"):
        load_config(bad)
    with pytest.raises(FileNotFoundError, match=r"missing\.yaml"):
        load_config(tmp_path / "missing.yaml")
    bad.write_text("output: {vcodec: mjpeg}\n")
    with pytest.raises(ValueError, match=r"bad\.yaml: output\.vcodec 'mjpeg' is not supported: use one"):
        load_config(bad)
    bad.write_text("output: {camera_key: images.front}\n")
    with pytest.raises(ValueError, match=r"output\.camera_key 'images\.front' is not a camera name"):
        load_config(bad)
