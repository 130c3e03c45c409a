"""Depth → colour alignment against analytic scenes, recorded with the SDK-layout writer."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from lerobot_handshadow.camera.lens import (
    distort_normalized,
    pixel_rays,
    project_points,
    undistort_normalized,
)
from lerobot_handshadow.convert.depth.align import AlignConfig, DepthAligner
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter
from lerobot_handshadow.types import Intrinsics, RigidTransform

# A 424x240 depth stream and a distorted 640x480 colour stream (D4xx-like), 15 mm apart.
DEPTH = Intrinsics(424, 240, 211.6, 211.4, 213.1, 119.6, "brown_conrady", (0.0, 0.0, 0.0, 0.0, 0.0))
COLOR = Intrinsics(640, 480, 613.2, 613.4, 319.9, 239.2, "brown_conrady", (-0.05, 0.06, 5e-4, -3e-4, -0.02))
COLOR_PINHOLE = Intrinsics(640, 480, 613.2, 613.4, 319.9, 239.2)
DEPTH_TO_COLOR = RigidTransform(
    cv2.Rodrigues(np.array([0.004, -0.006, 0.002]))[0], np.array([0.0148, 3e-4, 4e-4])
)
UNITS_M = 1e-4


def _pixel_grid(intr: Intrinsics) -> np.ndarray:
    u, v = np.meshgrid(np.arange(intr.width, dtype=np.float64), np.arange(intr.height, dtype=np.float64))
    return np.stack([u, v], axis=-1)


def _rays_opencv(intr: Intrinsics) -> np.ndarray:
    """(H, W, 3) undistorted rays (x, y, 1) of every pixel, by OpenCV (independent of our code)."""
    pts = _pixel_grid(intr).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-14)
    xy = cv2.undistortPointsIter(pts, intr.K, np.array(intr.coeffs), None, None, criteria)
    xy = xy.reshape(intr.height, intr.width, 2)
    return np.concatenate([xy, np.ones((*xy.shape[:2], 1))], axis=-1)


def _write_bag(path: Path, color: Intrinsics, depth_raw: np.ndarray) -> Path:
    with RealSenseBagWriter(path, color, DEPTH, DEPTH_TO_COLOR, UNITS_M) as writer:
        writer.add_depth(0.0, depth_raw)
        writer.add_color(0.002, np.full((color.height, color.width, 3), 128, dtype=np.uint8))
    return path


def _read_aligned(path: Path) -> np.ndarray:
    with open_recording(path) as rec:
        (frame,) = list(rec.iter_frames())
    assert frame.depth_m is not None
    return frame.depth_m


class TiltedPlane:
    """The plane n·p = d in the colour frame, 30° off fronto-parallel, through (0.01, -0.02, 1.0) m."""

    def __init__(self) -> None:
        self.n_c = cv2.Rodrigues(np.deg2rad(30) * np.array([0.6, 0.8, 0.0]))[0] @ [0.0, 0.0, 1.0]
        self.d_c = float(self.n_c @ [0.01, -0.02, 1.0])
        # p_c = R p_d + t  ⇒  (Rᵀn)·p_d = d − n·t
        self.n_d = DEPTH_TO_COLOR.R.T @ self.n_c
        self.d_d = self.d_c - float(self.n_c @ DEPTH_TO_COLOR.t_m)

    def depth_raw(self, hole: tuple[int, int, int, int]) -> np.ndarray:
        rays = np.concatenate(
            [
                (_pixel_grid(DEPTH) - [DEPTH.cx, DEPTH.cy]) / [DEPTH.fx, DEPTH.fy],
                np.ones((DEPTH.height, DEPTH.width, 1)),
            ],
            axis=-1,
        )
        raw = np.round(self.d_d / (rays @ self.n_d) / UNITS_M).astype(np.uint16)
        r0, r1, c0, c1 = hole
        raw[r0:r1, c0:c1] = 0
        return raw

    def color_truth(self) -> tuple[np.ndarray, np.ndarray]:
        """Analytic colour-frame depth of every colour pixel, and where it lands in the depth image."""
        rays = _rays_opencv(COLOR)
        z_c = self.d_c / (rays @ self.n_c)
        p_d = (rays * z_c[..., None] - DEPTH_TO_COLOR.t_m) @ DEPTH_TO_COLOR.R
        uv_d = p_d[..., :2] / p_d[..., 2:] * [DEPTH.fx, DEPTH.fy] + [DEPTH.cx, DEPTH.cy]
        return z_c, uv_d


HOLE = (100, 140, 150, 200)  # depth rows r0:r1, cols c0:c1 without depth


@pytest.fixture(scope="module")
def plane_scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    plane = TiltedPlane()
    path = _write_bag(tmp_path_factory.mktemp("align") / "plane.bag", COLOR, plane.depth_raw(HOLE))
    z_true, uv_d = plane.color_truth()
    return _read_aligned(path), z_true, uv_d


def test_tilted_plane_sub_millimetre_at_one_metre(
    plane_scene: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> None:
    aligned, z_true, uv_d = plane_scene
    r0, r1, c0, c1 = HOLE
    u, v = uv_d[..., 0], uv_d[..., 1]
    in_depth_image = (u > 2) & (u < DEPTH.width - 3) & (v > 2) & (v < DEPTH.height - 3)
    near_hole = (v > r0 - 3) & (v < r1 + 2) & (u > c0 - 3) & (u < c1 + 2)
    interior = in_depth_image & ~near_hole
    assert aligned.shape == (COLOR.height, COLOR.width) and aligned.dtype == np.float32
    assert interior.sum() > 200_000
    assert np.all(aligned[interior] > 0), "every interior colour pixel sees the plane"
    err_m = np.abs(aligned[interior] - z_true[interior])
    assert z_true[interior].min() > 0.7 and z_true[interior].max() < 1.7  # about one metre
    assert err_m.max() < 1e-3
    assert err_m.mean() < 2e-4


def test_holes_stay_holes(plane_scene: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    aligned, _, uv_d = plane_scene
    r0, r1, c0, c1 = HOLE
    u, v = uv_d[..., 0], uv_d[..., 1]
    sees_hole = (v > r0 + 0.5) & (v < r1 - 1.5) & (u > c0 + 0.5) & (u < c1 - 1.5)
    around_hole = ((v > r0 - 6) & (v < r0 - 2)) | ((v > r1 + 2) & (v < r1 + 6))
    around_hole &= (u > c0) & (u < c1)
    assert sees_hole.sum() > 10_000
    assert np.count_nonzero(aligned[sees_hole]) == 0
    assert np.all(aligned[around_hole] > 0), "the hole is not eroded into the surrounding surface"


def _box_on_wall(z_box_m: float = 0.4, z_wall_m: float = 1.5) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A fronto-parallel box (|x| ≤ 8 cm, |y| ≤ 6 cm at z_box) before a wall, in the depth frame.

    Returns raw depth and, per colour pixel, the analytic colour-frame depth of the box and of
    the wall along its ray, and which one the colour camera sees (wall points hidden from the
    depth camera by the box are ``shadow``: no depth can be known there).
    """
    half_x, half_y = 0.08, 0.06
    rays_d = np.concatenate(
        [
            (_pixel_grid(DEPTH) - [DEPTH.cx, DEPTH.cy]) / [DEPTH.fx, DEPTH.fy],
            np.ones((DEPTH.height, DEPTH.width, 1)),
        ],
        axis=-1,
    )
    on_box = (np.abs(rays_d[..., 0] * z_box_m) <= half_x) & (np.abs(rays_d[..., 1] * z_box_m) <= half_y)
    raw = np.round(np.where(on_box, z_box_m, z_wall_m) / UNITS_M).astype(np.uint16)
    rays_c = _rays_opencv(COLOR_PINHOLE)
    origin_d = -DEPTH_TO_COLOR.R.T @ DEPTH_TO_COLOR.t_m
    dir_d = rays_c @ DEPTH_TO_COLOR.R  # Rᵀ r_c; the colour-frame depth is the ray parameter
    s_box = (z_box_m - origin_d[2]) / dir_d[..., 2]
    s_wall = (z_wall_m - origin_d[2]) / dir_d[..., 2]
    p_box = origin_d + s_box[..., None] * dir_d
    p_wall = origin_d + s_wall[..., None] * dir_d
    sees_box = (np.abs(p_box[..., 0]) <= half_x) & (np.abs(p_box[..., 1]) <= half_y)
    hidden = p_wall * (
        z_box_m / p_wall[..., 2:]
    )  # where the depth camera's ray to the wall point crosses z_box
    shadow = ~sees_box & (np.abs(hidden[..., 0]) <= half_x) & (np.abs(hidden[..., 1]) <= half_y)
    return raw, {"box": s_box, "wall": s_wall, "sees_box": sees_box, "shadow": shadow}


def test_depth_discontinuity_no_invented_depth(tmp_path: Path) -> None:
    raw, truth = _box_on_wall()
    aligned = _read_aligned(_write_bag(tmp_path / "box.bag", COLOR_PINHOLE, raw))
    label = np.where(truth["sees_box"], 1, np.where(truth["shadow"], 2, 0)).astype(np.uint8)
    edges = (
        cv2.dilate((cv2.Laplacian(label, cv2.CV_16S) != 0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    )
    box, shadow, wall = (label == 1) & ~edges, (label == 2) & ~edges, (label == 0) & ~edges
    assert box.sum() > 20_000 and shadow.sum() > 1_000 and wall.sum() > 100_000
    np.testing.assert_allclose(aligned[box], truth["box"][box], atol=1e-3)
    np.testing.assert_allclose(aligned[wall], truth["wall"][wall], atol=1e-3)
    assert np.count_nonzero(aligned[shadow]) == 0, "the colour camera's view behind the box has no depth"
    # Everywhere, also on the edges: a hole or one of the two real surfaces, nothing in between.
    on_a_surface = (np.abs(aligned - truth["box"]) < 2e-3) | (np.abs(aligned - truth["wall"]) < 2e-3)
    assert np.all((aligned == 0) | on_a_surface)


@pytest.fixture(scope="module")
def box_alignment() -> tuple[DepthAligner, np.ndarray, np.ndarray]:
    raw, _ = _box_on_wall()
    aligner = DepthAligner(DEPTH, COLOR, DEPTH_TO_COLOR, UNITS_M)
    return aligner, raw, aligner.align(raw)


@pytest.mark.parametrize(
    "roi",
    [(250, 180, 370, 300), (0, 0, 120, 120), (560, 400, 700, 520), (-50, 230, 80, 350), (300, 10, 301, 11)],
)
def test_roi_alignment_equals_full_frame(
    box_alignment: tuple[DepthAligner, np.ndarray, np.ndarray], roi: tuple[int, int, int, int]
) -> None:
    aligner, raw, full = box_alignment
    part = aligner.align(raw, roi)
    u0, v0 = max(roi[0], 0), max(roi[1], 0)
    u1, v1 = min(roi[2], COLOR.width), min(roi[3], COLOR.height)
    inside = np.zeros(full.shape, dtype=bool)
    inside[v0:v1, u0:u1] = True
    np.testing.assert_array_equal(part[inside], full[inside])
    assert np.count_nonzero(part[~inside]) == 0
    assert np.count_nonzero(part[inside]) > 0


def test_align_rejects_a_depth_image_of_the_wrong_shape_or_type() -> None:
    aligner = DepthAligner(DEPTH, COLOR_PINHOLE, DEPTH_TO_COLOR, UNITS_M)
    with pytest.raises(ValueError, match=r"\(240, 424\) uint16"):
        aligner.align(np.zeros((480, 640), dtype=np.uint16))
    with pytest.raises(ValueError, match="uint16"):
        aligner.align(np.zeros((240, 424), dtype=np.float32))
    with pytest.raises(ValueError, match="distortion model 'ftheta'"):
        DepthAligner(
            DEPTH, Intrinsics(640, 480, 600, 600, 320, 240, "ftheta", (0.9, 0, 0, 0, 0)), DEPTH_TO_COLOR, 1e-3
        )


def test_brown_conrady_projection_matches_opencv() -> None:
    rng = np.random.default_rng(0)
    p_m = np.column_stack(
        [rng.uniform(-0.4, 0.4, 200), rng.uniform(-0.3, 0.3, 200), rng.uniform(0.5, 2.0, 200)]
    )
    ours = project_points(COLOR, p_m)
    theirs, _ = cv2.projectPoints(p_m, np.zeros(3), np.zeros(3), COLOR.K, np.array(COLOR.coeffs))
    np.testing.assert_allclose(ours, theirs.reshape(-1, 2), atol=1e-6)
    rays = pixel_rays(COLOR, ours)
    np.testing.assert_allclose(rays[:, :2], p_m[:, :2] / p_m[:, 2:], atol=1e-9)


def test_kannala_brandt_projection_matches_opencv_fisheye() -> None:
    coeffs = (0.05, -0.01, 0.003, -0.0005, 0.0)
    intr = Intrinsics(848, 800, 286.0, 286.2, 421.0, 399.5, "kannala_brandt4", coeffs)
    rng = np.random.default_rng(1)
    p_m = np.column_stack([rng.uniform(-1, 1, 100), rng.uniform(-1, 1, 100), rng.uniform(0.6, 2.0, 100)])
    theirs, _ = cv2.fisheye.projectPoints(
        p_m.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), intr.K, np.array(coeffs[:4])
    )
    np.testing.assert_allclose(project_points(intr, p_m), theirs.reshape(-1, 2), atol=1e-6)


@pytest.mark.parametrize(
    "model", ["brown_conrady", "inverse_brown_conrady", "modified_brown_conrady", "kannala_brandt4"]
)
def test_undistort_inverts_distort(model: str) -> None:
    intr = Intrinsics(640, 480, 600.0, 600.0, 320.0, 240.0, model, (-0.06, 0.08, 7e-4, -4e-4, -0.03))
    x, y = np.meshgrid(np.linspace(-0.5, 0.5, 21), np.linspace(-0.4, 0.4, 17))
    xd, yd = distort_normalized(intr, x, y)
    assert np.abs(xd - x).max() > 1e-3, "the model distorts"
    xu, yu = undistort_normalized(intr, xd, yd)
    np.testing.assert_allclose(np.stack([xu, yu]), np.stack([x, y]), atol=1e-9)


# --- Alignment in small windows around landmarks (what deprojection reads) -------------------------


def _landmark_sets(rng: np.random.Generator, intr: Intrinsics) -> list[np.ndarray]:
    """(21, 2) landmark sets: random ones over the whole image and a little beyond it, a hand-sized
    cluster (overlapping windows), windows at each image border and corner, NaN rows, one window."""
    w, h = intr.width, intr.height
    spread = [np.column_stack([rng.uniform(-4, w + 3, 21), rng.uniform(-4, h + 3, 21)]) for _ in range(4)]
    cluster = rng.normal([w / 2, h / 2], 25, (21, 2))
    borders = np.array(
        [[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1], [-2, 100], [w + 1, 200], [300, -2], [200, h + 1],
         [-2.6, -2.6], [w + 2.4, h + 2.4], [1.5, 240.2], [320.4, h - 1.5], [-3, 50], [w + 2, 50]]
    )  # the last two lie entirely outside the image for 5-px windows
    edge = np.vstack([borders, rng.uniform([0, 0], [w, h], (7, 2))])
    partly_missing = cluster.copy()
    partly_missing[[0, 4, 8, 20]] = np.nan
    single = np.full((21, 2), np.nan)  # one window: the one-box code path
    single[3] = cluster[3]
    return [*spread, cluster, edge, partly_missing, single]


def _window_mask(uv_px: np.ndarray, window_px: int, shape: tuple[int, int]) -> np.ndarray:
    """Colour pixels inside the windows, written out pixel by pixel (independent of the aligner)."""
    mask = np.zeros(shape, dtype=bool)
    half = window_px // 2
    for u, v in uv_px:
        if np.isfinite(u) and np.isfinite(v):
            cu, cv = int(np.rint(u)), int(np.rint(v))
            mask[max(cv - half, 0) : max(cv + half + 1, 0), max(cu - half, 0) : max(cu + half + 1, 0)] = True
    return mask


def _check_windows(aligner: DepthAligner, raw: np.ndarray, full: np.ndarray, window_px: int) -> int:
    """align_windows equals the full frame inside every window and is 0 elsewhere, on many
    landmark sets; the stack holds the same values. Returns how many window pixels had depth."""
    with_depth = 0
    for uv in _landmark_sets(np.random.default_rng(window_px), aligner.color_intr):
        part = aligner.align_windows(raw, uv, window_px)
        inside = _window_mask(uv, window_px, full.shape)
        np.testing.assert_array_equal(part[inside], full[inside])
        assert np.count_nonzero(part[~inside]) == 0
        with_depth += np.count_nonzero(part[inside])
        stack = aligner.align_window_stack(raw, uv, window_px)
        half = window_px // 2
        for i, (u, v) in enumerate(uv):
            if not (np.isfinite(u) and np.isfinite(v)):
                assert np.count_nonzero(stack[i]) == 0
                continue
            vv, uu = np.mgrid[-half : half + 1, -half : half + 1] + np.rint([v, u]).astype(int)[:, None, None]
            in_image = (uu >= 0) & (uu < full.shape[1]) & (vv >= 0) & (vv < full.shape[0])
            np.testing.assert_array_equal(stack[i][in_image], full[vv[in_image], uu[in_image]])
            assert np.count_nonzero(stack[i][~in_image]) == 0
    return with_depth


@pytest.fixture(scope="module")
def plane_alignment() -> tuple[DepthAligner, np.ndarray, np.ndarray]:
    raw = TiltedPlane().depth_raw(HOLE)
    aligner = DepthAligner(DEPTH, COLOR, DEPTH_TO_COLOR, UNITS_M)
    return aligner, raw, aligner.align(raw)


@pytest.mark.parametrize("window_px", [5, 1, 9])
def test_window_alignment_equals_full_frame_on_a_tilted_plane_with_a_hole(
    plane_alignment: tuple[DepthAligner, np.ndarray, np.ndarray], window_px: int
) -> None:
    aligner, raw, full = plane_alignment
    assert _check_windows(aligner, raw, full, window_px) > 100


def test_window_alignment_equals_full_frame_across_a_depth_discontinuity(
    box_alignment: tuple[DepthAligner, np.ndarray, np.ndarray],
) -> None:
    aligner, raw, full = box_alignment
    assert _check_windows(aligner, raw, full, 5) > 100
    # Windows straddling the box edge see both surfaces, as the full frame does.
    box, wall = (full > 0) & (full < 0.5), full > 1.0
    wall_near = np.any([np.roll(wall, shift, axis=1) for shift in (-4, -3, -2, 2, 3, 4)], axis=0)
    edge = np.argwhere(box & wall_near)
    assert len(edge) > 21
    uv = edge[:: max(len(edge) // 21, 1)][:21, ::-1].astype(np.float64)
    part = aligner.align_windows(raw, uv, 5)
    seen = part[_window_mask(uv, 5, full.shape)]
    assert (seen > 1.0).any() and ((seen > 0) & (seen < 0.5)).any()


@pytest.mark.parametrize(
    ("depth_intr", "depth_to_color", "config"),
    [
        (DEPTH, DEPTH_TO_COLOR, AlignConfig(refine=False)),
        (DEPTH, RigidTransform(np.eye(3), np.zeros(3)), AlignConfig()),  # no parallax: boxes not narrowed
        (
            Intrinsics(424, 240, 211.6, 211.4, 213.1, 119.6, "brown_conrady", (0.04, -0.03, 4e-4, 2e-4, 0.0)),
            DEPTH_TO_COLOR,
            AlignConfig(),
        ),  # a distorted depth lens
    ],
    ids=["no-refinement", "no-parallax", "distorted-depth"],
)
def test_window_alignment_equals_full_frame_for_other_geometries(
    depth_intr: Intrinsics, depth_to_color: RigidTransform, config: AlignConfig
) -> None:
    raw, _ = _box_on_wall()
    aligner = DepthAligner(depth_intr, COLOR, depth_to_color, UNITS_M, config)
    assert _check_windows(aligner, raw, aligner.align(raw), 5) > 100


@pytest.mark.parametrize("window_px", [5, 3])
def test_window_alignment_of_several_frames_at_once_equals_each_frame_alone(
    plane_alignment: tuple[DepthAligner, np.ndarray, np.ndarray],
    box_alignment: tuple[DepthAligner, np.ndarray, np.ndarray],
    window_px: int,
) -> None:
    """Frames of different depth images (a tilted plane with a hole, a box before a wall: different
    depth boxes and box sizes) aligned in one call give each frame's own windows bit for bit, with
    frames whose landmarks are missing, partly missing or off the image in between."""
    aligner, plane_raw, _ = plane_alignment
    _, box_raw, _ = box_alignment
    sets = _landmark_sets(np.random.default_rng(7), aligner.color_intr)
    raws = [(plane_raw, box_raw)[k % 2] for k in range(len(sets))]
    expected = [aligner.align_window_stack(raw, uv, window_px) for raw, uv in zip(raws, sets, strict=True)]
    assert sum(np.count_nonzero(e) for e in expected) > 500
    batched = aligner.align_window_stacks(raws, np.stack(sets), window_px)
    assert batched.shape == (len(sets), 21, window_px, window_px) and batched.dtype == np.float32
    for k, e in enumerate(expected):
        np.testing.assert_array_equal(batched[k], e, err_msg=f"frame {k}")
    nothing = np.full((2, 21, 2), np.nan)
    assert np.count_nonzero(aligner.align_window_stacks([box_raw, plane_raw], nothing, window_px)) == 0
    with pytest.raises(ValueError, match=r"\(F, N, 2\)"):
        aligner.align_window_stacks([box_raw], np.stack(sets[:2]), window_px)


def test_window_alignment_of_no_landmark_is_empty(
    box_alignment: tuple[DepthAligner, np.ndarray, np.ndarray],
) -> None:
    aligner, raw, _ = box_alignment
    nothing = np.full((21, 2), np.nan)
    assert np.count_nonzero(aligner.align_windows(raw, nothing, 5)) == 0
    stack = aligner.align_window_stack(raw, nothing, 5)
    assert stack.shape == (21, 5, 5) and stack.dtype == np.float32 and np.count_nonzero(stack) == 0
    outside = np.array([[-10.0, 50.0], [700.0, 50.0], [50.0, 1e12], [-1e300, 3.0]])
    assert np.count_nonzero(aligner.align_windows(raw, outside, 5)) == 0
    assert aligner.align_window_stack(raw, np.zeros((0, 2)), 5).shape == (0, 5, 5)


def test_window_alignment_rejects_bad_input(
    box_alignment: tuple[DepthAligner, np.ndarray, np.ndarray],
) -> None:
    aligner, raw, _ = box_alignment
    uv = np.full((21, 2), 100.0)
    with pytest.raises(ValueError, match=r"\(240, 424\) uint16"):
        aligner.align_windows(np.zeros((480, 640), dtype=np.uint16), uv, 5)
    with pytest.raises(ValueError, match="uint16"):
        aligner.align_window_stack(raw.astype(np.float32), uv, 5)
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        aligner.align_windows(raw, uv.ravel(), 5)
    for window_px in (4, 0, -3, 2.0, True):
        with pytest.raises(ValueError, match="positive odd"):
            aligner.align_windows(raw, uv, window_px)  # type: ignore[arg-type]


def test_depth_behind_the_colour_camera_is_a_hole() -> None:
    """The colour camera 20 cm in front of the depth camera: a surface 15 cm from the depth
    camera (left half) is behind it and must not show up; one at 60 cm (right half) is 40 cm away."""
    raw = np.full((DEPTH.height, DEPTH.width), round(0.6 / UNITS_M), dtype=np.uint16)
    raw[:, : DEPTH.width // 2] = round(0.15 / UNITS_M)
    forward_20cm = RigidTransform(np.eye(3), np.array([0.0, 0.0, -0.2]))
    aligner = DepthAligner(DEPTH, COLOR_PINHOLE, forward_20cm, UNITS_M)
    full = aligner.align(raw)
    seen = full[full != 0]
    assert seen.size > 50_000
    np.testing.assert_allclose(seen, 0.4, atol=1e-3)
    assert _check_windows(aligner, raw, full, 5) > 100
