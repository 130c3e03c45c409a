"""The colour camera as one object: intrinsics plus its pose in the robot base frame, and its file.

Frames and units: ``p_cam_m`` colour-camera optical frame (x right, y down, z forward, m);
``p_base_m`` robot base frame (m); ``uv_px`` colour-image pixels. Saved beside every converted
dataset (``meta/handshadow/camera.json``) so previews can project into the recording's image.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lerobot_handshadow.camera.lens import project_points
from lerobot_handshadow.types import Intrinsics, RigidTransform


@dataclass(frozen=True)
class CameraModel:
    """The colour camera: intrinsics and pose in the robot base frame."""

    intrinsics: Intrinsics
    T_base_cam: RigidTransform
    """``p_base_m = R @ p_cam_m + t_m``."""

    def project(self, p_base_m: np.ndarray) -> np.ndarray:
        """Base-frame points (N, 3) → pixels (N, 2); NaN for points behind the camera."""
        p_cam_m = self.T_base_cam.inverse().apply(np.asarray(p_base_m, dtype=np.float64).reshape(-1, 3))
        with np.errstate(divide="ignore", invalid="ignore"):
            uv_px = project_points(self.intrinsics, p_cam_m)
        uv_px[p_cam_m[:, 2] <= 1e-6] = np.nan
        return uv_px


def save_camera_model(path: Path, camera: CameraModel) -> None:
    """Write ``camera`` as JSON (intrinsics fields and the 4×4 ``T_base_cam``) for later previews."""
    payload = {"intrinsics": asdict(camera.intrinsics), "T_base_cam": camera.T_base_cam.matrix.tolist()}
    path.write_text(json.dumps(payload, indent=2))


def load_camera_model(path: Path) -> CameraModel:
    """Read a ``save_camera_model`` file."""
    payload = json.loads(path.read_text())
    intrinsics = payload["intrinsics"]
    T = np.asarray(payload["T_base_cam"], dtype=np.float64)
    if T.shape != (4, 4):
        raise ValueError(f"{path}: T_base_cam must be 4×4, got shape {T.shape}")
    intrinsics = Intrinsics(**{**intrinsics, "coeffs": tuple(intrinsics["coeffs"])})
    return CameraModel(intrinsics, RigidTransform(T[:3, :3], T[:3, 3]))
