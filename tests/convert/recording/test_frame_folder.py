"""Frame folders (colour images + 16-bit depth PNGs + camera.yaml/json) through the reader interface."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from rgbd_sources import write_frame_folder

from lerobot_handshadow.convert.recording.base import RecordingError
from lerobot_handshadow.convert.recording.frame_folder import FrameFolderRecording
from lerobot_handshadow.convert.recording.sources import open_recording
from lerobot_handshadow.types import Intrinsics

COLOR = Intrinsics(80, 60, 75.0, 75.5, 39.6, 29.8, "brown_conrady", (0.02, -0.01, 0.0, 0.0, 0.0))
DEPTH = Intrinsics(64, 48, 58.0, 58.0, 31.5, 23.5)
R = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]


def _images(n: int, seed: int, depth: bool, intr: Intrinsics = COLOR) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    if depth:
        return [rng.integers(0, 5000, (intr.height, intr.width), dtype=np.uint16) for _ in range(n)]
    return [rng.integers(0, 256, (intr.height, intr.width, 3), dtype=np.uint8) for _ in range(n)]


@pytest.mark.parametrize("as_json", [False, True])
def test_numbered_frames_with_their_own_depth_camera(as_json: bool, tmp_path: Path) -> None:
    rgbs, codes = _images(5, 0, False), _images(5, 1, True, DEPTH)
    camera = {
        "fps": 15,
        "depth_units_m": 0.0002,
        "depth": {k: getattr(DEPTH, k) for k in ("width", "height", "fx", "fy", "cx", "cy")},
        "depth_to_color": {"rotation": R.tolist(), "translation_m": [0.015, 0.001, -0.002]},
    }
    names = [f"{k:06d}" for k in range(5)]
    folder = write_frame_folder(
        tmp_path / "rec",
        COLOR,
        list(zip(names, rgbs, strict=True)),
        list(zip(names, codes, strict=True)),
        camera,
        as_json=as_json,
    )
    with open_recording(folder) as rec:
        assert isinstance(rec, FrameFolderRecording)
        assert rec.color_intrinsics == COLOR and rec.depth_intrinsics == DEPTH
        np.testing.assert_allclose(rec.depth_to_color.R, R)
        np.testing.assert_allclose(rec.depth_to_color.t_m, [0.015, 0.001, -0.002])
        assert rec.depth_units_m == 0.0002 and rec.color_fps == 15.0 and rec.color_encoding == "png"
        assert (rec.n_color_frames, rec.n_depth_frames, rec.duration_s) == (5, 5, pytest.approx(4 / 15))
        frames = list(rec.iter_frames(align=True))
    assert [f.t_color_s for f in frames] == pytest.approx([k / 15 for k in range(5)])
    for frame, rgb, raw in zip(frames, rgbs, codes, strict=True):
        np.testing.assert_array_equal(frame.color_rgb, rgb)
        np.testing.assert_array_equal(frame.depth_raw, raw)
        assert frame.depth_m.shape == (COLOR.height, COLOR.width)


def test_tum_style_names_in_seconds_pair_by_time(tmp_path: Path) -> None:
    """TUM RGB-D: rgb/ with JPEG-like names in seconds, depth at other times; no fps: measured."""
    rgbs, codes = _images(4, 2, False), _images(6, 3, True)
    color_t = 1305031102.175304 + np.arange(4) / 30
    depth_t = 1305031102.160407 + np.arange(6) / 30 * (4 / 6) * 1.5
    folder = write_frame_folder(
        tmp_path / "tum",
        COLOR,
        [(f"{t:.6f}", rgb) for t, rgb in zip(color_t, rgbs, strict=True)],
        [(f"{t:.6f}", c) for t, c in zip(depth_t, codes, strict=True)],
        {"depth_units_m": 0.0002},
    )
    (folder / "color").rename(folder / "rgb")
    with open_recording(folder) as rec:
        assert rec.color_fps == pytest.approx(30.0, rel=1e-3)
        frames = list(rec.iter_frames(align=False))
    for frame in frames:
        nearest = int(np.argmin(np.abs(depth_t - color_t[frame.index])))
        np.testing.assert_array_equal(frame.depth_raw, codes[nearest])
        assert frame.t_depth_s == pytest.approx(depth_t[nearest] - color_t[0], abs=1e-6)


def test_jpeg_colour(tmp_path: Path) -> None:
    u, v = np.meshgrid(np.linspace(0, 1, COLOR.width), np.linspace(0, 1, COLOR.height))
    rgb = np.stack([40 + 180 * u, 200 - 120 * v, 60 + 90 * u * v], axis=-1).astype(np.uint8)
    folder = write_frame_folder(
        tmp_path / "jpg",
        COLOR,
        [("0", rgb), ("1", rgb)],
        [("0", _images(1, 4, True)[0])],
        {"fps": 30},
        ".jpg",
    )
    with open_recording(folder) as rec:
        frames = list(rec.iter_frames(align=False))
    assert rec.color_encoding == "jpg" and len(frames) == 2
    for frame in frames:  # JPEG is lossy: a smooth image stays within a few levels
        assert np.abs(frame.color_rgb.astype(int) - rgb).mean() < 2.0


def _folder(tmp_path: Path, name: str, **camera: object) -> Path:
    return write_frame_folder(
        tmp_path / name,
        COLOR,
        [("000000", _images(1, 5, False)[0])],
        [("000000", _images(1, 6, True)[0])],
        {"fps": 30, **camera},
    )


def test_bad_frame_folders_name_the_file_and_the_problem(tmp_path: Path) -> None:
    cases: list[tuple[Path, str]] = []
    no_fps = _folder(tmp_path, "no_fps")
    yaml_text = yaml.safe_load((no_fps / "camera.yaml").read_text())
    del yaml_text["fps"]
    (no_fps / "camera.yaml").write_text(yaml.safe_dump(yaml_text))
    cases.append((no_fps, "names frames by number .* set fps"))
    no_depth = _folder(tmp_path, "no_depth")
    shutil.rmtree(no_depth / "depth")
    cases.append((no_depth, "no depth folder"))
    eight_bit = _folder(tmp_path, "eight_bit")
    cv2.imwrite(str(eight_bit / "depth" / "000000.png"), np.zeros((60, 80), np.uint8))
    cases.append((eight_bit, "depth must be a 16-bit single-channel PNG"))
    small = _folder(tmp_path, "small")
    cv2.imwrite(str(small / "color" / "000000.png"), np.zeros((10, 10, 3), np.uint8))
    cases.append((small, "10x10, but the camera file's colour intrinsics are 80x60"))
    mixed = _folder(tmp_path, "mixed")
    cv2.imwrite(str(mixed / "color" / "frame_a.png"), np.zeros((60, 80, 3), np.uint8))
    cases.append((mixed, "frame_a.png: file names must all be frame numbers"))
    cases.append(
        (
            _folder(
                tmp_path,
                "bad_rot",
                depth_to_color={"rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]], "translation_m": [0, 0, 0]},
            ),
            "3x3 rotation matrix",
        )
    )
    cases.append((_folder(tmp_path, "bad_units", depth_units_m=-1), "depth_units_m: -1"))
    not_a_recording = tmp_path / "plain"
    not_a_recording.mkdir()
    cases.append((not_a_recording, "is a folder but not a recording"))
    for folder, problem in cases:
        with pytest.raises(RecordingError, match=problem) as err:
            open_recording(folder)
        assert str(folder) in str(err.value)
