"""configs/*.yaml are real, loadable configurations of the converter."""

from __future__ import annotations

from pathlib import Path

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
    with pytest.raises(ValueError, match=r"bad\.yaml: .*methd"):
        load_config(bad)
    with pytest.raises(FileNotFoundError, match=r"missing\.yaml"):
        load_config(tmp_path / "missing.yaml")
    bad.write_text("output: {vcodec: mjpeg}\n")
    with pytest.raises(ValueError, match=r"bad\.yaml: output\.vcodec 'mjpeg' is not supported: use one"):
        load_config(bad)
    bad.write_text("output: {camera_key: images.front}\n")
    with pytest.raises(ValueError, match=r"output\.camera_key 'images\.front' is not a camera name"):
        load_config(bad)


BAD_FILES = {  # file text → what the message says (after the file's name)
    "- 1\n- 2\n": "a configuration is a mapping of sections to settings .* this file holds a list",
    "ik: {z_min_m: 0.03\n": "not valid YAML at line 2, column 1: expected ',' or '}'",
    "ik:\n  z_min_m: [1\n": "not valid YAML at line 3",
    "camera: {preset: paper_stand, matrix: [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]]}\n":
        r"camera gives both a preset \('paper_stand'\) and a pose",
    "ik: {z_min_m: .nan}\n": r"ik\.z_min_m is NaN",
    "hand_pose: {tool_offset_m: [0, .nan, 0]}\n": r"hand_pose\.tool_offset_m is NaN",
    "output: {camera_key: ''}\n": r"output\.camera_key '' is not a camera name",
    "camera: {preset: null, matrix: [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.5], [0, 0, 0, 1]]}\n":
        r"camera: camera matrix: the 3×3 block must be a rotation",
    "fps: 0\n": "fps must be a positive rate or null",
    "joint_smoothing: {cutoff_hz: -1}\n": r"JointSmoothingConfig: cutoff_hz must be > 0",
    "landmark_smoothing: {ema_alpha: 0}\n": r"SmoothingConfig: .* ema_alpha in \(0, 1\]",
}


@pytest.mark.parametrize("text", list(BAD_FILES))
def test_every_bad_setting_names_the_file_the_key_and_the_reason(text: str, tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"^" + str(path).replace(".", r"\.") + ": " + BAD_FILES[text]):
        load_config(path)


@pytest.mark.parametrize("text", ["", "# only comments\n", "null\n"])
def test_a_file_without_settings_means_the_defaults(
    text: str, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert load_config(path) == ConvertConfig()
    assert "holds no settings: using the defaults" in caplog.text


def test_a_saved_config_with_a_camera_matrix_loads_again(tmp_path: Path) -> None:
    """A dataset's config.yaml (every key written) is a valid --config: a pose given, its preset is null."""
    path = tmp_path / "camera.yaml"
    path.write_text("camera:\n  matrix: [[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0.5], [0, 0, 0, 1]]\n")
    config = load_config(path)
    path.write_text(dump_config(config))
    assert load_config(path) == config and config.camera.preset is None
