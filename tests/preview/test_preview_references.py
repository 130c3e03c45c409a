"""Preview outputs against references outside the preview code: OpenCV's ``projectPoints`` for the
overlay geometry, rerun-sdk's own ``.rrd`` reader for the rerun file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from lerobot_handshadow.camera.model import CameraModel
from lerobot_handshadow.convert.camera_pose.extrinsics import look_at_transform
from lerobot_handshadow.preview.panels import PanelConfig, draw_hand_panel
from lerobot_handshadow.robot.sim_scene import SimScene
from lerobot_handshadow.types import Intrinsics

H, W = 96, 128
DISTORTED = Intrinsics(W, H, 110.0, 112.0, 63.2, 48.7, "brown_conrady", (-0.12, 0.05, 1.5e-3, -8e-4, -0.01))
T_BASE_CAM = look_at_transform(
    np.array([0.30, -0.45, 0.40]), np.array([0.25, 0.0, 0.15]), np.array([0, 0, 1.0])
)


def cv2_project(camera: CameraModel, p_base_m: np.ndarray) -> np.ndarray:
    """Pixels of base-frame points by ``cv2.projectPoints`` (OpenCV's 5-coefficient model, which the
    RealSense ``brown_conrady`` model is)."""
    T_cam_base = np.linalg.inv(camera.T_base_cam.matrix)
    rvec, _ = cv2.Rodrigues(T_cam_base[:3, :3])
    intr = camera.intrinsics
    K = np.array([[intr.fx, 0, intr.cx], [0, intr.fy, intr.cy], [0, 0, 1.0]])
    uv, _ = cv2.projectPoints(
        np.asarray(p_base_m, np.float64), rvec, T_cam_base[:3, 3], K, np.array(intr.coeffs)
    )
    return uv[:, 0]


def _target() -> np.ndarray:
    with SimScene() as scene:
        scene.reset(np.array([0.2, -0.3, 0.5, 0.3, -0.2]), 0.8)
        return scene.tool_pose()


def test_camera_model_projects_like_opencv() -> None:
    camera = CameraModel(DISTORTED, T_BASE_CAM)
    rng = np.random.default_rng(0)
    p = np.array([0.25, 0.0, 0.15]) + rng.uniform(-0.08, 0.08, (200, 3))
    np.testing.assert_allclose(camera.project(p), cv2_project(camera, p), atol=1e-6)


def test_target_axis_is_drawn_where_opencv_projects_it() -> None:
    """The requested gripper's x axis (red) passes through the pixel OpenCV gives for its midpoint."""
    camera = CameraModel(DISTORTED, T_BASE_CAM)
    target = _target()
    config = PanelConfig(height_px=H, landmark_radius_px=2, line_thickness_px=1)
    blank = np.zeros((H, W, 3), dtype=np.uint8)
    drawn = draw_hand_panel(blank, np.full((21, 2), np.nan), target, camera, 0.5, config).astype(int)
    mid = cv2_project(camera, (target[:3, 3] + 0.5 * 0.6 * config.axis_length_m * target[:3, 0])[None])[0]
    u, v = np.round(mid).astype(int)
    assert 0 <= u < W and 0 <= v < H
    patch = drawn[v - 1 : v + 2, u - 1 : u + 2]
    red = (patch[..., 0] > 150) & (patch[..., 1] < 120) & (patch[..., 2] < 120)
    assert red.any(), patch


def test_rerun_file_holds_what_was_logged(tmp_path: Path) -> None:
    """Read back with rerun-sdk's ``RrdReader``: the camera's pinhole and pose, per frame the finite
    landmarks, the target pose and the robot chain, on the ``frame`` timeline."""
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    from lerobot_handshadow.preview.rerun_log import RerunLogger

    camera = CameraModel(DISTORTED, T_BASE_CAM)
    rrd = tmp_path / "scene.rrd"
    logger = RerunLogger(rrd, camera)
    rng = np.random.default_rng(1)
    logged = []
    with SimScene() as scene:
        for k in range(3):
            p = np.array([0.25, 0.0, 0.15]) + rng.uniform(-0.05, 0.05, (21, 3))
            p[4] = np.nan  # a missing landmark is left out
            target = scene.tool_pose()
            target[:3, 3] += 0.01 * k
            chain = scene.chain_points_m()
            logger.log_frame(
                k,
                k / 30,
                np.zeros((H, W, 3), np.uint8),
                np.full((H, W), 0.6, np.float32),
                p,
                target,
                chain,
                scene.tool_pose(),
            )
            logged.append((p, target, chain))
    logger.close()

    columns: dict[tuple[str, str], list] = {}
    frames: dict[str, list] = {}
    for chunk in RrdReader(rrd).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            columns.setdefault((str(chunk.entity_path), name), []).extend(batch.column(name).to_pylist())
        if "frame" in batch.schema.names:
            frames.setdefault(str(chunk.entity_path), []).extend(batch.column("frame").to_pylist())
    (K,) = columns[("/world/camera", "Pinhole:image_from_camera")]
    np.testing.assert_allclose(np.reshape(K, (3, 3)).T, DISTORTED.K, atol=1e-4)  # rerun: column-major
    (t_cam,) = columns[("/world/camera", "Transform3D:translation")]
    np.testing.assert_allclose(np.ravel(t_cam), T_BASE_CAM.t_m, atol=1e-6)
    for entity in ("/world/hand/landmarks", "/world/target", "/world/robot/chain", "/world/camera/image"):
        assert sorted(frames[entity]) == [0, 1, 2], entity
    order = np.argsort(frames["/world/hand/landmarks"])
    positions = [columns[("/world/hand/landmarks", "Points3D:positions")][i] for i in order]
    translations = [
        columns[("/world/target", "Transform3D:translation")][i] for i in np.argsort(frames["/world/target"])
    ]
    for (p, target, _), got_p, got_t in zip(logged, positions, translations, strict=True):
        np.testing.assert_allclose(np.array(got_p), p[np.isfinite(p).all(axis=1)], atol=1e-6)
        np.testing.assert_allclose(np.ravel(got_t), target[:3, 3], atol=1e-6)
