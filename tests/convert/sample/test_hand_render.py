"""The hand renderer: exact, consistent depth, and a look the real MediaPipe model recognises."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lerobot_handshadow.convert.sample.hand_render import (
    Box,
    HandLookConfig,
    HandRenderConfig,
    HandRenderer,
    SceneConfig,
    TexturedPlane,
    hand_primitives,
)
from lerobot_handshadow.convert.sample.synthetic_hand import anatomical_hand
from lerobot_handshadow.types import Intrinsics

INTR = Intrinsics(640, 480, 615.0, 615.0, 319.5, 239.5)
# A table 0.6 m in front of the camera, facing it, and a distant plane-free corner (void).
TABLE = TexturedPlane(
    normal_cam=(0.0, 0.0, 1.0),
    offset_m=0.6,
    origin_cam_m=(0.0, 0.0, 0.6),
    u_axis_cam=(1.0, 0.0, 0.0),
    v_axis_cam=(0.0, 1.0, 0.0),
    albedo_srgb=(0.45, 0.33, 0.24),
    pattern="wood",
    period_m=0.08,
    contrast=0.1,
)
SCENE = SceneConfig(planes=(TABLE,))
LANDMARK_BOUND_PX = 15.0
"""Mean landmark error bound (px) of MediaPipe (IMAGE mode) on these renders of a hand whose
wrist → middle knuckle spans ≈ 130 px; measured 9–10 px."""


def _rot(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    axis = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle_rad) * K + (1.0 - np.cos(angle_rad)) * K @ K


def _open_hand_cam(tilt_rad: float, distance_m: float = 0.42) -> np.ndarray:
    """The synthetic anatomy's open right hand, palm towards the camera, fingers up, tilted about x."""
    p_palm = anatomical_hand(1.0)  # palm frame: x → little finger, y → fingers, z → back of the hand
    # palm x → image left, palm y → image up, palm z (back of the hand) → away from the camera
    R = _rot([1.0, 0.0, 0.0], tilt_rad) @ np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    return p_palm @ R.T + np.array([0.0, 0.06, distance_m])


def _hand_cam(aperture: float, facing: str, tilt_rad: float, spin_rad: float) -> np.ndarray:
    """The synthetic anatomy's right hand at pinch aperture ``aperture`` (0 closed, 1 open), its
    palm or back towards the camera, fingers up, tilted about the image x then spun about the axis."""
    flip = np.diag([-1.0, -1.0, 1.0]) if facing == "palm" else np.diag([1.0, -1.0, -1.0])
    R = _rot([0.0, 0.0, 1.0], spin_rad) @ _rot([1.0, 0.0, 0.0], tilt_rad) @ flip
    return anatomical_hand(aperture) @ R.T + np.array([0.0, 0.06, 0.42])


def _project(p_cam_m: np.ndarray) -> np.ndarray:
    return np.stack(
        [
            INTR.fx * p_cam_m[:, 0] / p_cam_m[:, 2] + INTR.cx,
            INTR.fy * p_cam_m[:, 1] / p_cam_m[:, 2] + INTR.cy,
        ],
        axis=1,
    )


def _sd_round_cone(p: np.ndarray, a: np.ndarray, b: np.ndarray, ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """Exact signed distance (N, P) from points (N, 3) to round cones (P), Quilez's ``sdRoundCone``:
    an independent formula to check the renderer's closed-form ray intersection."""
    ba = b - a
    l2 = np.sum(ba * ba, axis=1)
    rr = ra - rb
    a2 = l2 - rr * rr
    pa = p[:, None, :] - a[None]
    y = np.sum(pa * ba[None], axis=2)
    z = y - l2
    x2 = np.sum((pa * l2[None, :, None] - ba[None] * y[..., None]) ** 2, axis=2)
    y2, z2 = y * y * l2, z * z * l2
    k = np.sign(rr) * rr * rr * x2
    return np.select(
        [np.sign(z) * a2 * z2 > k, np.sign(y) * a2 * y2 < k],
        [np.sqrt(x2 + z2) / l2 - rb, np.sqrt(x2 + y2) / l2 - ra],
        (np.sqrt(x2 * a2 / l2) + y * rr) / l2 - ra,
    )


def _ellipsoid_level(p: np.ndarray, centre: np.ndarray, axes: np.ndarray, semi: np.ndarray) -> np.ndarray:
    """(N, E) implicit value Σ((axes·(p − c)) / semi)²: 1 on the surface, < 1 inside."""
    local = np.einsum("eij,nej->nei", axes, p[:, None, :] - centre[None]) / semi[None]
    return np.sum(local * local, axis=2)


@pytest.fixture(scope="module")
def renderer() -> HandRenderer:
    return HandRenderer(INTR, HandRenderConfig(), SCENE)


def test_depth_is_the_first_surface_of_the_analytic_hand(renderer: HandRenderer) -> None:
    p_cam = _open_hand_cam(0.3)
    frame = renderer.render(p_cam)
    prims = hand_primitives(p_cam, HandLookConfig())
    v, u = np.nonzero(frame.hand_mask)
    assert len(u) > 5000, "the hand should cover thousands of pixels at 0.42 m"
    rays = np.stack([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, np.ones(len(u))], axis=1)
    points = rays * frame.depth_m[v, u].astype(np.float64)[:, None]
    sd = _sd_round_cone(points, prims.cone_a_m, prims.cone_b_m, prims.cone_ra_m, prims.cone_rb_m)
    level = _ellipsoid_level(points, prims.ellipsoid_centre_m, prims.ellipsoid_axes, prims.ellipsoid_semi_m)
    # On the surface of one primitive (float32 depth: ≈ 0.1 µm at 0.4 m) …
    on_cone = np.abs(sd).min(axis=1) < 2e-6
    on_ellipsoid = np.abs(level - 1.0).min(axis=1) < 1e-4
    assert np.all(on_cone | on_ellipsoid)
    # … and inside none: it is the first surface along the ray.
    assert sd.min() > -2e-6 and level.min() > 1.0 - 1e-4
    # Points 1 mm nearer the camera are outside the hand: nothing was skipped in front.
    nearer = points * (1.0 - 1e-3 / np.linalg.norm(points, axis=1))[:, None]
    sd_near = _sd_round_cone(nearer, prims.cone_a_m, prims.cone_b_m, prims.cone_ra_m, prims.cone_rb_m)
    level_near = _ellipsoid_level(
        nearer, prims.ellipsoid_centre_m, prims.ellipsoid_axes, prims.ellipsoid_semi_m
    )
    assert sd_near.min() > 0.0 and level_near.min() > 1.0


def test_fingertip_depth_and_background_depth_are_analytic(renderer: HandRenderer) -> None:
    p_cam = _open_hand_cam(0.0)
    frame = renderer.render(p_cam)
    look = HandLookConfig()
    scale = np.linalg.norm(p_cam[9] - p_cam[0]) / look.reference_palm_length_m
    for tip, dip in ((8, 7), (12, 11), (16, 15)):
        r_tip = look.landmark_radius_m[tip] * scale
        centre = p_cam[tip] - r_tip * (p_cam[tip] - p_cam[dip]) / np.linalg.norm(p_cam[tip] - p_cam[dip])
        u, v = np.rint(_project(centre[None])[0]).astype(int)
        ray = np.array([(u - INTR.cx) / INTR.fx, (v - INTR.cy) / INTR.fy, 1.0])
        ray_unit = ray / np.linalg.norm(ray)
        # first intersection of the pixel's ray with the fingertip sphere
        b = ray_unit @ centre
        t = b - np.sqrt(b * b - (centre @ centre - r_tip * r_tip))
        assert frame.hand_mask[v, u]
        assert frame.depth_m[v, u] == pytest.approx(t * ray_unit[2], abs=1e-6)
    # The table: z = 0.6 m everywhere it is seen; the corner pixels see it.
    assert np.all(frame.depth_m[~frame.hand_mask] == np.float32(0.6))
    assert frame.depth_m[0, 0] == np.float32(0.6)


def test_render_is_deterministic_and_depth_has_no_noise() -> None:
    config = HandRenderConfig()
    a = HandRenderer(INTR, config, SCENE).render(_open_hand_cam(0.2), frame_index=3)
    b = HandRenderer(INTR, config, SCENE).render(_open_hand_cam(0.2), frame_index=3)
    c = HandRenderer(INTR, config, SCENE).render(_open_hand_cam(0.2), frame_index=4)
    assert np.array_equal(a.color_rgb, b.color_rgb) and np.array_equal(a.depth_m, b.depth_m)
    assert not np.array_equal(a.color_rgb, c.color_rgb), "sensor noise differs per frame"
    assert np.array_equal(a.depth_m, c.depth_m)


def test_box_occludes_and_casts_depth(renderer: HandRenderer) -> None:
    box = Box(
        centre_cam_m=np.array([0.0, 0.0, 0.5]),
        R_cam_box=np.eye(3),
        half_extent_m=np.array([0.02, 0.02, 0.02]),
    )
    frame = renderer.render(None, (box,))
    # The box's front face z = 0.48 m covers the centre pixel; around it the table.
    assert frame.depth_m[240, 320] == pytest.approx(0.48, abs=1e-6)
    assert frame.depth_m[240, 320 + 40] == pytest.approx(
        0.6, abs=1e-6
    )  # 0.02 m at 0.48 m ≈ 25.6 px half-width
    assert not frame.hand_mask.any()


def test_shadow_darkens_the_table_under_the_hand() -> None:
    lit = HandRenderConfig(sensor=replace(HandRenderConfig().sensor, noise_std=0.0))
    unlit = replace(lit, light=replace(lit.light, shadows=False))
    p_cam = _open_hand_cam(0.0, distance_m=0.52)
    with_shadow = HandRenderer(INTR, lit, SCENE).render(p_cam).color_rgb.astype(int)
    without = HandRenderer(INTR, unlit, SCENE).render(p_cam).color_rgb.astype(int)
    darker = (without - with_shadow).sum(axis=2) > 30
    assert darker.sum() > 500, "the hand 8 cm above the table casts a visible shadow"
    assert np.all(with_shadow <= without + 1)


def test_bad_landmarks_are_rejected(renderer: HandRenderer) -> None:
    with pytest.raises(ValueError, match=r"\(21, 3\)"):
        renderer.render(np.zeros((20, 3)))
    behind = _open_hand_cam(0.0)
    behind[:, 2] -= 0.5
    with pytest.raises(ValueError, match="in front of the camera"):
        renderer.render(behind)
    with pytest.raises(ValueError, match="pinhole"):
        HandRenderer(replace(INTR, model="brown_conrady", coeffs=(0.1, 0.0, 0.0, 0.0, 0.0)))


@pytest.mark.parametrize(
    ("aperture", "facing", "tilt_rad", "spin_rad"),
    [(0.5, "palm", 0.4, 0.0), (0.5, "palm", 0.4, 0.6), (1.0, "back", -0.4, 0.6), (0.5, "back", 0.4, 0.0)],
)
def test_real_mediapipe_detects_the_rendered_hand(
    renderer: HandRenderer,
    hand_model_path: Path,
    aperture: float,
    facing: str,
    tilt_rad: float,
    spin_rad: float,
) -> None:
    import mediapipe as mp
    from mediapipe.tasks.python import BaseOptions
    from mediapipe.tasks.python.vision import HandLandmarker, HandLandmarkerOptions, RunningMode

    p_cam = _hand_cam(aperture, facing, tilt_rad, spin_rad)
    frame = renderer.render(p_cam)
    options = HandLandmarkerOptions(
        base_options=BaseOptions(model_asset_path=str(hand_model_path)),
        num_hands=1,
        running_mode=RunningMode.IMAGE,
    )
    with HandLandmarker.create_from_options(options) as landmarker:
        result = landmarker.detect(mp.Image(image_format=mp.ImageFormat.SRGB, data=frame.color_rgb))
    assert len(result.hand_landmarks) == 1, "MediaPipe found no hand in the render"
    uv = np.array([[p.x * INTR.width - 0.5, p.y * INTR.height - 0.5] for p in result.hand_landmarks[0]])
    error_px = np.linalg.norm(uv - _project(p_cam), axis=1)
    assert error_px.mean() < LANDMARK_BOUND_PX
