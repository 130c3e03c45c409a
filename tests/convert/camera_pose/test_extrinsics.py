"""Camera → base extrinsics: the paper preset, look-at construction, matrices and errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.convert.camera_pose.extrinsics import (
    CAMERA_PRESET_DIR,
    CameraPoseConfig,
    camera_to_base,
    look_at_transform,
)


def _paper_pose_in_official_base() -> tuple[np.ndarray, np.ndarray]:
    """REFERENCE §1 step 3 (dual-arm frame) re-expressed in the right arm's base (§4)."""
    theta = np.radians(50.0)
    R_dual_cam = np.array([
        [-1.0, 0.0, 0.0],
        [0.0, np.sin(theta), -np.cos(theta)],
        [0.0, -np.cos(theta), -np.sin(theta)],
    ])
    t_dual_cam = np.array([0.04, -0.049, 0.48])
    b_dual_arm = np.array([-0.11603, -0.0146, 0.0048])
    yaw = np.radians(-90.0)
    c, s = np.cos(yaw), np.sin(yaw)
    R_dual_arm = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return R_dual_arm.T @ R_dual_cam, R_dual_arm.T @ (t_dual_cam - b_dual_arm)


def test_paper_stand_preset_reproduces_paper_extrinsics() -> None:
    R_expected, t_expected = _paper_pose_in_official_base()
    T = camera_to_base(CameraPoseConfig(preset="paper_stand"))
    np.testing.assert_allclose(T.R, R_expected, atol=1e-9)
    np.testing.assert_allclose(T.t_m, t_expected, atol=1e-9)
    theta = np.radians(50.0)
    np.testing.assert_allclose(T.R[:, 2], [np.cos(theta), 0.0, -np.sin(theta)], atol=1e-9)  # optical axis
    np.testing.assert_allclose(T.R[:, 0], [0.0, -1.0, 0.0], atol=1e-9)  # image right = robot right
    np.testing.assert_allclose(T.R[:, 1], np.cross(T.R[:, 2], T.R[:, 0]), atol=1e-9)
    np.testing.assert_allclose(T.t_m, [0.034, 0.156, 0.475], atol=1e-3)


def test_default_config_is_paper_stand() -> None:
    paper = camera_to_base(CameraPoseConfig("paper_stand"))
    np.testing.assert_allclose(camera_to_base().matrix, paper.matrix)


def test_paper_stand_sees_the_workspace_in_front_of_the_robot() -> None:
    cam_to_base = camera_to_base()
    p_cam_m = np.array([0.0, 0.0, 0.45])  # on the optical axis, 45 cm away
    p_base_m = cam_to_base.apply(p_cam_m)
    assert p_base_m[0] > 0.2 and 0.0 < p_base_m[2] < 0.3
    np.testing.assert_allclose(cam_to_base.inverse().apply(p_base_m), p_cam_m, atol=1e-12)


def test_look_at_gives_orthonormal_right_handed_frame() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        position, look_at = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        up = rng.normal(size=3)
        z = (look_at - position) / np.linalg.norm(look_at - position)
        if np.linalg.norm(np.cross(z, up)) < 0.1 * np.linalg.norm(up):
            continue
        T = look_at_transform(position, look_at, up)
        np.testing.assert_allclose(T.R.T @ T.R, np.eye(3), atol=1e-12)
        assert np.linalg.det(T.R) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(T.R[:, 2], z, atol=1e-12)
        assert T.R[:, 1] @ up < 0.0  # image y is down, so "up" points against it
        assert abs(T.R[:, 0] @ up) < 1e-12
        np.testing.assert_allclose(T.t_m, position)
        look_at_cam = T.inverse().apply(look_at)
        np.testing.assert_allclose(look_at_cam[:2], 0.0, atol=1e-12)
        assert look_at_cam[2] > 0.0


def test_example_lookat_preset_and_config_forms_agree(tmp_path: Path) -> None:
    example = camera_to_base(CameraPoseConfig(preset="example_lookat"))
    direct = camera_to_base(CameraPoseConfig(position_m=(-0.30, 0.0, 0.50), look_at_m=(0.25, 0.0, 0.0)))
    np.testing.assert_allclose(example.matrix, direct.matrix, atol=1e-12)
    as_matrix = camera_to_base(CameraPoseConfig(matrix=tuple(map(tuple, direct.matrix.tolist()))))
    np.testing.assert_allclose(as_matrix.matrix, direct.matrix, atol=1e-12)
    own = tmp_path / "my_cam.yaml"
    own.write_text("position_m: [-0.30, 0.0, 0.50]\nlook_at_m: [0.25, 0.0, 0.0]\n")
    np.testing.assert_allclose(camera_to_base(CameraPoseConfig(preset=str(own))).matrix, direct.matrix)
    assert {p.stem for p in CAMERA_PRESET_DIR.glob("*.yaml")} >= {"paper_stand", "example_lookat"}


def test_bad_camera_poses_are_reported(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="parallel to the optical axis"):
        look_at_transform(np.zeros(3), np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="must differ"):
        look_at_transform(np.ones(3), np.ones(3), np.array([0.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="must be a rotation"):
        camera_to_base(CameraPoseConfig(matrix=((1, 0, 0, 0), (0, 2, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))))
    with pytest.raises(ValueError, match="4×4"):
        camera_to_base(CameraPoseConfig(matrix=((1, 0, 0), (0, 1, 0), (0, 0, 1))))
    with pytest.raises(ValueError, match="not both"):
        eye = tuple(map(tuple, np.eye(4)))
        camera_to_base(CameraPoseConfig(matrix=eye, position_m=(0, 0, 0), look_at_m=(1, 0, 0)))
    with pytest.raises(ValueError, match="together"):
        camera_to_base(CameraPoseConfig(position_m=(0.0, 0.0, 0.5)))
    with pytest.raises(FileNotFoundError, match="paper_stand"):
        camera_to_base(CameraPoseConfig(preset="no_such_camera"))
    typo = tmp_path / "typo.yaml"
    typo.write_text("positon_m: [0, 0, 0.5]\nlook_at_m: [1, 0, 0]\n")
    with pytest.raises(ValueError, match="unknown keys"):
        camera_to_base(CameraPoseConfig(preset=str(typo)))
