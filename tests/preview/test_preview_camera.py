"""A moving camera in the preview: each frame's overlays are projected with that frame's pose."""

from __future__ import annotations

import numpy as np

from lerobot_handshadow.camera.model import CameraModel
from lerobot_handshadow.preview.sources import PreviewFrame
from lerobot_handshadow.types import Intrinsics, RigidTransform


def _frame(T_base_cam: np.ndarray | None) -> PreviewFrame:
    return PreviewFrame(0, 0.0, np.zeros((4, 4, 3), np.uint8), None, np.zeros(5), 0.5, T_base_cam=T_base_cam)


def test_frame_camera_uses_the_frames_own_pose() -> None:
    """A point 0.5 m ahead of the frame's camera projects to the image centre with the frame's pose,
    not with the source's fixed one; without a (finite) frame pose the source's camera is used."""
    intr = Intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    default = CameraModel(intr, RigidTransform.identity())
    moved = np.eye(4)
    moved[:3, 3] = (0.1, -0.05, 0.02)
    camera = _frame(moved).camera(default)
    np.testing.assert_allclose(camera.project(np.array([[0.1, -0.05, 0.52]]))[0], (319.5, 239.5))
    assert _frame(None).camera(default) is default
    assert _frame(np.full((4, 4), np.nan)).camera(default) is default
    assert _frame(moved).camera(None) is None


def test_board_axes_are_drawn_with_the_frames_camera() -> None:
    """The board lying 0.5 m ahead of the frame's camera: its axes land at the image centre."""
    from lerobot_handshadow.preview.panels import draw_axes

    intr = Intrinsics(64, 48, 60.0, 60.0, 31.5, 23.5)
    camera = CameraModel(intr, RigidTransform.identity())
    board = np.eye(4)
    board[:3, 3] = (0.0, 0.0, 0.5)
    image = np.zeros((48, 64, 3), np.uint8)
    draw_axes(image, board, camera, 0.05, 1)
    assert image[23:25, 31:33].any() and image[:, :20].sum() == 0  # from the centre, x axis to the right
    untouched = np.zeros_like(image)
    draw_axes(untouched, np.full((4, 4), np.nan), camera, 0.05, 1)
    assert not untouched.any()
