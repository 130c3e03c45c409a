"""What the dataset being written is: the message that tells the writer process its job."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lerobot_handshadow.convert.dataset.output_config import OutputConfig
from lerobot_handshadow.convert.recording.sources import RecordingConfig


@dataclass(frozen=True)
class DatasetSpec:
    """What the dataset is: where LeRobot writes it, its rate, image size and contents."""

    repo_id: str
    root: Path
    """Folder LeRobot creates and writes (the converter's staging folder)."""
    scratch: Path
    """Existing folder on the same file system for the videos being encoded (the caller removes it)."""
    fps: int
    height: int
    width: int
    """Colour image size (px)."""
    output: OutputConfig
    task: str
    urdf: str | None = None
    """SO-101 URDF of the optional simulated view."""
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    """How the writer process reads the recordings (as the converter does)."""
