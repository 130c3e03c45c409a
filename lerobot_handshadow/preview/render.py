"""Play a preview source through the simulated SO-101 and write the three-panel MP4.

Timing: each frame sets the joint position targets and advances the 240 Hz physics by exactly
``1 / fps`` s (8 steps at 30 fps), so the simulated arm moves at the recording's real time (the
paper's preview stepped once per frame and ran ≈ 1/8 real time). The per-joint tracking error is
the measured joint angle minus the commanded one after that ``1 / fps``, in degrees.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from lerobot_handshadow.preview.panels import (
    PanelConfig,
    compose,
    depth_panel,
    draw_axes,
    draw_hand_panel,
    robot_panel,
)
from lerobot_handshadow.preview.rerun_log import RerunLogger
from lerobot_handshadow.preview.sources import PreviewSource
from lerobot_handshadow.robot.sim_config import SimCameraConfig, SimPhysicsConfig, SimSceneConfig
from lerobot_handshadow.robot.sim_scene import SimScene
from lerobot_handshadow.robot.so101 import MOTORS, JointLimits

logger = logging.getLogger(__name__)

TARGET_RGBA = (0.9, 0.05, 0.05, 1.0)
ACHIEVED_RGBA = (0.05, 0.75, 0.1, 1.0)
BOARD_AXIS_M = 0.1
"""Length of the marker board's drawn axes (m)."""


@dataclass
class PreviewConfig:
    """Everything the preview renders with."""

    urdf_path: str | None = None
    """SO-101 URDF: the official one with meshes, or ``None`` for the built-in simple model."""
    physics: SimPhysicsConfig = field(default_factory=SimPhysicsConfig)
    panels: PanelConfig = field(default_factory=PanelConfig)
    robot_camera: SimCameraConfig = field(default_factory=lambda: SimCameraConfig(width=480, height=360))
    """Virtual camera of the robot panel (rendered at this size, then scaled to the panel height)."""
    fourcc: str = "mp4v"
    """OpenCV ``VideoWriter`` codec of the MP4."""
    marker_radius_m: float = 0.012


@dataclass
class PreviewReport:
    """What was written and how well the simulated arm followed."""

    out_path: Path
    n_frames: int
    fps: float
    frame_size_wh: tuple[int, int]
    tracking_rms_deg: np.ndarray
    """(6,) RMS of measured − commanded joint angle, ``MOTORS`` order (gripper as a joint angle)."""
    tracking_max_deg: np.ndarray
    """(6,) largest absolute error."""

    def summary(self) -> str:
        """Human-readable per-joint tracking table."""
        rows = [f"{name:14s} rms {r:6.3f} deg   max {m:6.3f} deg"
                for name, r, m in zip(MOTORS, self.tracking_rms_deg, self.tracking_max_deg, strict=True)]
        head = f"{self.out_path}: {self.n_frames} frames at {self.fps:g} fps, {self.frame_size_wh[0]}×" \
               f"{self.frame_size_wh[1]} px; sim tracking error after 1/fps:"
        return "\n".join([head, *rows])


class _SimArm:
    """The simulated arm following the commanded joints, with its markers and tracking errors."""

    def __init__(self, config: PreviewConfig, n_frames: int) -> None:
        self.scene = SimScene(SimSceneConfig(urdf_path=config.urdf_path, physics=config.physics))
        self.config = config
        self.commanded: np.ndarray | None = None
        """(6,) last finite command (rad), arm then gripper."""
        self.errors_rad = np.full((n_frames, len(MOTORS)), np.nan)

    def follow(self, row: int, q_rad: np.ndarray, gripper_rad: float, dt_s: float) -> None:
        """Command (NaN = hold the previous command), simulate ``dt_s``, record the tracking error."""
        command = np.append(q_rad, gripper_rad)
        if np.all(np.isfinite(command)):
            if self.commanded is None:
                self.scene.reset(command[:5], command[5])  # start where the trajectory starts
            self.commanded = command
            self.scene.set_targets(command[:5], command[5])
        self.scene.step(dt_s)
        if self.commanded is not None:
            q_meas, gripper_meas = self.scene.joint_positions()
            self.errors_rad[row] = np.append(q_meas, gripper_meas) - self.commanded

    def gripper_open(self) -> float | None:
        """Commanded gripper opening in 0–1, ``None`` before the first command."""
        if self.commanded is None:
            return None
        limits = JointLimits()
        return float((self.commanded[5] - limits.gripper_lower_rad)
                     / (limits.gripper_upper_rad - limits.gripper_lower_rad))

    def render(self, row: int, target_pose_base: np.ndarray | None) -> np.ndarray:
        """The robot panel: the arm, the target (red) and achieved (green) gripper points."""
        radius = self.config.marker_radius_m
        p_target_m = None if target_pose_base is None else target_pose_base[:3, 3]
        self.scene.set_marker("target", p_target_m, TARGET_RGBA, radius)
        self.scene.set_marker("achieved", self.scene.tool_pose()[:3, 3], ACHIEVED_RGBA, radius)
        error = self.errors_rad[row]
        error_deg = float(np.rad2deg(np.abs(error).max())) if np.all(np.isfinite(error)) else None
        return robot_panel(self.scene.render(self.config.robot_camera), error_deg)

    def tracking_deg(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint RMS and max |error| (deg) over the frames that had a command."""
        tracked = self.errors_rad[np.all(np.isfinite(self.errors_rad), axis=1)]
        if not len(tracked):
            return np.full(len(MOTORS), np.nan), np.full(len(MOTORS), np.nan)
        return np.rad2deg(np.sqrt(np.mean(tracked**2, axis=0))), np.rad2deg(np.abs(tracked).max(axis=0))


def render_preview(
    source: PreviewSource, out_path: Path, config: PreviewConfig | None = None,
    rerun_path: Path | None = None, still_path: Path | None = None, progress: bool = True,
) -> PreviewReport:
    """Render every frame of ``source`` into ``out_path`` (MP4), optionally also a rerun ``.rrd`` and a
    PNG ``still_path`` of the middle frame."""
    config = config or PreviewConfig()
    if source.n_frames == 0:
        raise ValueError(f"{source.name}: nothing to preview (0 frames)")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    arm = _SimArm(config, source.n_frames)
    rerun = RerunLogger(rerun_path, source.camera, config.panels.axis_length_m) if rerun_path else None
    writer: cv2.VideoWriter | None = None
    size_wh = (0, 0)
    n_written = 0
    try:
        for row, frame in enumerate(tqdm(source, total=source.n_frames, desc=f"preview {source.name}",
                                         unit="frame", disable=not progress)):
            arm.follow(row, frame.q_rad, frame.gripper_rad, 1.0 / source.fps)
            target = frame.target_pose_base
            camera = frame.camera(source.camera)
            hand = draw_hand_panel(
                frame.color_rgb, frame.uv_px, target, camera, arm.gripper_open(), config.panels
            )
            depth = depth_panel(frame.depth_m, frame.color_rgb.shape[:2], config.panels)
            if source.board_pose_base is not None and camera is not None:  # the marker board's axes
                for panel in (hand, depth):
                    draw_axes(
                        panel, source.board_pose_base, camera, BOARD_AXIS_M, config.panels.line_thickness_px
                    )
            canvas = compose([hand, depth, arm.render(row, target)], config.panels.height_px)
            if writer is None:
                size_wh = (canvas.shape[1], canvas.shape[0])
                fourcc = cv2.VideoWriter_fourcc(*config.fourcc)
                writer = cv2.VideoWriter(str(out_path), fourcc, source.fps, size_wh)
                if not writer.isOpened():
                    raise OSError(f"cannot write {out_path} with OpenCV codec {config.fourcc!r}")
            bgr = np.ascontiguousarray(canvas[..., ::-1])
            writer.write(bgr)
            if still_path is not None and row == source.n_frames // 2:
                cv2.imwrite(str(still_path), bgr)
            n_written += 1
            if rerun is not None:
                rerun.log_frame(row, frame.t_s, frame.color_rgb, frame.depth_m, frame.p_base_m, target,
                                arm.scene.chain_points_m(), arm.scene.tool_pose())
    finally:
        if writer is not None:
            writer.release()
        if rerun is not None:
            rerun.close()
        arm.scene.close()
        source.close()
    rms, worst = arm.tracking_deg()
    report = PreviewReport(out_path, n_written, source.fps, size_wh, rms, worst)
    logger.info("%s", report.summary())
    return report
