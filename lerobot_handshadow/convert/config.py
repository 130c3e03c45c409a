"""The converter's whole configuration: one dataclass per stage, loadable from ``configs/*.yaml``.

Every field has a documented default; a YAML file (``--config``) overrides any subset, e.g.::

    camera: {preset: paper_stand}
    ik: {z_min_m: 0.03}
    joint_smoothing: {method: ema, ema_alpha: 0.5}
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import draccus

from lerobot_handshadow.convert.deproject import DeprojectConfig
from lerobot_handshadow.convert.extrinsics import CameraPoseConfig
from lerobot_handshadow.convert.filters import SmoothingConfig
from lerobot_handshadow.convert.gaps import GapBridgingConfig
from lerobot_handshadow.convert.gripper import GripperConfig
from lerobot_handshadow.convert.hand_pose import HandPoseConfig
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeDetectorConfig
from lerobot_handshadow.convert.hands.tracking import HandSelectionConfig
from lerobot_handshadow.convert.joint_smoothing import JointSmoothingConfig
from lerobot_handshadow.convert.observe import ObserveConfig
from lerobot_handshadow.robot.ik import IKConfig
from lerobot_handshadow.robot.sim_config import SimCameraConfig
from lerobot_handshadow.robot.so101 import ActionUnits


@dataclass
class GapPolicyConfig:
    """What happens to frames without a valid gripper target."""

    bridging: GapBridgingConfig = field(default_factory=GapBridgingConfig)
    """Interior gaps up to ``max_gap_s`` are interpolated in 3-D (camera frame) and marked bridged."""
    trim_ends: bool = True
    """Drop the frames before the first and after the last frame with an accepted hand (frames in
    between without a gripper target hold the nearest action)."""
    # Longer interior gaps always hold the last action (the arm waits; nothing is invented).


VIDEO_CODECS = ("h264", "hevc", "libsvtav1")
"""Software video encoders the converter configures as LeRobot does (``video_encoder.rgb_codec``)."""


@dataclass
class OutputConfig:
    """What the LeRobotDataset contains besides ``action`` / ``observation.state``."""

    camera_key: str = "egocentric"
    """Colour frames are stored as ``observation.images.<camera_key>``."""
    depth_video: bool = False
    """Also store the aligned depth as ``observation.images.<camera_key>_depth`` (LeRobot depth video)."""
    units: Literal["degrees", "range_m100_100"] = ActionUnits.DEGREES.value
    """Follower units: LeRobot's default ``degrees``, or the paper's ``range_m100_100`` mode."""
    sim_view: bool = False
    """Also store a rendered view of the simulated SO-101 following the actions as
    ``observation.images.sim`` (PyBullet, ≈ 0.1 s/frame)."""
    sim_camera: SimCameraConfig = field(default_factory=SimCameraConfig)
    """Size and viewpoint of the simulated view."""
    vcodec: str = "h264"
    """Video codec: ``h264`` (default), ``libsvtav1`` (lerobot-record's AV1) or ``hevc``, the software
    encoders LeRobot configures. The converter encodes on one core while MediaPipe detects on the
    other. On this project's benchmark x264 ``ultrafast`` at crf 26 costs 2.8 ms/frame for the PSNR
    of LeRobot's AV1 (39.4 vs 40.1 dB) at 1.5× its bitrate; SVT-AV1 on one thread costs 15.5 ms/frame,
    as much as detection itself (README, Performance)."""
    crf: int | None = 26
    """Codec quality (lower = better, bigger files); ``None``: LeRobot's default (30)."""
    preset: str | None = "ultrafast"
    """Codec speed preset, e.g. ``"veryfast"`` (h264: 0.66× the bitrate, 1.6× the CPU) or ``"12"``
    (libsvtav1, 0–13); ``None``: LeRobot's default (12 for libsvtav1, the codec's own otherwise)."""
    gop: int = 2
    """Frames between keyframes (LeRobot's default: training decodes random frames)."""
    pix_fmt: str = "yuv420p"
    """Pixel format of the colour videos (LeRobot's default)."""
    encoder_threads: int | None = 1
    """Threads of the video encoder; ``None`` lets the codec use all cores (and starve detection)."""
    writer_niceness: int = 10
    """Scheduling niceness (0–19) of the writer process's video decoding and encoding: MediaPipe's
    detection sets the pace, and the encoder, which is faster, takes the CPU time detection leaves."""
    encoder_queue_frames: int = 60
    """Frames each video encoder may buffer; the writer waits while the queue is full (no frame is
    ever dropped)."""
    stats_every_frames: int = 3
    """The videos' image statistics (``stats.json``: per-channel mean, std, quantiles, for
    normalisation) count every k-th frame, 10 per second at 30 fps: as many frames as LeRobot's
    offline ``compute_episode_stats`` samples for a 10 s episode, more for longer ones, at a third of
    the cost of every frame (README, Performance). ``1``: every frame, as LeRobot's streaming
    encoder."""

    def __post_init__(self) -> None:
        if self.vcodec not in VIDEO_CODECS:
            raise ValueError(
                f"output.vcodec {self.vcodec!r} is not supported: use one of {', '.join(VIDEO_CODECS)}"
            )
        if self.stats_every_frames < 1:
            raise ValueError(f"output.stats_every_frames must be >= 1, got {self.stats_every_frames}")
        if self.vcodec == "libsvtav1" and self.preset is not None and not self.preset.isdigit():
            raise ValueError(
                f"output.preset {self.preset!r} is not a libsvtav1 preset: use 0-13 "
                "(or null for LeRobot's 12)"
            )

    def encoder_options(self) -> dict[str, str | int]:
        """Keyword arguments of LeRobot's ``RGBEncoderConfig`` for these fields."""
        options: dict[str, str | int] = {"vcodec": self.vcodec, "g": self.gop, "pix_fmt": self.pix_fmt}
        if self.crf is not None:
            options["crf"] = self.crf
        if self.preset is not None:
            options["preset"] = int(self.preset) if self.preset.isdigit() else self.preset
        return options


@dataclass
class ConvertConfig:
    """All stages of ``bag → landmarks → 3-D → base frame → target → IK → gripper → smoothing → dataset``."""

    fps: float | None = None
    """Output frame rate; default: the colour stream's rate."""
    task: str = "Pick up the object and place it at the target location."
    urdf: str | None = None
    """SO-101 URDF for kinematics (your calibrated one); default: the built-in official geometry."""
    camera: CameraPoseConfig = field(default_factory=CameraPoseConfig)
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
