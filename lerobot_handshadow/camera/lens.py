"""Camera lens models: pixels ↔ normalised image coordinates ↔ rays, for every stream.

Conventions (RealSense / ROS names, librealsense's ``rsutil.h``): ``brown_conrady`` / ``plumb_bob``
are OpenCV's radial-tangential forward model; ``inverse_brown_conrady`` / ``modified_brown_conrady``
librealsense's variant with the tangential terms on the radially distorted point;
``kannala_brandt4`` the fisheye model (θ-polynomial). ``distort_normalized`` is the projection
(3-D → pixel) model, ``undistort_normalized`` its numerical inverse. Pixel coordinates: ``u``
right, ``v`` down, origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import numpy as np

from lerobot_handshadow.types import Intrinsics

BROWN_CONRADY_MODELS = ("brown_conrady", "plumb_bob")
"""OpenCV's radial-tangential model (tangential terms on the undistorted coordinates)."""
MODIFIED_BROWN_CONRADY_MODELS = ("modified_brown_conrady", "inverse_brown_conrady")
"""librealsense's variant: tangential terms on the radially distorted coordinates."""
FISHEYE_MODELS = ("kannala_brandt4",)
SUPPORTED_DISTORTION_MODELS = ("none", *BROWN_CONRADY_MODELS, *MODIFIED_BROWN_CONRADY_MODELS, *FISHEYE_MODELS)


def check_model(intr: Intrinsics, role: str = "") -> None:
    """Raise for a distortion model this module does not implement (whatever its coefficients)."""
    if intr.model not in SUPPORTED_DISTORTION_MODELS:
        stream = f" of the {role} stream" if role else ""
        raise ValueError(
            f"unsupported distortion model {intr.model!r}{stream} (coefficients {intr.coeffs}); "
            f"expected one of {SUPPORTED_DISTORTION_MODELS}"
        )


def distort_normalized(intr: Intrinsics, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply the stream's projection distortion to normalised image coordinates ``(X/Z, Y/Z)``."""
    check_model(intr)
    if not intr.has_distortion:
        return x, y
    coeffs = (*(float(c) for c in intr.coeffs), 0.0, 0.0, 0.0, 0.0, 0.0)
    if intr.model in FISHEYE_MODELS:
        k1, k2, k3, k4 = coeffs[:4]
        r = np.hypot(x, y)
        theta = np.arctan(r)
        t2 = theta * theta
        rd = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
        scale = np.where(r > 1e-9, rd / np.maximum(r, 1e-9), 1.0)
        return x * scale, y * scale
    k1, k2, p1, p2, k3 = coeffs[:5]
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    if intr.model in MODIFIED_BROWN_CONRADY_MODELS:
        x, y = x * radial, y * radial
        return x + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y + 2 * p2 * x * y + p1 * (r2 + 2 * y * y)
    return (
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
        y * radial + 2 * p2 * x * y + p1 * (r2 + 2 * y * y),
    )


def undistort_normalized(
    intr: Intrinsics, x_d: np.ndarray, y_d: np.ndarray, iterations: int = 20
) -> tuple[np.ndarray, np.ndarray]:
    """Invert :func:`distort_normalized`: Newton on θ for fisheye, fixed-point iteration otherwise
    (RealSense lenses are mild)."""
    check_model(intr)
    if not intr.has_distortion:
        return x_d, y_d
    if intr.model in FISHEYE_MODELS:
        k1, k2, k3, k4 = (*(float(c) for c in intr.coeffs), 0.0, 0.0, 0.0, 0.0)[:4]
        rd = np.maximum(np.hypot(x_d, y_d), 1e-12)
        theta = rd.copy()
        for _ in range(iterations):  # θ(1 + k1θ² + …) = rd
            t2 = theta * theta
            f = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))) - rd
            df = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + 9 * t2 * k4)))
            theta = theta - f / df
        scale = np.tan(theta) / rd
        return x_d * scale, y_d * scale
    x, y = x_d.copy(), y_d.copy()
    for _ in range(iterations):  # x ← x + (x_d − distort(x))
        xx, yy = distort_normalized(intr, x, y)
        x, y = x + (x_d - xx), y + (y_d - yy)
    return x, y


def pixel_rays(intr: Intrinsics, uv_px: np.ndarray, iterations: int = 20) -> np.ndarray:
    """(..., 2) pixel coordinates → (..., 3) rays ``(x, y, 1)`` in the stream's optical frame."""
    uv_px = np.asarray(uv_px, dtype=np.float64)
    x_d = (uv_px[..., 0] - intr.cx) / intr.fx
    y_d = (uv_px[..., 1] - intr.cy) / intr.fy
    x, y = undistort_normalized(intr, x_d, y_d, iterations)
    return np.stack([x, y, np.ones_like(x)], axis=-1)


def project_points(intr: Intrinsics, p_m: np.ndarray) -> np.ndarray:
    """(..., 3) points in the stream's optical frame (m, z > 0) → (..., 2) pixel coordinates."""
    p_m = np.asarray(p_m, dtype=np.float64)
    z = p_m[..., 2]
    x, y = distort_normalized(intr, p_m[..., 0] / z, p_m[..., 1] / z)
    return np.stack([x * intr.fx + intr.cx, y * intr.fy + intr.cy], axis=-1)
