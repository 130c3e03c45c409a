"""Our reader + alignment against the RealSense SDK's ``rs.align(rs.stream.color)``.

The SDK writes the *depth camera's* z into each colour pixel; ours is the *colour camera's* z (what
deprojecting with the colour intrinsics needs). For a point p_depth = (x, y, z) the two differ by
``z_color − z_depth = R[2,0]·x + R[2,1]·y + (R[2,2] − 1)·z + t_z`` (depth → colour ``R, t``), so
the tests fit ``ours − SDK = a·x + b·y + c`` over the frame and compare ``a, b`` with ``R[2,0],
R[2,1]`` and the residual of the exact model with a bound from measurement. What remains is the
SDK's method: each depth pixel's footprint (corners rounded to whole colour pixels, so
neighbouring footprints overlap by about a pixel) keeps the *nearest* depth of the footprints
covering a colour pixel, and its depth-pixel-centre value; ours refines each colour pixel on
the local surface plane. On a slanted surface the SDK is therefore biased towards the camera.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from realsense_sdk import sdk_aligned_depth

from lerobot_handshadow.camera.lens import pixel_rays
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter
from lerobot_handshadow.types import Intrinsics, RigidTransform


def _z_convention(ours_m: np.ndarray, sdk_m: np.ndarray, color: Intrinsics, d2c: RigidTransform):
    """(fit [a, b, c] of ours − SDK, |residual| of the exact z-convention model, pixels compared)."""
    ok = (ours_m > 0) & (sdk_m > 0)
    v, u = np.nonzero(ok)
    p_color = ours_m[ok][:, None] * pixel_rays(color, np.stack([u, v], axis=-1).astype(np.float64))
    p_depth = (p_color - d2c.t_m) @ d2c.R  # R^T (p - t), row vectors
    x, y, z = p_depth.T
    diff = (ours_m - sdk_m)[ok]
    A = np.stack([x, y, np.ones_like(x)], axis=1)
    fit = np.linalg.lstsq(A, diff, rcond=None)[0]
    R, t = d2c.R, d2c.t_m
    model = R[2, 0] * x + R[2, 1] * y + (R[2, 2] - 1) * z + t[2]
    return fit, np.abs(diff - model), np.abs(diff), int(ok.sum())


def test_real_recording_differs_from_the_sdk_alignment_by_the_z_convention(sdk_bag: Path) -> None:
    """Shared D435 recording (R[2,0] = −0.0129, R[2,1] = −0.00004, t_z = 0.61 mm). Measured:
    fit a = −0.01282, b = −0.00020, c = 2.67 mm; |residual| of the model: median 1.27 mm (the SDK's
    nearest-footprint bias, 1.2 mm at ~1.5 m), 90th percentile 5.7 mm (edges); without the model
    the median |difference| is 4.0 mm. Bounds: ~2x the measured deviations."""
    (sdk,) = sdk_aligned_depth(sdk_bag)
    with open_recording(sdk_bag) as rec:
        ours_m = rec.aligner.align(sdk.depth_raw)  # the depth frame the SDK paired (the later one)
        sdk_m = sdk.aligned_raw * rec.depth_units_m
        fit, residual, raw_diff, n = _z_convention(ours_m, sdk_m, rec.color_intrinsics, rec.depth_to_color)
        R, t = rec.depth_to_color.R, rec.depth_to_color.t_m
    assert n > 0.9 * sdk_m.size
    assert fit[0] == pytest.approx(R[2, 0], abs=3e-4)
    assert fit[1] == pytest.approx(R[2, 1], abs=4e-4)
    assert t[2] < fit[2] < t[2] + 0.005
    assert np.median(residual) < 0.0025
    assert np.percentile(residual, 90) < 0.012
    assert np.median(raw_diff) > 2 * np.median(residual)


# A depth camera and a colour camera 40 mm apart, the colour camera turned by 6° and 3°, at
# different resolutions and focal lengths; the scene is a plane slanted to both.
DEPTH = Intrinsics(200, 150, 150.0, 150.0, 99.3, 75.8, "brown_conrady", (0.0, 0.0, 0.0, 0.0, 0.0))
COLOR = Intrinsics(256, 192, 230.0, 231.0, 128.6, 95.1, "brown_conrady", (0.0, 0.0, 0.0, 0.0, 0.0))
D2C = RigidTransform(cv2.Rodrigues(np.array([0.05, -0.1, 0.02]))[0], np.array([0.040, -0.003, 0.004]))
PLANE_NORMAL = np.array([0.35, -0.2, -1.0]) / np.linalg.norm([0.35, -0.2, -1.0])
PLANE_OFFSET_M = -1.0
"""Plane n · p = offset in the depth camera's frame (1 m from its centre)."""
UNITS_M = 1e-4


def _plane_depth_m(intr: Intrinsics, normal: np.ndarray, offset_m: float) -> np.ndarray:
    """z of the plane ``normal · p = offset_m`` at every pixel of a camera (its own frame)."""
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(np.float64)
    rays = pixel_rays(intr, np.stack([u, v], axis=-1))
    return offset_m / (rays @ normal)


def test_written_bag_with_rotated_extrinsics_and_other_resolutions(tmp_path: Path) -> None:
    """R[2,0] = 0.100, R[2,1] = 0.049: the z-convention term is ±3 cm over the frame (median
    |ours − SDK| 29 mm), so a reader returning the depth camera's z, or applying the extrinsics
    the wrong way round, fails here. Measured: fit a = 0.0991, b = 0.0496 (the SDK's bias varies
    with the plane's slope across the frame); |model residual| median 1.34 mm. Against the truth:
    ours − true colour z: median |.| 0.024 mm, 99th percentile 0.06 mm; SDK − true depth z:
    median −1.34 mm, 5th percentile −3.3 mm, 95th +0.06 mm (nearest of overlapping footprints:
    never farther than one depth pixel's step, never nearer than quantisation). Bounds ~2x."""
    depth_m = _plane_depth_m(DEPTH, PLANE_NORMAL, PLANE_OFFSET_M)
    raw = np.rint(depth_m / UNITS_M).astype(np.uint16)
    normal_c = D2C.R @ PLANE_NORMAL
    true_color_z_m = _plane_depth_m(COLOR, normal_c, PLANE_OFFSET_M + normal_c @ D2C.t_m)
    bag = tmp_path / "rotated.bag"
    with RealSenseBagWriter(bag, COLOR, DEPTH, D2C, UNITS_M, color_fps=30, depth_fps=30) as writer:
        for k in range(3):
            writer.add_depth(k / 30, raw)
            writer.add_color(k / 30, np.full((COLOR.height, COLOR.width, 3), 128, dtype=np.uint8))
    aligned = sdk_aligned_depth(bag)
    assert aligned, "the SDK's pipeline delivered no colour + depth frameset"
    np.testing.assert_array_equal(aligned[0].depth_raw, raw)
    sdk_m = aligned[0].aligned_raw * UNITS_M
    with open_recording(bag) as rec:
        (frame, *_) = list(rec.iter_frames())
    ours_m = frame.depth_m
    fit, residual, raw_diff, n = _z_convention(ours_m, sdk_m, COLOR, D2C)
    assert n > 0.5 * COLOR.width * COLOR.height
    assert fit[0] == pytest.approx(D2C.R[2, 0], abs=2.5e-3)
    assert fit[1] == pytest.approx(D2C.R[2, 1], abs=2.5e-3)
    assert np.median(residual) < 0.0027
    assert np.median(raw_diff) > 10 * np.median(residual)

    inside = (ours_m > 0) & (sdk_m > 0)
    v, u = np.nonzero(inside)
    p_color = true_color_z_m[inside][:, None] * pixel_rays(
        COLOR, np.stack([u, v], axis=-1).astype(np.float64)
    )
    true_depth_z_m = ((p_color - D2C.t_m) @ D2C.R)[:, 2]
    ours_err = np.abs(ours_m - true_color_z_m)[inside]
    assert np.median(ours_err) < 5e-5 and np.percentile(ours_err, 99) < 1.5e-4
    sdk_err = sdk_m[inside] - true_depth_z_m
    one_pixel_step_m = np.abs(np.diff(depth_m, axis=0)).max() + np.abs(np.diff(depth_m, axis=1)).max()
    assert np.percentile(sdk_err, 95) < 1.5e-4
    assert np.percentile(sdk_err, 1) > -one_pixel_step_m
    assert np.median(sdk_err) < -0.0005  # the bias towards the camera is the SDK's, not ours
