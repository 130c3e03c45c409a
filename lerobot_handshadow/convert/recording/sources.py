"""Which reader reads a recording, chosen by the file given; every one gives a
:class:`~lerobot_handshadow.convert.recording.base.Recording`.

* RealSense SDK / Viewer ``.bag`` (ROS 1, file starts with ``#ROSBAG V2.0``): :mod:`.bag_reader`;
* ROS 2 bag (a folder with ``metadata.yaml``, or one ``.mcap`` / ``.db3`` file): :mod:`.rosbag2_reader`;
* frame folder (``camera.yaml`` + ``color/`` + ``depth/``): :mod:`.frame_folder`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lerobot_handshadow.convert.recording.bag_reader import BagReaderConfig
from lerobot_handshadow.convert.recording.bag_reader import open_recording as open_ros1_bag
from lerobot_handshadow.convert.recording.base import Recording, RecordingError
from lerobot_handshadow.convert.recording.frame_folder import FrameFolderRecording, is_frame_folder
from lerobot_handshadow.convert.recording.rosbag2_reader import Rosbag2Config, Rosbag2Recording, is_rosbag2

RECORDING_SUFFIXES = (".bag", ".mcap", ".db3")
"""Files a folder of recordings is searched for (besides ROS 2 bag folders and frame folders)."""
FORMATS = (
    "a RealSense .bag, a ROS 2 bag (.mcap, .db3 or a folder with metadata.yaml) or a frame folder "
    "(camera.yaml, color/, depth/)"
)


@dataclass(frozen=True)
class RecordingConfig:
    """How recordings are read (per format)."""

    ros2: Rosbag2Config = field(default_factory=Rosbag2Config)
    """ROS 2 bags: topic names (default: found automatically) and 16-bit depth units."""


def is_recording(path: Path) -> bool:
    """Whether ``path`` is itself one recording (a folder of recordings is not)."""
    return (path.is_file() and path.suffix.lower() in RECORDING_SUFFIXES) or (
        path.is_dir() and (is_rosbag2(path) or is_frame_folder(path))
    )


def open_recording(path: str | Path, config: RecordingConfig | None = None) -> Recording:
    """Open the recording at ``path`` with the reader its format needs; :class:`RecordingError`
    (naming the file and the problem) on bad input."""
    path = Path(path)
    config = config or RecordingConfig()
    if path.is_dir():
        if is_rosbag2(path):
            return Rosbag2Recording(path, config.ros2)
        if is_frame_folder(path):
            return FrameFolderRecording(path)
        raise RecordingError(f"{path}: is a folder but not a recording; expected {FORMATS}")
    if path.suffix.lower() in (".mcap", ".db3"):
        return Rosbag2Recording(path, config.ros2)
    return open_ros1_bag(path, BagReaderConfig())  # its errors name what a RealSense bag needs


def find_recordings(paths: list[Path]) -> list[Path]:
    """Each path as a recording, or a folder of them expanded (sorted); every path must exist."""
    found: list[Path] = []
    for path in paths:
        if not path.exists():
            raise RecordingError(f"{path}: no such file or folder")
        if path.is_file() or is_recording(path):
            found.append(path)
            continue
        inside = sorted(p for p in path.iterdir() if is_recording(p))
        if not inside:
            raise RecordingError(f"{path}: folder contains no recordings ({FORMATS})")
        found.extend(inside)
    return found
