"""Our written bags are real RealSense SDK bags: the SDK (``pyrealsense2``) plays them back and
reports what we wrote: frame counts, timestamps, frame numbers, intrinsics, depth scale,
extrinsics and pixels. Our reader reads the same files and agrees with the SDK."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from bag_helpers import BASELINE, SMALL_COLOR, SMALL_DEPTH, depth_frame, write_recording
from realsense_sdk import play_back

from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.recording.bag_writer import DEVICE_NAME, RealSenseBagWriter, rgb_to_yuyv
from lerobot_handshadow.convert.sample.builtin import SampleConfig, write_sample_recording
from lerobot_handshadow.types import Intrinsics, RigidTransform

SDK_MODELS = {
    "brown_conrady": "brown_conrady",
    "inverse_brown_conrady": "inverse_brown_conrady",
    "none": "none",
}
"""Our distortion model name → the SDK's ``rs.distortion`` member name."""


def _assert_stream_matches(sdk_stream, intr: Intrinsics, fps: float, sdk_format: str) -> None:
    assert (sdk_stream.width, sdk_stream.height) == (intr.width, intr.height)
    # The SDK holds intrinsics as float32.
    np.testing.assert_allclose(
        [sdk_stream.fx, sdk_stream.fy, sdk_stream.ppx, sdk_stream.ppy],
        [intr.fx, intr.fy, intr.cx, intr.cy],
        rtol=1e-6,
    )
    assert sdk_stream.model == SDK_MODELS[intr.model]
    np.testing.assert_allclose(sdk_stream.coeffs, (*intr.coeffs, *[0.0] * (5 - len(intr.coeffs))), atol=1e-7)
    assert (sdk_stream.fps, sdk_stream.format) == (round(fps), sdk_format)


def test_the_builtin_sample_plays_back_in_the_sdk(tmp_path: Path) -> None:
    config = SampleConfig(duration_s=0.2)
    bag = tmp_path / "sample.bag"
    truth = write_sample_recording(bag, config)
    sdk = play_back(bag)
    intr = config.intrinsics
    assert sdk.device_name == DEVICE_NAME
    for stream, fmt in ((sdk.color, "rgb8"), (sdk.depth, "z16")):
        _assert_stream_matches(stream, intr, config.fps, fmt)
        assert len(stream.images) == len(truth.t_s) == config.n_frames
        np.testing.assert_allclose(stream.timestamps_ms, truth.t_s * 1e3, atol=1e-6)  # header stamps, ns
        assert stream.frame_numbers == list(range(len(truth.t_s)))
        assert set(stream.domains) == {"hardware_clock"}
    assert sdk.depth_scale_m == pytest.approx(config.depth_units_m, rel=1e-6)
    np.testing.assert_allclose(sdk.R_depth_to_color, np.eye(3), atol=1e-7)
    np.testing.assert_allclose(sdk.t_depth_to_color_m, 0.0, atol=1e-9)
    with open_recording(bag) as rec:
        ours = list(rec.iter_frames(align=False))
    assert len(ours) == len(sdk.color.images)
    for frame, sdk_rgb, sdk_depth in zip(ours, sdk.color.images, sdk.depth.images, strict=True):
        np.testing.assert_array_equal(frame.color_rgb, sdk_rgb)
        np.testing.assert_array_equal(frame.depth_raw, sdk_depth)


@pytest.mark.parametrize(("encoding", "sdk_format"), [("rgb8", "rgb8"), ("bgr8", "bgr8"), ("yuyv", "yuyv")])
def test_written_bags_play_back_with_what_we_wrote(encoding: str, sdk_format: str, tmp_path: Path) -> None:
    """Differing resolutions and rates, distortion, a rotated and shifted colour camera, 0.1 mm
    depth units, jittered capture times, depth before colour and colour before depth."""
    color = Intrinsics(
        96, 72, 90.5, 91.0, 47.7, 36.2, "inverse_brown_conrady", (0.1, -0.2, 1e-3, -2e-3, 0.05)
    )
    depth = Intrinsics(64, 48, 55.1, 55.1, 31.2, 23.9, "brown_conrady", (-0.05, 0.06, 5e-4, -3e-4, -0.02))
    R = cv2.Rodrigues(np.array([0.03, -0.05, 0.02]))[0]
    d2c = RigidTransform(R, np.array([0.0149, -0.0021, 0.0033]))
    rng = np.random.default_rng(1)
    color_t_s = np.arange(6) / 15 + rng.uniform(-2e-3, 2e-3, 6) + 0.25
    depth_t_s = np.arange(12) / 30 + rng.uniform(-2e-3, 2e-3, 12) + 0.24
    rgbs = [rng.integers(0, 256, (color.height, color.width, 3), dtype=np.uint8) for _ in color_t_s]
    raws = [rng.integers(0, 60000, (depth.height, depth.width), dtype=np.uint16) for _ in depth_t_s]
    bag = tmp_path / f"{encoding}.bag"
    with RealSenseBagWriter(
        bag, color, depth, d2c, 1e-4, color_fps=15, depth_fps=30, color_encoding=encoding
    ) as w:
        events = sorted(
            [(t, 0, i) for i, t in enumerate(color_t_s)] + [(t, 1, i) for i, t in enumerate(depth_t_s)]
        )
        for t, stream, i in events:
            if stream == 0:
                w.add_color(float(t), rgbs[i])
            else:
                w.add_depth(float(t), raws[i])
    sdk = play_back(bag)
    _assert_stream_matches(sdk.color, color, 15, sdk_format)
    _assert_stream_matches(sdk.depth, depth, 30, "z16")
    assert sdk.depth_scale_m == pytest.approx(1e-4, rel=1e-6)
    np.testing.assert_allclose(sdk.R_depth_to_color, R, atol=1e-6)  # float32 in the SDK
    np.testing.assert_allclose(sdk.t_depth_to_color_m, d2c.t_m, atol=1e-8)
    np.testing.assert_allclose(sdk.color.timestamps_ms, color_t_s * 1e3, atol=1e-6)
    np.testing.assert_allclose(sdk.depth.timestamps_ms, depth_t_s * 1e3, atol=1e-6)
    assert sdk.color.frame_numbers == list(range(len(color_t_s)))
    assert sdk.depth.frame_numbers == list(range(len(depth_t_s)))
    for sdk_depth, raw in zip(sdk.depth.images, raws, strict=True):
        np.testing.assert_array_equal(sdk_depth, raw)
    for sdk_image, rgb in zip(sdk.color.images, rgbs, strict=True):
        expected = {"rgb8": rgb, "bgr8": rgb[..., ::-1], "yuyv": rgb_to_yuyv(rgb)}[encoding]
        np.testing.assert_array_equal(sdk_image.view(np.uint8).reshape(expected.shape), expected)
    with open_recording(bag) as rec:
        assert rec.color_intrinsics == color and rec.depth_intrinsics == depth
        np.testing.assert_allclose(rec.depth_to_color.R, sdk.R_depth_to_color, atol=1e-6)
        np.testing.assert_allclose(rec.depth_to_color.t_m, sdk.t_depth_to_color_m, atol=1e-8)
        assert rec.depth_units_m == pytest.approx(sdk.depth_scale_m, rel=1e-7)
        frames = list(rec.iter_frames(fps=15, align=False))
    # Our timeline re-times to k / fps from the first colour frame; the capture times are the SDK's.
    np.testing.assert_allclose(
        [f.t_color_s for f in frames],
        (np.asarray(sdk.color.timestamps_ms) - sdk.color.timestamps_ms[0]) * 1e-3,
        atol=1e-9,
    )
    if encoding != "yuyv":  # yuyv: the SDK hands out the raw YUYV bytes, compared above
        for frame, sdk_image in zip(frames, sdk.color.images, strict=True):
            rgb = sdk_image if encoding == "rgb8" else sdk_image[..., ::-1]
            np.testing.assert_array_equal(frame.color_rgb, rgb)


def test_the_real_sdk_recording_reads_the_same_in_the_sdk_and_ours(sdk_bag: Path) -> None:
    """Shared real D435 recording: the same intrinsics, depth scale, extrinsics and pixels."""
    sdk = play_back(sdk_bag)
    with open_recording(sdk_bag) as rec:
        _assert_stream_matches(sdk.color, rec.color_intrinsics, rec.color_fps, "rgb8")
        _assert_stream_matches(sdk.depth, rec.depth_intrinsics, rec.depth_fps, "z16")
        assert rec.depth_units_m == pytest.approx(sdk.depth_scale_m, rel=1e-7)
        np.testing.assert_allclose(rec.depth_to_color.R, sdk.R_depth_to_color, atol=1e-6)
        np.testing.assert_allclose(rec.depth_to_color.t_m, sdk.t_depth_to_color_m, atol=1e-8)
        (frame,) = list(rec.iter_frames(align=False))
    assert (
        (len(sdk.color.images), len(sdk.depth.images)) == (rec.n_color_frames, rec.n_depth_frames) == (1, 2)
    )
    np.testing.assert_array_equal(frame.color_rgb, sdk.color.images[0])
    # Ours pairs the depth frame nearest in capture time (the first, 101.6 ms from the colour frame).
    nearest = int(np.argmin(np.abs(np.asarray(sdk.depth.timestamps_ms) - sdk.color.timestamps_ms[0])))
    np.testing.assert_array_equal(frame.depth_raw, sdk.depth.images[nearest])
    assert frame.t_depth_s == pytest.approx(
        (sdk.depth.timestamps_ms[nearest] - sdk.color.timestamps_ms[0]) * 1e-3
    )


def test_the_reader_tests_recordings_play_back(tmp_path: Path) -> None:
    """The helper every reader test writes with (bag_helpers.write_recording): drops, jitter, yuyv."""
    color_t = [0.0, 0.034, 0.066, 0.134, 0.166]  # one frame missing, 1 ms jitter
    depth_t = [0.001, 0.033, 0.067, 0.1, 0.133, 0.167]
    bag = write_recording(tmp_path / "helper.bag", color_t, depth_t, color_encoding="yuyv")
    sdk = play_back(bag)
    np.testing.assert_allclose(sdk.color.timestamps_ms, np.array(color_t) * 1e3, atol=1e-6)
    np.testing.assert_allclose(sdk.depth.timestamps_ms, np.array(depth_t) * 1e3, atol=1e-6)
    assert (sdk.color.format, sdk.color.width, sdk.depth.width) == (
        "yuyv",
        SMALL_COLOR.width,
        SMALL_DEPTH.width,
    )
    for j, image in enumerate(sdk.depth.images):
        np.testing.assert_array_equal(image, depth_frame(j))
    np.testing.assert_allclose(sdk.t_depth_to_color_m, BASELINE.t_m, atol=1e-9)
