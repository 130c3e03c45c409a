"""A printed ChArUco board that defines the robot base frame: detection and camera pose.

The board lies at a configured pose in the SO-101 base frame (:class:`MarkerConfig`). In a colour
image OpenCV's ``cv2.aruco.CharucoDetector`` finds its chessboard corners (sub-pixel, identified by
the ArUco markers between them, so a board partly hidden by the hand still gives the corners that
are seen); the corners are undistorted with the recording's lens model, corners that disagree
with the others are dropped, and a planar PnP (IPPE) gives the board's pose in the camera frame.
Where the aligned depth is given, it is read at points every half square over the pattern (as
the colour-only pose sees them; points whose depth is far off that pose — a hand over the board —
and the outliers of a plane fit are dropped) and the pose is refined by Gauss-Newton on both the
corners' reprojection error (``corner_sigma_px``) and the depth points' distance from the board's
plane (``depth_sigma_m``): depth pins the board's distance and tilt, which PnP on a small board
constrains least. Then ``T_base_cam = T_base_board · T_cam_board⁻¹``.

Board frame (OpenCV's): origin at the outer corner of the pattern's top-left square as printed,
x along the top edge to the right, y down the print, z into the print (so a board lying face up
has z pointing down into the table). Units: metres, pixels.
"""

from __future__ import annotations

import logging
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import cv2
import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays, project_points
from lerobot_handshadow.types import Intrinsics, RigidTransform

logger = logging.getLogger(__name__)

M_PER_INCH = 0.0254
OUTLIER_MIN_PX = 1.0
OUTLIER_MEDIAN_FACTOR = 4.0
"""A corner is an outlier when its reprojection error exceeds max(1 px, 4 × the median)."""
DEPTH_GATE_M = 0.01
DEPTH_GATE_FRACTION = 0.01
"""A depth sample enters the plane fit only within 10 mm + 1 % of the colour-only pose's depth."""


@dataclass(frozen=True)
class MarkerConfig:
    """The printed ChArUco board, where it lies in the base frame, and how its pose is estimated.

    Default placement: the A4 print flat on the table, face up and upright as seen from behind
    the robot (its top edge away from the robot), the pattern's top-left corner at
    ``origin_base_m`` = (0.55, 0.2725, 0) m: the 245 × 175 mm pattern then covers x 0.375…0.55 m
    in front of the base and y +0.2725…+0.0275 m (its centre 0.15 m to the robot's left, just
    beyond the workspace of the built-in sample, in view of a camera behind the arm).
    """

    squares_x: int = 7
    """Chessboard squares along the print's width (x)."""
    squares_y: int = 5
    """Chessboard squares along the print's height (y)."""
    square_m: float = 0.035
    """Side of one chessboard square as printed (measure it on your print)."""
    marker_m: float = 0.026
    """Side of one ArUco marker (inside a white square)."""
    dictionary: str = "DICT_4X4_50"
    """``cv2.aruco`` predefined dictionary name."""
    origin_base_m: tuple[float, float, float] = (0.55, 0.2725, 0.0)
    """Board origin (the pattern's top-left outer corner) in the base frame (m)."""
    yaw_deg: float = -90.0
    """Direction of the board's x axis (the print's top edge, left → right) in the table plane,
    from base +x towards +y (deg); −90: the top edge runs to the robot's right. The board lies
    face up (its z = base −z)."""
    matrix: tuple[tuple[float, ...], ...] | None = None
    """4×4 ``T_base_board`` (row-major) for a board not lying flat (replaces origin and yaw)."""
    min_corners: int = 6
    """Fewer detected chessboard corners: no pose for the frame."""
    max_reprojection_px: float = 2.0
    """A pose whose corner reprojection RMS exceeds this (pixels) is rejected."""
    use_depth: bool = True
    """Refine the pose with the aligned depth at the corners (the board's plane)."""
    corner_sigma_px: float = 0.3
    """Corner detection noise (pixels): weight of the reprojection error."""
    depth_sigma_m: float = 0.002
    """Depth noise on the board (m): weight of the depth-plane distance."""
    depth_window_px: int = 5
    """Depth at a corner: median of the valid pixels in this square window."""
    subpix_window: float = 0.15
    """Corner refinement search half-window as a fraction of a square's side in the image."""

    def __post_init__(self) -> None:
        if self.squares_x < 2 or self.squares_y < 2:
            raise ValueError(
                f"MarkerConfig squares_x/squares_y must be >= 2, got {self.squares_x}×{self.squares_y}"
            )
        if not 0.0 < self.marker_m < self.square_m:
            raise ValueError(
                f"MarkerConfig needs 0 < marker_m < square_m, got marker_m={self.marker_m} m and "
                f"square_m={self.square_m} m: the marker sits inside a square"
            )
        if not hasattr(cv2.aruco, self.dictionary):
            raise ValueError(
                f"MarkerConfig.dictionary {self.dictionary!r} is not a cv2.aruco dictionary; use e.g. "
                "'DICT_4X4_50', 'DICT_5X5_100' or 'DICT_6X6_250'"
            )
        if self.min_corners < 4:
            raise ValueError(f"MarkerConfig.min_corners must be >= 4 (a planar pose), got {self.min_corners}")
        for key in ("max_reprojection_px", "corner_sigma_px", "depth_sigma_m", "subpix_window"):
            if not getattr(self, key) > 0.0:
                raise ValueError(f"MarkerConfig.{key} must be > 0, got {getattr(self, key)}")
        if self.depth_window_px < 1 or self.depth_window_px % 2 == 0:
            raise ValueError(f"MarkerConfig.depth_window_px must be odd and >= 1, got {self.depth_window_px}")
        if self.matrix is not None:
            M = np.asarray(self.matrix, dtype=np.float64)
            if M.shape != (4, 4) or not np.allclose(M[:3, :3].T @ M[:3, :3], np.eye(3), atol=1e-4):
                raise ValueError(
                    "MarkerConfig.matrix must be a 4×4 rigid transform T_base_board, got "
                    f"{M.round(4).tolist()}"
                )

    @property
    def size_m(self) -> tuple[float, float]:
        """Pattern width (x) and height (y), metres."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    @property
    def T_base_board(self) -> RigidTransform:
        """Board frame → base frame."""
        if self.matrix is not None:
            M = np.asarray(self.matrix, dtype=np.float64)
            U, _, Vt = np.linalg.svd(M[:3, :3])
            return RigidTransform(U @ Vt, M[:3, 3].copy())
        c, s = np.cos(np.radians(self.yaw_deg)), np.sin(np.radians(self.yaw_deg))
        x = np.array([c, s, 0.0])
        z = np.array([0.0, 0.0, -1.0])
        return RigidTransform(np.stack([x, np.cross(z, x), z], axis=1), np.asarray(self.origin_base_m, float))


def charuco_board(config: MarkerConfig) -> cv2.aruco.CharucoBoard:
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, config.dictionary))
    return cv2.aruco.CharucoBoard(
        (config.squares_x, config.squares_y), config.square_m, config.marker_m, dictionary
    )


def board_texture(config: MarkerConfig, px_per_square: int) -> np.ndarray:
    """The pattern alone, (squares_y·n, squares_x·n) uint8 (0 black, 255 white), ``n = px_per_square``;
    pixel (0, 0)'s outer corner is the board origin."""
    n = int(px_per_square)
    size = (config.squares_x * n, config.squares_y * n)
    return charuco_board(config).generateImage(size, marginSize=0, borderBits=1)


DepthSampler = Callable[[np.ndarray], np.ndarray]
"""Reads the depth (m, along the colour optical axis; NaN = none) at (N, 2) colour pixels."""


def window_depth(windows_m: np.ndarray) -> np.ndarray:
    """(N, w, w) depth windows (0 = hole) → (N,) median of the valid pixels (NaN without any)."""
    flat = np.where(windows_m > 0.0, windows_m, np.nan).reshape(len(windows_m), -1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows: NaN
        return np.nanmedian(flat, axis=1)


class BoardDetection(NamedTuple):
    """The board's chessboard corners found in one image."""

    ids: np.ndarray
    """(N,) int corner ids."""
    uv_px: np.ndarray
    """(N, 2) corner pixels in the (distorted) colour image."""
    p_board_m: np.ndarray
    """(N, 3) the same corners in the board frame (z = 0)."""


@dataclass(frozen=True)
class BoardPose:
    """The board's pose in the camera frame from one image."""

    T_cam_board: RigidTransform
    n_corners: int
    reprojection_rms_px: float
    """RMS distance between detected and reprojected corners (undistorted pixels)."""
    depth_points: int
    """Depth samples on the board that entered the refinement (0: colour only)."""
    plane_rms_m: float
    """RMS distance of those depth points from the refined board plane (NaN without)."""


def _skew(p: np.ndarray) -> np.ndarray:
    """(N, 3) vectors → (N, 3, 3) cross-product matrices ``[p]×``."""
    z = np.zeros(len(p))
    return np.stack(
        [
            np.stack([z, -p[:, 2], p[:, 1]], 1),
            np.stack([p[:, 2], z, -p[:, 0]], 1),
            np.stack([-p[:, 1], p[:, 0], z], 1),
        ],
        axis=1,
    )


def fit_plane(points_m: np.ndarray, inlier_m: float) -> tuple[np.ndarray, float, np.ndarray]:
    """Least-squares plane ``n·p = d`` through (N ≥ 3, 3) points, refitted once on the points within
    ``max(inlier_m, 3·1.4826·MAD)`` of the first fit. Returns ``(n, d, inliers)``; n faces the origin
    side consistently (``d > 0`` for a plane in front of the camera)."""
    inliers = np.ones(len(points_m), dtype=bool)
    n, d = np.zeros(3), 0.0
    for _ in range(2):
        centre = points_m[inliers].mean(axis=0)
        offsets = points_m[inliers] - centre
        n = np.linalg.eigh(offsets.T @ offsets)[1][:, 0]  # the direction of least spread
        d = float(n @ centre)
        if d < 0.0:
            n, d = -n, -d
        dist = np.abs(points_m @ n - d)
        mad = float(np.median(np.abs(dist[inliers] - np.median(dist[inliers]))))
        inliers = dist <= max(inlier_m, 3.0 * 1.4826 * mad)
        if inliers.sum() < 3:
            break
    return n, d, inliers


class BoardEstimator:
    """Detects the board in colour images of one camera and estimates its pose (one instance per
    recording: it holds the OpenCV detector)."""

    def __init__(self, config: MarkerConfig, intrinsics: Intrinsics) -> None:
        self.config = config
        self.intrinsics = intrinsics
        self.board = charuco_board(config)
        params = cv2.aruco.CharucoParameters()  # a corner needs both neighbouring markers (minMarkers 2)
        detector_params = cv2.aruco.DetectorParameters()
        detector_params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.CharucoDetector(self.board, params, detector_params)
        self._corners_board = self.board.getChessboardCorners().astype(np.float64)

    @cached_property
    def T_base_board(self) -> RigidTransform:
        return self.config.T_base_board

    def detect(self, color_rgb: np.ndarray) -> BoardDetection | None:
        """The board's corners in an (H, W, 3) RGB (or (H, W) grey) uint8 image, or None."""
        grey = cv2.cvtColor(color_rgb, cv2.COLOR_RGB2GRAY) if color_rgb.ndim == 3 else color_rgb
        corners, ids, _, _ = self._detector.detectBoard(grey)
        if ids is None or len(ids) < self.config.min_corners:
            return None
        ids = ids.ravel().astype(np.int64)
        uv = self._refine_corners(grey, corners.reshape(-1, 2), self._corners_board[ids])
        return BoardDetection(ids, uv, self._corners_board[ids])

    def _refine_corners(self, grey: np.ndarray, uv_px: np.ndarray, p_board_m: np.ndarray) -> np.ndarray:
        """Sub-pixel corners with a search window scaled to the board's size in the image
        (``subpix_window`` × the median square side in pixels): OpenCV's fixed small window leaves
        errors of ≈ 1–2 px on a board 1 m away (measured on a rendered print: 1.0 → 0.25 px RMS;
        0.15–0.2 were best over 0.3–1 m; 0.15 keeps the window off the markers in the white squares)."""
        H, _ = cv2.findHomography(p_board_m[:, :2], uv_px)
        if H is None:
            return uv_px.astype(np.float64)
        half = 0.5 * self.config.square_m
        probes = np.concatenate([p_board_m[:, :2] + [half, 0.0], p_board_m[:, :2] + [0.0, half]])
        mapped = cv2.perspectiveTransform(probes.reshape(-1, 1, 2), H).reshape(2, -1, 2)
        square_px = 2.0 * np.linalg.norm(mapped - uv_px[None], axis=2).min(axis=0)
        win = int(np.clip(round(self.config.subpix_window * float(np.median(square_px))), 2, 15))
        refined = (
            cv2.cornerSubPix(
                grey,
                uv_px.astype(np.float32).reshape(-1, 1, 2).copy(),
                (win, win),
                (-1, -1),
                (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 0.001),
            )
            .reshape(-1, 2)
            .astype(np.float64)
        )
        moved = (
            np.linalg.norm(refined - uv_px, axis=1) > 0.25 * square_px
        )  # ran off the corner: keep OpenCV's
        refined[moved] = uv_px[moved]
        return refined

    def depth_sampler(self, depth_m: np.ndarray) -> DepthSampler:
        """A :data:`DepthSampler` reading an aligned (H, W) depth image (m, 0 = hole): the median of
        the valid pixels in each ``depth_window_px`` window (NaN without any)."""
        w = self.config.depth_window_px
        h, wd = depth_m.shape
        off = np.arange(w) - w // 2

        def sample(uv_px: np.ndarray) -> np.ndarray:
            c = np.rint(uv_px).astype(np.int64)
            uu = np.clip(c[:, 0, None, None] + off[None, None, :], 0, wd - 1)
            vv = np.clip(c[:, 1, None, None] + off[None, :, None], 0, h - 1)
            return window_depth(depth_m[vv, uu])

        return sample

    @cached_property
    def _plane_points_board(self) -> np.ndarray:
        """(M, 3) points on the pattern where depth is sampled: every half square, inset by a quarter."""
        sq = self.config.square_m
        xs = np.arange(0.25, self.config.squares_x, 0.5) * sq
        ys = np.arange(0.25, self.config.squares_y, 0.5) * sq
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)

    def estimate(self, detection: BoardDetection, depth_at: DepthSampler | None = None) -> BoardPose | None:
        """The board's pose from its detected corners (+ the depth over the pattern, read by
        ``depth_at``, when given and ``use_depth``); None when too few corners agree on one pose or
        the reprojection RMS exceeds ``max_reprojection_px``."""
        cfg, intr = self.config, self.intrinsics
        rays = pixel_rays(intr, detection.uv_px)
        keep = self._consistent_corners(rays[:, :2], detection.p_board_m)
        if keep is None:
            return None
        xy = np.ascontiguousarray(rays[keep, :2])
        X = detection.p_board_m[keep]
        R, t = self._ippe(X, xy)
        depth_points = self._board_depth_points(R, t, depth_at) if cfg.use_depth and depth_at else None
        R, t = self._refine(R, t, X, xy, depth_points)
        p = X @ R.T + t
        f = np.array([intr.fx, intr.fy])
        rms = float(np.sqrt(np.mean(np.sum(((p[:, :2] / p[:, 2:3] - xy) * f) ** 2, axis=1))))
        if not rms <= cfg.max_reprojection_px or np.any(p[:, 2] <= 0.0):
            logger.debug("board pose rejected: reprojection RMS %.2f px", rms)
            return None
        plane_rms, n_depth = float("nan"), 0
        if depth_points is not None:
            plane_rms = float(np.sqrt(np.mean(((depth_points - t) @ R[:, 2]) ** 2)))
            n_depth = len(depth_points)
        return BoardPose(RigidTransform(R, t), len(X), rms, n_depth, plane_rms)

    def _board_depth_points(self, R: np.ndarray, t: np.ndarray, depth_at: DepthSampler) -> np.ndarray | None:
        """(K, 3) camera-frame depth points on the board: the pattern's sample points seen through the
        colour-only pose, their depth read, those off that pose by more than the gate (a hand over
        the board) dropped, then the outliers of a plane fit; None with fewer than 3."""
        p_pred = self._plane_points_board @ R.T + t
        uv = project_points(self.intrinsics, p_pred)
        inside = (
            (p_pred[:, 2] > 0.0)
            & (uv[:, 0] >= 0.0)
            & (uv[:, 0] <= self.intrinsics.width - 1)
            & (uv[:, 1] >= 0.0)
            & (uv[:, 1] <= self.intrinsics.height - 1)
        )
        if inside.sum() < 3:
            return None
        z = np.asarray(depth_at(uv[inside]), dtype=np.float64)
        z_pred = p_pred[inside, 2]
        good = np.isfinite(z) & (np.abs(z - z_pred) < DEPTH_GATE_M + DEPTH_GATE_FRACTION * z_pred)
        if good.sum() < 3:
            return None
        points = pixel_rays(self.intrinsics, uv[inside][good]) * z[good, None]
        _, _, inliers = fit_plane(points, 2.0 * self.config.depth_sigma_m)
        return points[inliers] if inliers.sum() >= 3 else None

    @staticmethod
    def _ippe(X: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Planar PnP (normalised image coordinates): the better of IPPE's two solutions."""
        _, rvecs, tvecs, errs = cv2.solvePnPGeneric(
            np.ascontiguousarray(X),
            np.ascontiguousarray(xy).reshape(-1, 1, 2),
            np.eye(3),
            None,
            flags=cv2.SOLVEPNP_IPPE,
        )
        best = int(np.argmin(np.ravel(errs)))
        return cv2.Rodrigues(rvecs[best])[0], np.asarray(tvecs[best], dtype=np.float64).reshape(3)

    def _consistent_corners(self, xy: np.ndarray, X: np.ndarray) -> np.ndarray | None:
        """Indices of the corners consistent with one planar pose: the worst corner is dropped while
        its reprojection error exceeds ``max(1 px, 4 × median)`` (a corner interpolated under a
        finger, a mis-refined one); None when fewer than ``min_corners`` remain."""
        keep = np.arange(len(X))
        f = np.array([self.intrinsics.fx, self.intrinsics.fy])
        while len(keep) >= self.config.min_corners:
            R, t = self._ippe(X[keep], xy[keep])
            p = X[keep] @ R.T + t
            err = np.linalg.norm((p[:, :2] / p[:, 2:3] - xy[keep]) * f, axis=1)
            worst = int(np.argmax(err))
            if err[worst] <= max(OUTLIER_MIN_PX, OUTLIER_MEDIAN_FACTOR * float(np.median(err))):
                return keep
            keep = np.delete(keep, worst)
        return None

    def _refine(
        self,
        R: np.ndarray,
        t: np.ndarray,
        X: np.ndarray,
        xy: np.ndarray,
        depth_points: np.ndarray | None,
        iterations: int = 10,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Gauss-Newton on ``exp(δ)·T`` (δ = translation, rotation vector): the corners' reprojection
        residuals (pixels / corner_sigma_px) and the depth points' distances from the board plane
        ``n·(q − t)`` with ``n`` = the board's z axis (m / depth_sigma_m)."""
        cfg, intr = self.config, self.intrinsics
        f = np.array([intr.fx, intr.fy]) / cfg.corner_sigma_px
        for _ in range(iterations):
            p = X @ R.T + t
            inv_z = 1.0 / p[:, 2]
            r_img = ((p[:, :2] * inv_z[:, None] - xy) * f).ravel()
            # d(x/z, y/z)/dp, then dp/dδ = [I | −[p]×].
            dproj = np.zeros((len(p), 2, 3))
            dproj[:, 0, 0] = inv_z
            dproj[:, 1, 1] = inv_z
            dproj[:, :, 2] = -p[:, :2] * (inv_z * inv_z)[:, None]
            dp = np.concatenate([np.broadcast_to(np.eye(3), (len(p), 3, 3)), -_skew(p)], axis=2)
            residuals, jacobians = [r_img], [(f[None, :, None] * (dproj @ dp)).reshape(-1, 6)]
            if depth_points is not None:
                n = R[:, 2]
                residuals.append((depth_points - t) @ n / cfg.depth_sigma_m)
                J = np.concatenate(
                    [np.broadcast_to(-n, depth_points.shape), np.cross(n, depth_points)], axis=1
                )
                jacobians.append(J / cfg.depth_sigma_m)
            delta = np.linalg.lstsq(np.concatenate(jacobians), -np.concatenate(residuals), rcond=None)[0]
            dR = cv2.Rodrigues(delta[3:])[0]
            R, t = dR @ R, dR @ t + delta[:3]
            if np.linalg.norm(delta) < 1e-10:
                break
        U, _, Vt = np.linalg.svd(R)
        return U @ Vt, t

    def base_from_board_pose(self, pose: BoardPose) -> RigidTransform:
        """``T_base_cam`` of a board pose: ``T_base_board · T_cam_board⁻¹``."""
        T = self.T_base_board.matrix @ pose.T_cam_board.inverse().matrix
        return RigidTransform(T[:3, :3], T[:3, 3])

    def camera_pose(
        self, color_rgb: np.ndarray, depth_m: np.ndarray | None = None
    ) -> tuple[RigidTransform | None, BoardPose | None]:
        """``T_base_cam`` from one colour image (and its aligned depth), or ``(None, None)``."""
        detection = self.detect(color_rgb)
        if detection is None:
            return None, None
        pose = self.estimate(detection, self.depth_sampler(depth_m) if depth_m is not None else None)
        if pose is None:
            return None, None
        return self.base_from_board_pose(pose), pose


A4_LANDSCAPE_M = (0.297, 0.210)


def board_page(
    config: MarkerConfig, dpi: float = 300.0, page_m: tuple[float, float] = A4_LANDSCAPE_M
) -> tuple[np.ndarray, float]:
    """The page to print, (H, W) uint8: the pattern centred on a ``page_m`` (width, height) sheet,
    its origin corner labelled, a caption with the board's sizes and a 100 mm scale bar to check
    the print. Returns the image and its exact resolution in dots per inch (the nearest to ``dpi``
    that makes a square a whole number of pixels)."""
    px_per_square = max(round(config.square_m / M_PER_INCH * dpi), 8)
    px_per_m = px_per_square / config.square_m
    width_px, height_px = (round(x * px_per_m) for x in page_m)
    pattern = board_texture(config, px_per_square)
    ph, pw = pattern.shape
    if pw > width_px or ph > height_px:
        raise ValueError(
            f"a {config.size_m[0] * 1e3:.0f}×{config.size_m[1] * 1e3:.0f} mm board does not fit a "
            f"{page_m[0] * 1e3:.0f}×{page_m[1] * 1e3:.0f} mm page: use fewer or smaller squares"
        )
    page = np.full((height_px, width_px), 255, dtype=np.uint8)
    x0, y0 = (width_px - pw) // 2, (height_px - ph) // 2
    page[y0 : y0 + ph, x0 : x0 + pw] = pattern
    scale = px_per_m / 4000.0  # Hershey font scale: ≈ 5 mm capitals
    thick = max(1, round(px_per_m * 0.0004))
    caption = (
        f"ChArUco {config.squares_x}x{config.squares_y}  square {config.square_m * 1e3:.1f} mm  marker "
        f"{config.marker_m * 1e3:.1f} mm  {config.dictionary}  - print at 100 % (actual size)"
    )
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(
        page, caption, (x0, max(y0 - int(0.012 * px_per_m), int(0.008 * px_per_m))), font, scale, 0, thick
    )
    cv2.putText(
        page,
        "origin",
        (max(x0 - int(0.022 * px_per_m), 0), y0 - int(0.002 * px_per_m)),
        font,
        0.8 * scale,
        0,
        thick,
    )
    bar_y = y0 + ph + int(0.012 * px_per_m)
    bar_px = round(0.1 * px_per_m)
    if bar_y + int(0.008 * px_per_m) < height_px:
        cv2.rectangle(page, (x0, bar_y), (x0 + bar_px, bar_y + thick * 2), 0, -1)
        for end in (x0, x0 + bar_px):
            cv2.rectangle(page, (end, bar_y - 3 * thick), (end + thick, bar_y + 5 * thick), 0, -1)
        cv2.putText(
            page,
            "100 mm",
            (x0 + bar_px + int(0.004 * px_per_m), bar_y + 4 * thick),
            font,
            0.8 * scale,
            0,
            thick,
        )
    return page, px_per_m * M_PER_INCH


def page_pattern_origin_px(config: MarkerConfig, page: np.ndarray, dpi: float) -> tuple[int, int]:
    """Pixel (column, row) of the pattern's origin corner on a :func:`board_page` image."""
    px_per_square = round(config.square_m / M_PER_INCH * dpi)
    ph, pw = config.squares_y * px_per_square, config.squares_x * px_per_square
    return (page.shape[1] - pw) // 2, (page.shape[0] - ph) // 2
