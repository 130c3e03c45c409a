"""The converter's whole configuration: one dataclass per stage, loadable from ``configs/*.yaml``.

Every field has a documented default; a YAML file (``--config``) overrides any subset, e.g.::

    camera: {preset: paper_stand}
    ik: {z_min_m: 0.03}
    joint_smoothing: {method: ema, ema_alpha: 0.5}
"""

from __future__ import annotations

import dataclasses
import io
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import draccus
import yaml

from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig, camera_to_base
from lerobot_handshadow.convert.dataset.output_config import OutputConfig
from lerobot_handshadow.convert.depth.deproject import DeprojectConfig
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig
from lerobot_handshadow.convert.hands.tracking import HandSelectionConfig
from lerobot_handshadow.convert.lift.config_lift import LiftConfig
from lerobot_handshadow.convert.observe import ObserveConfig
from lerobot_handshadow.convert.recording.sources import RecordingConfig
from lerobot_handshadow.convert.retarget.camera_motion import CameraMotionConfig
from lerobot_handshadow.convert.retarget.filters import SmoothingConfig, butterworth2
from lerobot_handshadow.convert.retarget.gaps import GapBridgingConfig
from lerobot_handshadow.convert.retarget.gripper import GripperConfig
from lerobot_handshadow.convert.retarget.hand_pose import HandPoseConfig
from lerobot_handshadow.convert.retarget.joint_smoothing import JointSmoothingConfig
from lerobot_handshadow.robot.ik import IKConfig

logger = logging.getLogger(__name__)


@dataclass
class GapPolicyConfig:
    """What happens to frames without a valid gripper target."""

    bridging: GapBridgingConfig = field(default_factory=GapBridgingConfig)
    """Interior gaps up to ``max_gap_s`` are interpolated in 3-D (camera frame) and marked bridged."""
    trim_ends: bool = True
    """Drop the frames before the first and after the last frame with an accepted hand (frames in
    between without a gripper target hold the nearest action)."""
    # Longer interior gaps always hold the last action (the arm waits; nothing is invented).


@dataclass
class ConvertConfig:
    """All stages: ``bag → landmarks → 3-D (lift) → base → target → IK → gripper → smoothing → dataset``."""

    fps: float | None = None
    """Output frame rate; default: the colour stream's rate."""
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    """How recordings are read (ROS 2 bags: topic names, found automatically by default)."""
    task: str = "Pick up the object and place it at the target location."
    urdf: str | None = None
    """SO-101 URDF for kinematics (your calibrated one); default: the built-in official geometry."""
    camera: CameraPoseConfig = field(default_factory=CameraPoseConfig)
    camera_motion: CameraMotionConfig = field(default_factory=CameraMotionConfig)
    """Filtering of the per-frame camera poses of ``camera.mode: marker``."""
    detector: MediaPipeDetectorConfig = field(default_factory=lambda: MediaPipeDetectorConfig(num_hands=1))
    """One hand: MediaPipe then only tracks (≈ 15 ms/frame instead of ≈ 40 with a palm search every frame).
    Set ``num_hands: 2`` when both hands are in view and ``selection.follow`` must pick one by label."""
    selection: HandSelectionConfig = field(default_factory=HandSelectionConfig)
    observe: ObserveConfig = field(default_factory=ObserveConfig)
    """How pass 1 uses the CPU cores (parallel detectors, prefetch)."""
    deproject: DeprojectConfig = field(default_factory=DeprojectConfig)
    lift: LiftConfig = field(default_factory=LiftConfig)
    """``fit``: the detector's metric hand placed by depth (occluded landmarks flagged and completed);
    ``depth``: the paper's per-landmark deprojection."""
    landmark_smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    gaps: GapPolicyConfig = field(default_factory=GapPolicyConfig)
    hand_pose: HandPoseConfig = field(default_factory=HandPoseConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    joint_smoothing: JointSmoothingConfig = field(default_factory=JointSmoothingConfig)
    output: OutputConfig = field(default_factory=OutputConfig)

    def __post_init__(self) -> None:
        _reject_nan(self, "")
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise ValueError(f"fps must be a positive rate or null (the colour stream's), got {self.fps}")
        try:
            camera_to_base(self.camera)  # a bad pose fails now, not after pass 1
        except (ValueError, OSError) as err:
            raise ValueError(f"camera: {err}") from None

    def check_rate(self, fps: float) -> None:
        """Fail (before any work) if a setting cannot work at output rate ``fps``: a zero-lag
        smoothing cutoff you set must lie below the Nyquist frequency ``fps / 2``. A default cutoff
        the rate cannot carry is lowered instead, with a note (``filters.usable_cutoff_hz``)."""
        for key, smoothing in (("landmark_smoothing", self.landmark_smoothing),
                               ("joint_smoothing", self.joint_smoothing),
                               ("camera_motion.smoothing", self.camera_motion.smoothing)):
            default = type(smoothing)().cutoff_hz
            if smoothing.method == "zero_lag" and smoothing.cutoff_hz != default:
                try:
                    butterworth2(smoothing.cutoff_hz, fps)
                except ValueError as err:
                    raise ValueError(
                        f"{key}.cutoff_hz at {fps:g} fps: {err}; lower it or raise --fps"
                    ) from None


def _reject_nan(config: Any, prefix: str) -> None:
    """No setting of ``config`` (a dataclass, searched through nested ones and tuples) is NaN."""
    for item in dataclasses.fields(config):
        value, key = getattr(config, item.name), f"{prefix}{item.name}"
        if dataclasses.is_dataclass(value):
            _reject_nan(value, f"{key}.")
            continue
        values = value if isinstance(value, (tuple, list)) else (value,)
        flat = [v for row in values for v in (row if isinstance(row, (tuple, list)) else (row,))]
        if any(isinstance(v, float) and math.isnan(v) for v in flat):
            raise ValueError(f"{key} is NaN ({value}): give a number")


def load_config(path: str | Path | None) -> ConvertConfig:
    """Defaults, overridden by the YAML file at ``path`` when given. Every error names the file,
    the key and what is wrong (a YAML error its line and column)."""
    if path is None:
        return ConvertConfig()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(err, "problem", None) or err
        raise ValueError(f"{path}: not valid YAML{where}: {problem}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: cannot be read ({err})") from None
    if data is None:
        logger.warning("%s holds no settings: using the defaults", path)
        return ConvertConfig()
    if not isinstance(data, dict):
        raise ValueError(
            f"{path}: a configuration is a mapping of sections to settings (e.g. 'ik: {{z_min_m: 0.03}}'), "
            f"this file holds a {type(data).__name__}"
        )
    camera = data.get("camera")
    if isinstance(camera, dict) and camera.get("preset") is not None and (
        camera.get("matrix") is not None or camera.get("position_m") is not None
        or camera.get("look_at_m") is not None
    ):
        raise ValueError(
            f"{path}: camera gives both a preset ({camera['preset']!r}) and a pose (matrix or "
            "position_m + look_at_m): keep one (set 'preset: null' to use the pose)"
        )
    try:
        return draccus.decode(ConvertConfig, data)
    except draccus.utils.ParsingError as err:
        if isinstance(err.__cause__, ValueError):  # a field's own check: its message says what to do
            raise ValueError(f"{path}: {err.__cause__}") from None
        raise ValueError(f"{path}: {err}") from None
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def load_config_text(text: str) -> ConvertConfig:
    """A configuration saved by :func:`dump_config` (e.g. a distributed run's manifest)."""
    return draccus.load(ConvertConfig, io.StringIO(text))


def dump_config(config: ConvertConfig) -> str:
    """The configuration as YAML (saved with every dataset for provenance)."""
    return draccus.dump(config)
