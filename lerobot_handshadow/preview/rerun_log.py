"""The preview scene as a rerun recording (``.rrd``) for interactive 3-D inspection (optional ``rerun-sdk``).

Entities, all in the robot base frame ``world`` (x forward, z up, metres): ``world/camera`` (pose
and pinhole frustum, with the colour and depth images), ``world/hand`` (21 landmarks and their
bones), ``world/target`` (requested gripper pose), ``world/robot`` (the arm's joint chain and its
tool frame ``world/robot/tool``). Timelines: ``frame`` (index) and ``time`` (seconds).
Open the file with ``rerun preview.rrd``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lerobot_handshadow.camera.model import CameraModel
from lerobot_handshadow.preview.panels import HAND_BONES

try:
    import rerun as rr
except ImportError:  # optional dependency (the [viz] extra)
    rr = None


class RerunLogger:
    """Writes one preview to ``rrd_path``."""

    def __init__(
        self, rrd_path: Path, camera: CameraModel | None, axis_length_m: float = 0.05, jpeg_quality: int = 85
    ) -> None:
        if rr is None:
            raise ImportError("--rerun needs rerun-sdk: pip install 'lerobot_teleoperator_handshadow[viz]'")
        self.jpeg_quality = jpeg_quality
        """Colour images are stored JPEG-compressed at this quality."""
        self._rec = rr.RecordingStream("lerobot_handshadow_preview")
        self._rec.save(str(rrd_path))
        self._rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for entity in ("world/target", "world/robot/tool"):
            self._rec.log(entity, rr.TransformAxes3D(axis_length_m), static=True)
        self._has_camera = camera is not None
        if camera is not None:
            intr = camera.intrinsics
            self._rec.log(
                "world/camera",
                rr.Transform3D(translation=camera.T_base_cam.t_m, mat3x3=camera.T_base_cam.R),
                rr.Pinhole(image_from_camera=intr.K, resolution=[intr.width, intr.height],
                           camera_xyz=rr.ViewCoordinates.RDF),
                static=True,
            )

    def log_frame(
        self, index: int, t_s: float, color_rgb: np.ndarray, depth_m: np.ndarray | None,
        p_base_m: np.ndarray | None, target_pose_base: np.ndarray | None, chain_base_m: np.ndarray,
        tool_T_base: np.ndarray,
    ) -> None:
        """One timeline frame; ``chain_base_m`` (K, 3) are the arm's link origins, base to tool."""
        rec = self._rec
        rec.set_time("frame", sequence=index)
        rec.set_time("time", duration=t_s)
        if self._has_camera:
            rec.log("world/camera/image", rr.Image(color_rgb).compress(jpeg_quality=self.jpeg_quality))
            if depth_m is not None:  # millimetres as uint16: half the size of float32 metres
                depth_mm = np.round(np.clip(depth_m, 0.0, 65.535) * 1000.0).astype(np.uint16)
                rec.log("world/camera/depth", rr.DepthImage(depth_mm, meter=1000.0))
        if p_base_m is not None and np.isfinite(p_base_m).any():
            rec.log("world/hand/landmarks", rr.Points3D(p_base_m[np.all(np.isfinite(p_base_m), axis=1)],
                                                        radii=0.004, colors=[255, 60, 60]))
            bones = p_base_m[HAND_BONES]
            rec.log("world/hand/bones", rr.LineStrips3D(bones[np.all(np.isfinite(bones), axis=(1, 2))],
                                                        colors=[230, 230, 230]))
        else:
            rec.log("world/hand", rr.Clear(recursive=True))
        if target_pose_base is not None and np.all(np.isfinite(target_pose_base)):
            rec.log("world/target", _pose(target_pose_base))
        rec.log("world/robot/chain", rr.LineStrips3D([chain_base_m], colors=[255, 140, 25], radii=0.008))
        rec.log("world/robot/tool", _pose(tool_T_base))

    def close(self) -> None:
        """Flush and close the file."""
        self._rec.flush()
        self._rec.disconnect()


def _pose(T: np.ndarray) -> rr.Transform3D:
    """A (4, 4) pose as a rerun transform."""
    return rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3])
