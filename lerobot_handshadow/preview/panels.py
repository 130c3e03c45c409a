"""The paper's three preview panels, drawn with OpenCV on RGB uint8 images.

1. the colour frame with the 21 hand landmarks, the requested gripper frame (x red, y green,
   z blue, projected through the camera model) and the gripper state;
2. the depth image as a colour map;
3. the simulated SO-101 (rendered by ``SimScene``) with the target and achieved gripper points.

Frames and units: ``uv_px`` pixels of the colour image; ``target_pose_base`` a (4, 4) pose in the
robot base frame (m); ``CameraModel.T_base_cam`` maps colour-camera optical coordinates to base.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_handshadow.camera.model import CameraModel

HAND_BONES = np.array([
    (0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9), (9, 10), (10, 11), (11, 12),
    (9, 13), (13, 14), (14, 15), (15, 16), (13, 17), (17, 18), (18, 19), (19, 20), (0, 17),
])
"""MediaPipe's 21-landmark hand skeleton as (parent, child) landmark index pairs."""

@dataclass
class PanelConfig:
    """Look of the panels."""

    height_px: int = 360
    """Every panel is scaled to this height before they are placed side by side."""
    depth_range_m: tuple[float, float] = (0.1, 1.5)
    """Depth mapped onto the colour map (the paper's valid range starts at 0.1 m); 0 = no data (black)."""
    axis_length_m: float = 0.05
    """Length of the drawn target-frame axes (m)."""
    landmark_radius_px: int = 4
    line_thickness_px: int = 2


def _to_int_px(uv_px: np.ndarray) -> np.ndarray:
    return np.round(uv_px).astype(np.int32)


def draw_axes(
    image: np.ndarray, T_base: np.ndarray, camera: CameraModel, length_m: float, thickness_px: int
) -> None:
    """Draw the x (red), y (green), z (blue) axes of the base-frame pose ``T_base`` (4×4) into ``image``
    through ``camera`` (nothing when the pose is NaN or behind the camera)."""
    if not np.all(np.isfinite(T_base)):
        return
    origin = T_base[:3, 3]
    tips = origin + length_m * T_base[:3, :3].T  # rows: x, y, z axis tips
    uv = camera.project(np.vstack([origin, tips]))
    if np.all(np.isfinite(uv)):
        o = tuple(_to_int_px(uv[0]).tolist())
        for tip, colour in zip(uv[1:], ((255, 0, 0), (0, 220, 0), (40, 90, 255)), strict=True):
            end = tuple(_to_int_px(tip).tolist())
            cv2.arrowedLine(image, o, end, colour, thickness_px, cv2.LINE_AA, 0, 0.2)


def draw_hand_panel(
    color_rgb: np.ndarray, uv_px: np.ndarray | None, target_pose_base: np.ndarray | None,
    camera: CameraModel | None, gripper_open: float | None, config: PanelConfig,
) -> np.ndarray:
    """Colour frame with landmarks (``uv_px`` (21, 2), NaN rows skipped), target axes and gripper state.

    ``gripper_open`` is the commanded gripper in 0–1 (0 closed, 1 open); ``None`` = unknown.
    """
    image = np.ascontiguousarray(color_rgb).copy()
    t = config.line_thickness_px
    if uv_px is not None and np.isfinite(uv_px).any():
        ends = uv_px[HAND_BONES]  # (20, 2, 2)
        bones = _to_int_px(ends[np.all(np.isfinite(ends), axis=(1, 2))])
        cv2.polylines(image, list(bones), False, (255, 255, 255), t, cv2.LINE_AA)
        dots = _to_int_px(uv_px[np.all(np.isfinite(uv_px), axis=1)])
        # zero-length segments drawn with a thick round pen are dots, all in one call
        cv2.polylines(image, list(np.stack([dots, dots], axis=1)), False, (255, 40, 40),
                      2 * config.landmark_radius_px, cv2.LINE_AA)
    if target_pose_base is not None and camera is not None:
        draw_axes(image, target_pose_base, camera, config.axis_length_m, t + 1)
    label = "gripper: --" if gripper_open is None else f"gripper {100.0 * gripper_open:5.1f}% open"
    _label(image, label, row=0)
    if gripper_open is not None:
        h = image.shape[0]
        x0, x1, y = 10, 10 + int(0.3 * image.shape[1]), h - 16
        cv2.rectangle(image, (x0, y - 8), (x1, y + 8), (255, 255, 255), 1)
        cv2.rectangle(image, (x0, y - 8), (x0 + int((x1 - x0) * np.clip(gripper_open, 0, 1)), y + 8),
                      (255, 200, 0), -1)
    return image


def depth_panel(depth_m: np.ndarray | None, shape_hw: tuple[int, int], config: PanelConfig) -> np.ndarray:
    """Depth (H, W) metres → TURBO colour map (near = blue); zeros black. ``None`` → a labelled grey panel."""
    if depth_m is None:
        image = np.full((*shape_hw, 3), 60, dtype=np.uint8)
        _label(image, "no depth in this source", row=0)
        return image
    near, far = config.depth_range_m
    valid = depth_m > 0
    scaled = np.clip((depth_m - near) / (far - near), 0.0, 1.0)
    image = cv2.applyColorMap((255 * scaled).astype(np.uint8), cv2.COLORMAP_TURBO)[..., ::-1].copy()
    image[~valid] = 0
    _label(image, f"depth {near:.1f}-{far:.1f} m", row=0)
    return image


def robot_panel(render_rgb: np.ndarray, tracking_error_deg: float | None) -> np.ndarray:
    """The simulated robot image with a legend (target = red, achieved = green)."""
    image = render_rgb.copy()
    _label(image, "target", row=0, colour=(220, 0, 0))
    _label(image, "achieved", row=1, colour=(0, 160, 0))
    if tracking_error_deg is not None:
        _label(image, f"max joint error {tracking_error_deg:4.1f} deg", row=2)
    return image


def compose(panels: list[np.ndarray], height_px: int) -> np.ndarray:
    """Scale every panel to ``height_px`` (keeping its aspect) and place them left to right."""
    scaled = [
        cv2.resize(p, (round(p.shape[1] * height_px / p.shape[0]), height_px), interpolation=cv2.INTER_AREA)
        for p in panels
    ]
    return np.hstack(scaled)


def _label(image: np.ndarray, text: str, row: int, colour: tuple[int, int, int] = (255, 255, 255)) -> None:
    scale = max(image.shape[0] / 480.0, 0.4) * 0.6
    y = int((row + 1) * 26 * scale / 0.6)
    cv2.putText(image, text, (10, y), cv2.FONT_HERSHEY_SIMPLEX, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(image, text, (10, y), cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)
