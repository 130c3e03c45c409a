"""A flat print (e.g. the marker board's page) photographed through a real lens model.

Each pixel's ray is undistorted with the camera's own model (``camera.lens.pixel_rays``: OpenCV's
Brown-Conrady, librealsense's modified variant or Kannala-Brandt), intersected with the print's
plane and the page image sampled there (``supersample``² rays per pixel: pixel-area integration),
then the sensor's blur and seeded noise are added. Exact depth of the plane comes with it.
Frames: the print's ``T_cam_print`` maps print coordinates (x along the image's columns, y down its
rows, z into the paper; metres, origin at pixel [0, 0]'s outer corner) to the camera frame.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_handshadow.camera.lens import pixel_rays
from lerobot_handshadow.types import Intrinsics, RigidTransform


@dataclass(frozen=True)
class PrintViewConfig:
    """How the print looks to the sensor."""

    paper: float = 0.85
    """Paper brightness (0…1 of full scale)."""
    ink: float = 0.07
    background: float = 0.35
    """Brightness around the page."""
    supersample: int = 3
    blur_sigma_px: float = 0.8
    noise_std: float = 2.0
    """Gaussian noise on 8-bit values."""
    seed: int = 0


@functools.lru_cache(maxsize=2)
def _subpixel_rays(intrinsics: Intrinsics, k: int) -> np.ndarray:
    """(H·W·k², 3) rays ``(x, y, 1)`` through ``k × k`` points per pixel (the lens undone), cached:
    undistorting them is most of a render's cost and the same for every view of one camera."""
    h, w = intrinsics.height, intrinsics.width
    sub = (np.arange(k) + 0.5) / k - 0.5
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    shape = (h, w, k, k)
    uu = np.broadcast_to(u[..., None, None] + sub[None, None, None, :], shape)
    vv = np.broadcast_to(v[..., None, None] + sub[None, None, :, None], shape)
    rays = pixel_rays(intrinsics, np.stack([uu, vv], axis=-1).reshape(-1, 2))
    rays.setflags(write=False)
    return rays


def render_print(
    page: np.ndarray,
    px_per_m: float,
    T_cam_print: RigidTransform,
    intrinsics: Intrinsics,
    config: PrintViewConfig = PrintViewConfig(),
) -> tuple[np.ndarray, np.ndarray]:
    """The (H, W, 3) uint8 RGB image and (H, W) float32 depth (m, 0 = off the page) of ``page``
    ((h, w) uint8, ``px_per_m`` pixels per metre: its true print scale) at ``T_cam_print``."""
    h, w = intrinsics.height, intrinsics.width
    k = config.supersample
    rays = _subpixel_rays(intrinsics, k)
    R, t = T_cam_print.R, T_cam_print.t_m
    n = R[:, 2]
    d = float(n @ t)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = d / (rays @ n)
    points = rays * s[:, None]
    local = (points - t) @ R  # print coordinates (m)
    col = local[:, 0] * px_per_m
    row = local[:, 1] * px_per_m
    on_page = (s > 0) & (col >= 0) & (col < page.shape[1]) & (row >= 0) & (row < page.shape[0])
    value = np.full(len(rays), config.background)
    ci = np.clip(col[on_page].astype(np.int64), 0, page.shape[1] - 1)
    ri = np.clip(row[on_page].astype(np.int64), 0, page.shape[0] - 1)
    value[on_page] = config.ink + (config.paper - config.ink) * page[ri, ci] / 255.0
    grey = value.reshape(h, w, k * k).mean(axis=2) * 255.0
    if config.blur_sigma_px > 0:
        grey = cv2.GaussianBlur(grey, (0, 0), config.blur_sigma_px)
    grey += np.random.default_rng(config.seed).normal(0.0, config.noise_std, grey.shape)
    image = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    centre = rays.reshape(h, w, k * k, 3)[:, :, (k * k) // 2]
    centre_s = s.reshape(h, w, k * k)[:, :, (k * k) // 2]
    centre_on = on_page.reshape(h, w, k * k)[:, :, (k * k) // 2]
    depth = np.where(centre_on, centre_s * centre[..., 2], 0.0).astype(np.float32)
    return np.repeat(image[..., None], 3, axis=2), depth
