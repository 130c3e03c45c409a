"""Pixel landmarks + aligned depth → 3-D points in the colour camera's optical frame.

Per landmark (vectorised over all 21): the depth is the median of the valid pixels (0.1–5 m by
default) in a ``window_px``-wide square around the landmark's pixel, not a single pixel; if exactly
one of thumb MCP (2) / index MCP (5) has no valid depth it takes the other's (the paper's rule);
a hand with fewer than ``min_valid_fraction`` valid landmarks is rejected. The pixel is undistorted
before back-projection when the stream declares a distortion model (RealSense / ROS conventions:
``brown_conrady`` / ``plumb_bob`` are OpenCV's forward model; ``inverse_brown_conrady`` and
``modified_brown_conrady`` librealsense's variant with tangential terms on the radially distorted
point; ``kannala_brandt4`` fisheye). ``p_cam_m = depth · (x, y, 1)`` with ``(x, y)`` the undistorted
normalised image coordinates; ``uv_px`` has its origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays
from lerobot_handshadow.types import NUM_LANDMARKS, Intrinsics

THUMB_MCP, INDEX_MCP = 2, 5
@dataclass(frozen=True)
class DeprojectConfig:
    """Depth sampling and validity rules."""

    window_px: int = 5
    """Side of the square pixel window whose valid depths are medianed (odd; 1 = single pixel)."""
    min_depth_m: float = 0.1
    max_depth_m: float = 5.0
    """Depths outside [min_depth_m, max_depth_m] (and 0 = no measurement) are invalid."""
    min_valid_fraction: float = 0.5
    """A hand is rejected when fewer than this fraction of its 21 landmarks have valid depth."""
    mcp_fallback: bool = True
    """If exactly one of thumb MCP / index MCP lacks depth it takes the other's."""
    undistort_iterations: int = 20
    """Fixed-point iterations inverting the lens model (converges to < 1e-9 px for RealSense lenses)."""

    def __post_init__(self) -> None:
        if self.window_px < 1 or self.window_px % 2 == 0:
            raise ValueError(f"DeprojectConfig.window_px must be positive and odd, got {self.window_px}")
        if not 0.0 < self.min_depth_m < self.max_depth_m:
            raise ValueError(
                f"DeprojectConfig needs 0 < min_depth_m < max_depth_m, got {self.min_depth_m} and "
                f"{self.max_depth_m}"
            )


class DeprojectedHand(NamedTuple):
    p_cam_m: np.ndarray
    """(21, 3) points in the camera optical frame (m), NaN where ``valid`` is False."""
    valid: np.ndarray
    """(21,) landmark has a depth (after the MCP fallback)."""
    accepted: bool
    """The hand passes the valid-fraction rule."""


@functools.cache
def _window_offsets(window_px: int) -> tuple[np.ndarray, np.ndarray]:
    half = window_px // 2
    dv, du = np.mgrid[-half : half + 1, -half : half + 1]
    return du.ravel(), dv.ravel()


def window_median(windows_m: np.ndarray, config: DeprojectConfig = DeprojectConfig()) -> np.ndarray:
    """(N,) median of the valid depths (m) of each window ``windows_m`` (N, w²); NaN where none is."""
    ok = (windows_m >= config.min_depth_m) & (windows_m <= config.max_depth_m)  # NaN compares False
    count = ok.sum(axis=1)
    ordered = np.sort(np.where(ok, windows_m, np.inf), axis=1)
    rows = np.arange(len(ordered))
    median = 0.5 * (ordered[rows, np.maximum(count - 1, 0) // 2] + ordered[rows, count // 2])
    return np.where(count > 0, median, np.nan)


def sample_depth(
    uv_px: np.ndarray, depth_m: np.ndarray, config: DeprojectConfig = DeprojectConfig()
) -> np.ndarray:
    """(N,) robust depth (m) at pixels ``uv_px`` (N, 2) of the depth image ``depth_m`` (H, W): the
    :func:`window_median` of the window, NaN where it holds none (or the pixel is NaN / outside)."""
    H, W = depth_m.shape
    center = np.rint(uv_px)
    center[~np.isfinite(center).all(axis=1)] = -1e6
    center = center.astype(np.int64)
    du, dv = _window_offsets(config.window_px)
    uu, vv = center[:, :1] + du, center[:, 1:] + dv  # (N, w²)
    d = depth_m.take(vv * W + uu, mode="clip")
    half = config.window_px // 2
    if center.min() < half or center[:, 0].max() >= W - half or center[:, 1].max() >= H - half:
        d = np.where((uu >= 0) & (uu < W) & (vv >= 0) & (vv < H), d, 0.0)  # a window pokes out
    return window_median(d, config)


def deproject_landmarks(
    uv_px: np.ndarray, depth_m: np.ndarray, intr: Intrinsics, config: DeprojectConfig = DeprojectConfig()
) -> DeprojectedHand:
    """21 landmarks ``uv_px`` (21, 2) (NaN = missing) with colour-aligned depth (metres, 0 = no data)
    → camera-frame points, validity and acceptance. ``depth_m``: the (H, W) depth image, or the
    (21, w, w) windows around the landmarks (``DepthAligner.align_window_stack``, w = ``window_px``)."""
    uv_px = np.asarray(uv_px, dtype=np.float64)
    if uv_px.shape != (NUM_LANDMARKS, 2):
        raise ValueError(f"uv_px must have shape (21, 2), got {uv_px.shape}")
    w = config.window_px
    if depth_m.shape == (NUM_LANDMARKS, w, w):
        z = window_median(depth_m.reshape(NUM_LANDMARKS, w * w), config)
    elif depth_m.shape == (intr.height, intr.width):
        z = sample_depth(uv_px, depth_m, config)
    else:
        raise ValueError(
            f"depth_m must be the colour-aligned depth image (H, W) = ({intr.height}, {intr.width}) or "
            f"the landmark windows (21, {w}, {w}), in metres; got shape {depth_m.shape}"
        )
    valid = np.isfinite(z)
    if config.mcp_fallback and valid[THUMB_MCP] != valid[INDEX_MCP]:
        missing, donor = (THUMB_MCP, INDEX_MCP) if valid[INDEX_MCP] else (INDEX_MCP, THUMB_MCP)
        if np.isfinite(uv_px[missing]).all():
            z[missing], valid[missing] = z[donor], True
    xy = pixel_rays(intr, uv_px, config.undistort_iterations)[:, :2]
    p_cam_m = np.concatenate([xy * z[:, None], z[:, None]], axis=1)
    p_cam_m[~valid] = np.nan
    accepted = bool(valid.sum() >= math.ceil(config.min_valid_fraction * NUM_LANDMARKS - 1e-9))
    return DeprojectedHand(p_cam_m=p_cam_m, valid=valid, accepted=accepted)
