"""Deprojection: robust window depth, validity range, MCP fallback, 50 % rule, lens distortion."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lerobot_handshadow.camera.lens import pixel_rays, project_points
from lerobot_handshadow.convert.depth.deproject import DeprojectConfig, deproject_landmarks, sample_depth
from lerobot_handshadow.types import Intrinsics

PINHOLE = Intrinsics(width=640, height=480, fx=615.0, fy=612.0, cx=318.5, cy=243.2)
BROWN = (0.12, -0.25, 0.0012, -0.0008, 0.09)
DISTORTED = {
    "brown_conrady": Intrinsics(640, 480, 615.0, 612.0, 318.5, 243.2, "brown_conrady", BROWN),
    "plumb_bob": Intrinsics(640, 480, 615.0, 612.0, 318.5, 243.2, "plumb_bob", BROWN),
    "inverse_brown_conrady": Intrinsics(640, 480, 615.0, 612.0, 318.5, 243.2, "inverse_brown_conrady", BROWN),
    "modified_brown_conrady": Intrinsics(640, 480, 615, 612, 318.5, 243.2, "modified_brown_conrady", BROWN),
    "kannala_brandt4": Intrinsics(848, 800, 286.0, 286.0, 424.3, 399.1, "kannala_brandt4",
                                  (-0.0076, 0.0447, -0.0421, 0.0077, 0.0)),
}


def _landmark_grid(intr: Intrinsics, rng: np.random.Generator) -> np.ndarray:
    """21 well-separated points in front of the camera (m), covering the image."""
    cols, rows = np.meshgrid(np.linspace(0.12, 0.88, 7), np.linspace(0.15, 0.85, 3))
    uv = np.stack([cols.ravel() * intr.width, rows.ravel() * intr.height], axis=1)
    uv += rng.uniform(-3, 3, (21, 2))
    z = rng.uniform(0.3, 0.8, 21)
    xy = pixel_rays(intr, uv)[:, :2]
    return np.concatenate([xy * z[:, None], z[:, None]], axis=1)


def _render_depth(
    p_cam_m: np.ndarray, intr: Intrinsics, radius_px: int = 6, background_m: float = 1.5
) -> np.ndarray:
    """Depth image: a square of each point's depth around its projected pixel over a far plane."""
    depth = np.full((intr.height, intr.width), background_m, dtype=np.float32)
    for (u, v), z in zip(np.rint(project_points(intr, p_cam_m)).astype(int), p_cam_m[:, 2], strict=True):
        depth[max(v - radius_px, 0) : v + radius_px + 1, max(u - radius_px, 0) : u + radius_px + 1] = z
    return depth


def test_pinhole_round_trip_is_exact() -> None:
    rng = np.random.default_rng(0)
    p = _landmark_grid(PINHOLE, rng)
    depth = _render_depth(p, PINHOLE).astype(np.float64)
    out = deproject_landmarks(project_points(PINHOLE, p), depth, PINHOLE)
    assert out.accepted and out.valid.all()
    np.testing.assert_allclose(out.p_cam_m, p, atol=1e-9)


@pytest.mark.parametrize("model", list(DISTORTED))
def test_distortion_is_honoured(model: str) -> None:
    intr = DISTORTED[model]
    rng = np.random.default_rng(1)
    p = _landmark_grid(intr, rng)
    uv = project_points(intr, p)
    out = deproject_landmarks(uv, _render_depth(p, intr).astype(np.float64), intr)
    assert out.valid.all()
    np.testing.assert_allclose(out.p_cam_m, p, atol=1e-9)
    # Ignoring the declared distortion (the reference implementation) misplaces the points.
    pinhole = Intrinsics(intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
    ignored = deproject_landmarks(uv, _render_depth(p, intr).astype(np.float64), pinhole)
    assert np.linalg.norm(ignored.p_cam_m - p, axis=1).max() > 2e-3


def test_lens_models_agree_with_opencv() -> None:
    rng = np.random.default_rng(2)
    K = PINHOLE.K
    p = _landmark_grid(PINHOLE, rng)
    brown = DISTORTED["brown_conrady"]
    cv_uv, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), K, np.array(brown.coeffs))
    np.testing.assert_allclose(project_points(brown, p), cv_uv[:, 0], atol=1e-9)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    cv_xy = cv2.undistortPointsIter(cv_uv, K, np.array(brown.coeffs), None, None, criteria)
    np.testing.assert_allclose(pixel_rays(brown, cv_uv[:, 0])[:, :2], cv_xy[:, 0], atol=1e-8)
    fish = DISTORTED["kannala_brandt4"]
    pf = _landmark_grid(fish, rng)
    cv_f, _ = cv2.fisheye.projectPoints(pf[:, None, :], np.zeros(3), np.zeros(3), fish.K,
                                        np.array(fish.coeffs[:4]))
    np.testing.assert_allclose(project_points(fish, pf), cv_f[:, 0], atol=1e-7)


def test_window_median_rejects_holes_and_outliers() -> None:
    depth = np.full((480, 640), 0.6)
    uv = np.array([[100.2, 200.7]])
    u, v = 100, 201
    depth[v, u] = 0.0  # the landmark's own pixel has no depth
    depth[v - 1, u - 1 : u + 2] = 3.9  # a few flying pixels
    assert np.isnan(sample_depth(uv, depth, DeprojectConfig(window_px=1))[0])
    assert sample_depth(uv, depth)[0] == pytest.approx(0.6)
    # At a finger edge the median follows the majority of valid pixels.
    edge = np.full((480, 640), 1.2)
    edge[:, :102] = 0.45
    assert sample_depth(np.array([[100.0, 50.0]]), edge)[0] == pytest.approx(0.45)


def test_validity_range_image_border_and_missing_pixels() -> None:
    depth = np.full((480, 640), 0.5)
    depth[:, 300:] = 0.05  # closer than 0.1 m: invalid
    depth[:, 500:] = 6.0  # farther than 5 m: invalid
    uv = np.array([[10.0, 10.0], [350.0, 20.0], [600.0, 30.0], [0.2, 479.4], [-40.0, 10.0], [np.nan, 5.0]])
    z = sample_depth(uv, depth)
    assert z[0] == pytest.approx(0.5) and z[3] == pytest.approx(0.5)  # corner window partly outside
    assert np.isnan(z[1:3]).all() and np.isnan(z[4:]).all()
    wide = DeprojectConfig(min_depth_m=0.01, max_depth_m=10.0)
    np.testing.assert_allclose(sample_depth(uv[:3], depth, wide), [0.5, 0.05, 6.0])


def _hand_on_plane(depth_value: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    uv = np.stack([np.linspace(100, 500, 21), np.linspace(100, 380, 21)], axis=1)
    return uv, np.full((480, 640), depth_value)


def _hole(depth: np.ndarray, uv: np.ndarray) -> None:
    u, v = np.rint(uv).astype(int)
    depth[v - 4 : v + 5, u - 4 : u + 5] = 0.0


def test_mcp_fallback() -> None:
    uv, depth = _hand_on_plane()
    depth[:, :] = 0.5 + 0.001 * np.arange(640)[None, :]  # depth varies across the image
    _hole(depth, uv[2])
    out = deproject_landmarks(uv, depth, PINHOLE)
    assert out.valid[2]
    z5 = sample_depth(uv[5:6], depth)[0]
    assert out.p_cam_m[2, 2] == pytest.approx(z5)
    ray = pixel_rays(PINHOLE, uv[2:3])[0, :2]
    np.testing.assert_allclose(out.p_cam_m[2, :2] / out.p_cam_m[2, 2], ray)
    assert not deproject_landmarks(uv, depth, PINHOLE, DeprojectConfig(mcp_fallback=False)).valid[2]
    _hole(depth, uv[5])
    both = deproject_landmarks(uv, depth, PINHOLE)
    assert not both.valid[2] and not both.valid[5] and np.isnan(both.p_cam_m[[2, 5]]).all()


def test_half_of_the_landmarks_rule() -> None:
    uv, depth = _hand_on_plane()
    for k in range(10):  # 10 of 21 missing: 11 valid (52 %) → accepted
        _hole(depth, uv[k + 10])
    assert deproject_landmarks(uv, depth, PINHOLE).accepted
    _hole(depth, uv[0])  # 11 missing: 10 valid (48 %) → rejected
    out = deproject_landmarks(uv, depth, PINHOLE)
    assert out.valid.sum() == 10 and not out.accepted


def test_bad_inputs_are_reported() -> None:
    uv, depth = _hand_on_plane()
    with pytest.raises(ValueError, match=r"\(21, 2\)"):
        deproject_landmarks(uv[:20], depth, PINHOLE)
    with pytest.raises(ValueError, match="colour-aligned"):
        deproject_landmarks(uv, depth[:, :600], PINHOLE)
    with pytest.raises(ValueError, match="unsupported distortion model 'ftheta'"):
        deproject_landmarks(uv, depth, Intrinsics(640, 480, 600, 600, 320, 240, "ftheta", (0.1, 0, 0, 0, 0)))
    with pytest.raises(ValueError, match="odd"):
        DeprojectConfig(window_px=4)


def _window_stack(uv: np.ndarray, depth: np.ndarray, w: int) -> np.ndarray:
    """The (21, w, w) windows of ``depth`` around ``rint(uv)``, 0 outside the image or for NaN rows,
    laid out like ``DepthAligner.align_window_stack``."""
    stack = np.zeros((len(uv), w, w), dtype=depth.dtype)
    for i, center in enumerate(uv):
        if not np.isfinite(center).all():
            continue
        u0, v0 = np.rint(center).astype(int) - w // 2
        for j in range(w):
            for k in range(w):
                if 0 <= v0 + j < depth.shape[0] and 0 <= u0 + k < depth.shape[1]:
                    stack[i, j, k] = depth[v0 + j, u0 + k]
    return stack


@pytest.mark.parametrize("window_px", [1, 5, 7])
def test_window_stack_deprojects_like_the_image(window_px: int) -> None:
    rng = np.random.default_rng(11)
    p_cam = _landmark_grid(PINHOLE, rng)
    depth = _render_depth(p_cam, PINHOLE, radius_px=2)
    depth[rng.random(depth.shape) < 0.3] = 0.0  # holes
    uv = project_points(PINHOLE, p_cam)
    uv[3] = np.nan  # a missing landmark
    uv[4] = (0.4, 478.6)  # a window poking out of the image
    config = DeprojectConfig(window_px=window_px)
    from_image = deproject_landmarks(uv, depth, PINHOLE, config)
    from_stack = deproject_landmarks(uv, _window_stack(uv, depth, window_px), PINHOLE, config)
    np.testing.assert_array_equal(from_stack.p_cam_m, from_image.p_cam_m)
    np.testing.assert_array_equal(from_stack.valid, from_image.valid)
    assert from_stack.accepted == from_image.accepted and not from_stack.valid[3]
    with pytest.raises(ValueError, match="landmark windows"):
        deproject_landmarks(uv, np.zeros((21, window_px + 2, window_px + 2)), PINHOLE, config)
