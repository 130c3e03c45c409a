"""Frame folders: colour images + 16-bit depth PNGs + a small camera file (TUM RGB-D, HO-3D,
DexYCB-style datasets, or frames exported from any RGB-D camera)::

    my_recording/
      camera.yaml            (or camera.json)
      color/  000000.jpg 000001.jpg …      (or rgb/; .png, .jpg or .jpeg; 8-bit)
      depth/  000000.png 000001.png …      (16-bit single-channel PNG, raw depth codes, 0 = none)

File names give the capture times: integer stems are frame numbers (``t = n / fps``), stems with
a decimal point are seconds (TUM RGB-D's ``1305031102.175304.png``). Colour and depth frames are
paired by time, like a camera's streams, so the two folders need not hold the same names.

``camera.yaml``::

    fps: 30                  # needed for frame-number names; else measured from the times
    depth_units_m: 0.001     # metres per depth code (TUM RGB-D: 0.0002)
    color: {width: 640, height: 480, fx: 615.0, fy: 615.0, cx: 319.5, cy: 239.5,
            model: none, coeffs: [0, 0, 0, 0, 0]}      # model/coeffs optional
    depth: {...}             # optional: default = color (depth registered to the colour image)
    depth_to_color:          # optional: default identity; p_color = R · p_depth + t
      rotation: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
      translation_m: [0.015, 0.0, 0.0]
"""

from __future__ import annotations

import itertools
import json
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from lerobot_handshadow.camera.lens import SUPPORTED_DISTORTION_MODELS
from lerobot_handshadow.convert.depth.align import AlignConfig
from lerobot_handshadow.convert.recording.base import Recording, read_only
from lerobot_handshadow.convert.recording.timeline import measured_fps
from lerobot_handshadow.types import Intrinsics, RigidTransform

CAMERA_FILES = ("camera.yaml", "camera.yml", "camera.json")
COLOR_FOLDERS = ("color", "rgb")
DEPTH_FOLDER = "depth"
COLOR_SUFFIXES = (".png", ".jpg", ".jpeg")
_INTEGER = re.compile(r"^\d+$")
_SECONDS = re.compile(r"^\d+\.\d+$")


def is_frame_folder(path: Path) -> bool:
    """Whether ``path`` is a folder with a camera file (the marker of this layout)."""
    return path.is_dir() and any((path / name).is_file() for name in CAMERA_FILES)


class FrameFolderRecording(Recording):
    """An opened frame folder (see the module docstring for the layout)."""

    def __init__(self, path: Path, align: AlignConfig | None = None) -> None:
        self.path = path
        self.align_config = align or AlignConfig()
        camera = self._read_camera_file()
        color_dir = next((path / n for n in COLOR_FOLDERS if (path / n).is_dir()), None)
        if color_dir is None:
            raise self._error(
                f"no colour folder: expected {' or '.join(COLOR_FOLDERS)}/ beside the camera file"
            )
        if not (path / DEPTH_FOLDER).is_dir():
            raise self._error(
                f"no depth folder: expected {DEPTH_FOLDER}/ (16-bit PNGs) beside the camera file"
            )
        declared_fps = camera.get("fps")
        if declared_fps is not None and not (isinstance(declared_fps, int | float) and declared_fps > 0):
            raise self._error(
                f"fps: {declared_fps!r} in the camera file is not a positive number of frames/s"
            )
        color_files = [p for p in sorted(color_dir.iterdir()) if p.suffix.lower() in COLOR_SUFFIXES]
        depth_files = [p for p in sorted((path / DEPTH_FOLDER).iterdir()) if p.suffix.lower() == ".png"]
        self._color = self._timed(color_files, color_dir, declared_fps)
        self._depth = self._timed(depth_files, path / DEPTH_FOLDER, declared_fps)
        color_t = [t for t, _ in self._color]
        self.measured_color_fps = measured_fps(color_t)
        fps = declared_fps or self.measured_color_fps
        if fps is None:
            raise self._error("one colour frame and no fps: set fps in the camera file")
        self.color_fps = self.depth_fps = float(fps)
        self.n_color_frames, self.n_depth_frames = len(self._color), len(self._depth)
        self.duration_s = color_t[-1] - color_t[0]
        self.color_intrinsics = self._intrinsics(camera, "color")
        self.depth_intrinsics = (
            self._intrinsics(camera, "depth") if "depth" in camera else self.color_intrinsics
        )
        self.depth_to_color = self._extrinsics(camera.get("depth_to_color"))
        units = camera.get("depth_units_m", 0.001)
        if not (isinstance(units, int | float) and math.isfinite(units) and units > 0):
            raise self._error(
                f"depth_units_m: {units!r} in the camera file is not a positive number of metres"
            )
        self.depth_units_m = float(units)
        self.color_encoding = color_files[0].suffix.lower().lstrip(".")
        self._check_first_frames()

    # -- opening ---------------------------------------------------------------------------

    def _read_camera_file(self) -> dict[str, Any]:
        if not self.path.is_dir():
            raise self._error("not a folder (a frame folder holds camera.yaml, color/ and depth/)")
        camera_file = next((self.path / n for n in CAMERA_FILES if (self.path / n).is_file()), None)
        if camera_file is None:
            raise self._error(f"no camera file: expected one of {', '.join(CAMERA_FILES)}")
        self._camera_file = camera_file
        try:
            text = camera_file.read_text()
            camera = json.loads(text) if camera_file.suffix == ".json" else yaml.safe_load(text)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, yaml.YAMLError) as err:
            raise self._error(f"{camera_file.name} is unreadable: {err}") from None
        if not isinstance(camera, dict) or "color" not in camera:
            raise self._error(
                f"{camera_file.name} must be a mapping with at least a 'color' section (intrinsics)"
            )
        return camera

    def _timed(self, files: list[Path], folder: Path, fps: float | None) -> list[tuple[float, Path]]:
        """(capture time s, file) sorted by time, from the file names."""
        if not files:
            raise self._error(f"{folder.name}/ holds no images")
        stems = [p.stem for p in files]
        if all(_INTEGER.match(s) for s in stems):
            if fps is None:
                raise self._error(
                    f"{folder.name}/ names frames by number ({files[0].name}): set fps in the camera file"
                )
            times = [int(s) / fps for s in stems]
        elif all(_SECONDS.match(s) for s in stems):
            times = [float(s) for s in stems]
        else:
            bad = next(p.name for p in files if not (_INTEGER.match(p.stem) or _SECONDS.match(p.stem)))
            raise self._error(
                f"{folder.name}/{bad}: file names must all be frame numbers (000123.png) or all times in "
                "seconds (1305031102.175304.png)"
            )
        timed = sorted(zip(times, files, strict=True))
        for (t0, a), (t1, b) in itertools.pairwise(timed):
            if t1 == t0:
                raise self._error(f"{folder.name}/: {a.name} and {b.name} have the same capture time")
        return timed

    def _intrinsics(self, camera: dict[str, Any], key: str) -> Intrinsics:
        section = camera[key]
        where = f"{self._camera_file.name} '{key}'"
        if not isinstance(section, dict):
            raise self._error(f"{where} must be a mapping of width, height, fx, fy, cx, cy")
        missing = [k for k in ("width", "height", "fx", "fy", "cx", "cy") if k not in section]
        if missing:
            raise self._error(f"{where} lacks {', '.join(missing)}")
        coeffs = tuple(float(c) for c in section.get("coeffs", (0.0,) * 5))
        model = str(section.get("model", "none"))
        try:
            intr = Intrinsics(
                int(section["width"]),
                int(section["height"]),
                float(section["fx"]),
                float(section["fy"]),
                float(section["cx"]),
                float(section["cy"]),
                model,
                (*coeffs, *(0.0,) * (5 - len(coeffs))),
            )
        except (TypeError, ValueError) as err:
            raise self._error(f"{where}: {err}") from None
        if not (intr.width > 0 and intr.height > 0 and intr.fx > 0 and intr.fy > 0):
            raise self._error(f"{where}: sizes and focal lengths must be positive")
        if len(coeffs) > 5 or (intr.has_distortion and model not in SUPPORTED_DISTORTION_MODELS):
            raise self._error(
                f"{where}: distortion model {model!r} with {len(coeffs)} coefficients is not supported; "
                f"expected one of {SUPPORTED_DISTORTION_MODELS} with up to 5"
            )
        return intr

    def _extrinsics(self, section: Any) -> RigidTransform:
        if section is None:
            return RigidTransform.identity()
        where = f"{self._camera_file.name} 'depth_to_color'"
        try:
            R = np.asarray(section["rotation"], dtype=np.float64)
            t = np.asarray(section["translation_m"], dtype=np.float64)
        except (KeyError, TypeError, ValueError) as err:
            raise self._error(f"{where} needs rotation (3x3) and translation_m (3): {err}") from None
        if R.shape != (3, 3) or t.shape != (3,) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
            raise self._error(f"{where}: rotation must be a 3x3 rotation matrix and translation_m 3 numbers")
        return RigidTransform(R, t)

    def _check_first_frames(self) -> None:
        """Decode one frame of each stream: wrong sizes or depth formats fail the opening."""
        self._decode_color(self._color[0][1])
        self._decode_depth(self._depth[0][1])

    # -- reading ---------------------------------------------------------------------------

    def _color_items(self) -> Iterator[tuple[float, Path]]:
        t0 = self._color[0][0]
        return ((t - t0, p) for t, p in self._color)

    def _depth_items(self) -> Iterator[tuple[float, Path]]:
        t0 = self._color[0][0]
        return ((t - t0, p) for t, p in self._depth)

    def _read(self, file: Path) -> np.ndarray:
        image = cv2.imread(str(file), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise self._error(f"{file.relative_to(self.path)}: not a readable image")
        return image

    def _decode_color(self, item: Path) -> np.ndarray:
        image = self._read(item)
        intr = self.color_intrinsics
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] not in (3, 4):
            raise self._error(
                f"{item.relative_to(self.path)}: colour images must be 8-bit RGB(A), got {image.dtype} "
                f"with shape {image.shape}"
            )
        if image.shape[:2] != (intr.height, intr.width):
            raise self._error(
                f"{item.relative_to(self.path)}: {image.shape[1]}x{image.shape[0]}, but the camera file's "
                f"colour intrinsics are {intr.width}x{intr.height}"
            )
        return read_only(
            cv2.cvtColor(image, cv2.COLOR_BGRA2RGB if image.shape[2] == 4 else cv2.COLOR_BGR2RGB)
        )

    def _decode_depth(self, item: Path) -> np.ndarray:
        image = self._read(item)
        intr = self.depth_intrinsics
        if image.dtype != np.uint16 or image.ndim != 2:
            raise self._error(
                f"{item.relative_to(self.path)}: depth must be a 16-bit single-channel PNG, got "
                f"{image.dtype} with shape {image.shape}"
            )
        if image.shape != (intr.height, intr.width):
            raise self._error(
                f"{item.relative_to(self.path)}: {image.shape[1]}x{image.shape[0]}, but the depth "
                f"intrinsics are {intr.width}x{intr.height}"
            )
        return read_only(image)

    def close(self) -> None:
        """Nothing stays open between frames."""
