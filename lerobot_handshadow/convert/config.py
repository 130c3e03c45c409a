"""The converter's whole configuration: one dataclass per stage, loadable from ``configs/*.yaml``.

Every field has a documented default; a YAML file (``--config``) overrides any subset, e.g.::

    camera: {preset: paper_stand}
    ik: {z_min_m: 0.03}
    joint_smoothing: {method: ema, ema_alpha: 0.5}
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import draccus

from lerobot_handshadow.convert.camera_pose.extrinsics import CameraPoseConfig
from lerobot_handshadow.convert.dataset.output_config import OutputConfig
from lerobot_handshadow.convert.depth.deproject import DeprojectConfig
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig
from lerobot_handshadow.convert.hands.tracking import HandSelectionConfig
from lerobot_handshadow.convert.observe import ObserveConfig
from lerobot_handshadow.convert.retarget.camera_motion import CameraMotionConfig
from lerobot_handshadow.convert.retarget.filters import SmoothingConfig
from lerobot_handshadow.convert.retarget.gaps import GapBridgingConfig
from lerobot_handshadow.convert.retarget.gripper import GripperConfig
from lerobot_handshadow.convert.retarget.hand_pose import HandPoseConfig
from lerobot_handshadow.convert.retarget.joint_smoothing import JointSmoothingConfig
from lerobot_handshadow.robot.ik import IKConfig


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
    """All stages of ``bag → landmarks → 3-D → base frame → target → IK → gripper → smoothing → dataset``."""

    fps: float | None = None
    """Output frame rate; default: the colour stream's rate."""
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
    landmark_smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    gaps: GapPolicyConfig = field(default_factory=GapPolicyConfig)
    hand_pose: HandPoseConfig = field(default_factory=HandPoseConfig)
    ik: IKConfig = field(default_factory=IKConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    joint_smoothing: JointSmoothingConfig = field(default_factory=JointSmoothingConfig)
    output: OutputConfig = field(default_factory=OutputConfig)


def load_config(path: str | Path | None) -> ConvertConfig:
    """Defaults, overridden by the YAML file at ``path`` when given."""
    if path is None:
        return ConvertConfig()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} does not exist")
    with path.open() as stream:
        try:
            return draccus.load(ConvertConfig, stream)
        except draccus.utils.ParsingError as err:
            if isinstance(err.__cause__, ValueError):  # a field's own check: its message says what to do
                raise ValueError(f"{path}: {err.__cause__}") from None
            raise


def dump_config(config: ConvertConfig) -> str:
    """The configuration as YAML (saved with every dataset for provenance)."""
    return draccus.dump(config)
