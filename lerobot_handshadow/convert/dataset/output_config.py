"""What the written LeRobotDataset holds besides ``action`` / ``observation.state``; video encoding."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from lerobot_handshadow.robot.sim_config import SimCameraConfig
from lerobot_handshadow.robot.so101 import ActionUnits

VIDEO_CODECS = ("h264", "hevc", "libsvtav1")
"""Software video encoders the converter configures as LeRobot does (``video_encoder.rgb_codec``)."""


@dataclass
class OutputConfig:
    """What the LeRobotDataset contains besides ``action`` / ``observation.state``."""

    camera_key: str = "egocentric"
    """Colour frames are stored as ``observation.images.<camera_key>``. To merge with datasets that
    ``lerobot-record`` wrote, use the follower's camera name (e.g. ``front``): LeRobot merges only
    datasets with the same features (names, shapes), fps and ``robot_type``."""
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
        if not self.camera_key or not all(c.isalnum() or c in "_-" for c in self.camera_key):
            raise ValueError(
                f"output.camera_key {self.camera_key!r} is not a camera name: use letters, digits, '_' "
                "or '-' (e.g. front, like lerobot-record's --robot.cameras keys)"
            )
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
