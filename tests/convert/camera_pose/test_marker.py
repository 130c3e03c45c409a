"""The marker board: the printed page at true scale, detected through a real lens model, its pose
with and without depth, a board partly hidden, wrong depth at a corner, configuration errors.

Images come from :func:`render_print`: the print command's own page (true scale: its pixels per
metre) ray-cast through a distorting lens (Brown-Conrady, D435-like focal length), supersampled,
blurred and noisy — not from OpenCV's board drawing, so scale or origin mistakes in the page
would show.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lerobot_handshadow.convert.camera_pose.marker import (
    M_PER_INCH,
    BoardEstimator,
    MarkerConfig,
    board_page,
    page_pattern_origin_px,
)
from lerobot_handshadow.convert.sample.printed_view import PrintViewConfig, render_print
from lerobot_handshadow.types import Intrinsics, RigidTransform

CONFIG = MarkerConfig()
LENS = Intrinsics(640, 480, 615.0, 615.0, 319.5, 239.5, "brown_conrady", (0.1, -0.25, 0.001, -0.0005, 0.1))
DPI = 150.0
PAGE, EXACT_DPI = board_page(CONFIG, DPI)
PX_PER_M = EXACT_DPI / M_PER_INCH


def _rot(axis: tuple[float, float, float], deg: float) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(axis, float) * np.radians(deg))[0]


def _view(
    distance_m: float, tilt_deg: float = -35.0, seed: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Image, depth and the true ``T_cam_board`` (4×4) of the page centred ``distance_m`` ahead."""
    R = _rot((1, 0, 0), tilt_deg) @ _rot((0, 0, 1), 10.0)
    centre = np.array([PAGE.shape[1] / 2, PAGE.shape[0] / 2, 0.0]) / PX_PER_M
    T_cam_print = RigidTransform(R, np.array([0.02, 0.01, distance_m]) - R @ centre)
    image, depth = render_print(PAGE, PX_PER_M, T_cam_print, LENS, PrintViewConfig(supersample=2, seed=seed))
    origin_px = page_pattern_origin_px(CONFIG, PAGE, EXACT_DPI)
    T_print_board = np.eye(4)
    T_print_board[:2, 3] = np.asarray(origin_px) / PX_PER_M
    return image, depth, T_cam_print.matrix @ T_print_board


def _errors(T: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """Position (mm) and rotation (deg) errors."""
    cos = (np.trace(T[:3, :3].T @ T_true[:3, :3]) - 1.0) / 2.0
    return float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]) * 1e3), float(
        np.degrees(np.arccos(np.clip(cos, -1, 1)))
    )


@pytest.fixture(scope="module")
def views() -> dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    return {d: _view(d) for d in (0.3, 0.6, 0.9)}


def test_page_is_true_scale() -> None:
    """A square is a whole number of pixels and the resolution says exactly how large it prints."""
    px_per_square = CONFIG.square_m * PX_PER_M
    assert px_per_square == pytest.approx(round(px_per_square), abs=1e-9)
    assert abs(EXACT_DPI - DPI) / DPI < 0.01
    assert PAGE.shape[1] / PX_PER_M == pytest.approx(0.297, abs=1.0 / PX_PER_M)  # A4 landscape
    # The corners found on the flat page are one square apart at that resolution.
    detection = BoardEstimator(CONFIG, Intrinsics(PAGE.shape[1], PAGE.shape[0], 1.0, 1.0, 0.0, 0.0)).detect(
        PAGE
    )
    assert detection is not None and len(detection.ids) == (CONFIG.squares_x - 1) * (CONFIG.squares_y - 1)
    step = np.diff(detection.uv_px.reshape(CONFIG.squares_y - 1, CONFIG.squares_x - 1, 2)[..., 0], axis=1)
    np.testing.assert_allclose(step, px_per_square, atol=0.1)


@pytest.mark.parametrize("distance_m", [0.3, 0.6, 0.9])
def test_print_through_a_lens_gives_scale_and_pose(views, distance_m: float) -> None:
    """0.3–0.9 m, 35° tilt, distortion, blur, noise. Measured (colour + depth): 0.17 / 0.17 / 0.26 mm
    and 0.03 / 0.03 / 0.08°; bounds 0.6 mm, 0.2° (≈ 2× the worst). The camera–board distance is
    right within 0.035 % (bound 0.1 %): a page printed 1 % off its scale would fail."""
    image, depth, T_true = views[distance_m]
    estimator = BoardEstimator(CONFIG, LENS)
    detection = estimator.detect(image)
    assert detection is not None
    pose = estimator.estimate(detection, estimator.depth_sampler(depth))
    assert pose is not None and pose.depth_points >= 20
    dt_mm, dr_deg = _errors(pose.T_cam_board.matrix, T_true)
    assert dt_mm < 0.6, dt_mm
    assert dr_deg < 0.2, dr_deg
    assert np.linalg.norm(pose.T_cam_board.t_m) == pytest.approx(np.linalg.norm(T_true[:3, 3]), rel=0.001)


def test_board_partly_hidden_still_gives_the_pose(views) -> None:
    """A skin-coloured blob over the right part of the board at 0.6 m: 10 of 24 corners left, in
    three columns. Measured 0.13 mm, 0.04° (colour only: 0.12 mm, 0.10°: the depth over the
    visible part pins the tilt that few corners in a narrow strip leave loose); bounds 0.3 mm, 0.1°."""
    image, depth, T_true = views[0.6]
    estimator = BoardEstimator(CONFIG, LENS)
    full = estimator.detect(image)
    hidden = image.copy()
    u0, u1 = np.percentile(full.uv_px[:, 0], [55, 100])
    cv2.ellipse(
        hidden,
        (int(u1), int(full.uv_px[:, 1].mean())),
        (int(u1 - u0) + 20, 60),
        0,
        0,
        360,
        (200, 150, 120),
        -1,
    )
    detection = estimator.detect(hidden)
    assert detection is not None and len(detection.ids) < len(full.ids)
    pose = estimator.estimate(detection, estimator.depth_sampler(depth))
    dt_mm, dr_deg = _errors(pose.T_cam_board.matrix, T_true)
    assert dt_mm < 0.3 and dr_deg < 0.1, (dt_mm, dr_deg)


def test_depth_of_a_hand_over_the_board_is_left_out(views) -> None:
    """Only the depth image sees a finger 3 cm above the board (a disc over the pattern): its depth
    samples are dropped and the pose is that of the clean depth, not pulled towards the finger
    (measured: identical with OpenCV 4.13 / numpy 2.2, 0.020 mm / 0.0102° with OpenCV 4.14 / numpy
    2.5; bounds 0.05 mm, 0.02°)."""
    image, depth, _ = views[0.6]
    estimator = BoardEstimator(CONFIG, LENS)
    detection = estimator.detect(image)
    finger = depth.copy()
    centre = detection.uv_px.mean(axis=0).astype(int)
    disc = np.zeros(depth.shape, np.uint8)
    cv2.circle(disc, tuple(int(c) for c in centre), 40, 1, -1)
    finger[disc > 0] -= 0.03
    a = estimator.estimate(detection, estimator.depth_sampler(depth))
    b = estimator.estimate(detection, estimator.depth_sampler(finger))
    dt_mm, dr_deg = _errors(a.T_cam_board.matrix, b.T_cam_board.matrix)
    assert b.depth_points < a.depth_points - 5
    assert dt_mm < 0.05 and dr_deg < 0.02, (dt_mm, dr_deg)


def test_depth_pins_the_tilt(views) -> None:
    """At 0.6 m the colour-only pose is off most in distance; the depth over the pattern removes
    most of it (measured 0.47 → 0.17 mm of the board's position; bound: at most 0.6 of it)."""
    image, depth, T_true = views[0.6]
    estimator = BoardEstimator(CONFIG, LENS)
    detection = estimator.detect(image)
    colour = _errors(estimator.estimate(detection).T_cam_board.matrix, T_true)[0]
    with_depth = _errors(
        estimator.estimate(detection, estimator.depth_sampler(depth)).T_cam_board.matrix, T_true
    )[0]
    assert with_depth < 0.6 * colour, (colour, with_depth)


def test_no_board_no_pose() -> None:
    estimator = BoardEstimator(CONFIG, LENS)
    grey = np.full((480, 640, 3), 128, np.uint8)
    assert estimator.detect(grey) is None
    assert estimator.camera_pose(grey) == (None, None)


def test_board_frame_in_the_base_frame() -> None:
    """Default: flat, face up, top edge running to the robot's right (board x = base −y, z = base −z)."""
    T = CONFIG.T_base_board
    np.testing.assert_allclose(T.R, [[0, -1, 0], [-1, 0, 0], [0, 0, -1]], atol=1e-12)
    np.testing.assert_allclose(T.t_m, CONFIG.origin_base_m)
    M = np.eye(4)
    M[:3, 3] = (0.4, 0.1, 0.02)
    np.testing.assert_allclose(MarkerConfig(matrix=tuple(map(tuple, M))).T_base_board.matrix, M)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"marker_m": 0.04}, "marker_m < square_m"),
        ({"dictionary": "DICT_9X9"}, "not a cv2.aruco dictionary"),
        ({"min_corners": 3}, "min_corners must be >= 4"),
        ({"depth_window_px": 4}, "depth_window_px must be odd"),
        ({"matrix": ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 2, 0), (0, 0, 0, 1))}, "rigid transform"),
    ],
)
def test_config_errors_say_what_to_do(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        MarkerConfig(**kwargs)
