"""Reading RealSense SDK recordings: the real SDK bag, and bags from our SDK-layout writer."""

from __future__ import annotations

import logging
import tracemalloc
from pathlib import Path

import cv2
import numpy as np
import pytest
from bag_helpers import (
    BASELINE,
    SMALL_COLOR,
    SMALL_DEPTH,
    color_frame,
    copy_bag,
    depth_frame,
    frame_index,
    write_recording,
)
from rosbags.rosbag1 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lerobot_handshadow.convert.align import DepthAligner
from lerobot_handshadow.convert.bag_reader import open_recording
from lerobot_handshadow.convert.bag_writer import RealSenseBagWriter
from lerobot_handshadow.types import Intrinsics, RigidTransform

# ---------------------------------------------------------------------------- the real SDK bag


def test_real_bag_intrinsics_units_and_streams(sdk_bag: Path) -> None:
    with open_recording(sdk_bag) as rec:
        c, d = rec.color_intrinsics, rec.depth_intrinsics
        assert (c.width, c.height, d.width, d.height) == (640, 480, 640, 480)
        np.testing.assert_allclose([c.fx, c.fy, c.cx, c.cy], [613.20, 613.42, 319.94, 239.18], atol=0.01)
        np.testing.assert_allclose([d.fx, d.fy, d.cx, d.cy], [390.43, 390.43, 331.39, 242.19], atol=0.01)
        assert d.fx == d.fy
        assert c.model == d.model == "brown_conrady" and not c.has_distortion
        assert rec.depth_units_m == pytest.approx(0.001, rel=1e-6)
        assert rec.file_version == 3
        assert rec.color_encoding == "rgb8"
        assert (rec.n_color_frames, rec.n_depth_frames) == (1, 2)
        assert rec.color_fps == rec.depth_fps == 6.0
        # D435: the colour camera sits ~15 mm from the depth (left IR) camera, nearly parallel.
        assert 0.012 < np.linalg.norm(rec.depth_to_color.t_m) < 0.018
        angle = np.arccos(np.clip((np.trace(rec.depth_to_color.R) - 1) / 2, -1, 1))
        assert np.degrees(angle) < 2.0


def test_real_bag_depth_statistics_and_alignment(sdk_bag: Path) -> None:
    with open_recording(sdk_bag) as rec:
        (frame,) = list(rec.iter_frames())
    raw = frame.depth_raw
    assert raw is not None and raw.shape == (480, 640) and raw.dtype == np.uint16
    valid = raw > 0
    assert valid.mean() == pytest.approx(0.93, abs=0.01)
    assert np.median(raw[valid]) * 0.001 == pytest.approx(1.47, abs=0.01)
    assert frame.color_rgb.shape == (480, 640, 3) and frame.color_rgb.dtype == np.uint8
    aligned = frame.depth_m
    assert aligned is not None and aligned.shape == frame.color_rgb.shape[:2] and aligned.dtype == np.float32
    assert 0.85 < (aligned > 0).mean() <= 1.0
    assert aligned.max() <= 5.0 + 1e-6


def _edge_agreement(rgb: np.ndarray, depth_m: np.ndarray) -> float:
    """Correlation of colour-image edges with aligned-depth edges (where depth exists)."""
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float32)
    color_edges = np.hypot(cv2.Sobel(gray, cv2.CV_32F, 1, 0), cv2.Sobel(gray, cv2.CV_32F, 0, 1))
    log_depth = np.log(np.where(depth_m > 0, depth_m, 1.0)).astype(np.float32)
    depth_edges = np.clip(
        np.hypot(cv2.Sobel(log_depth, cv2.CV_32F, 1, 0), cv2.Sobel(log_depth, cv2.CV_32F, 0, 1)), 0, 1
    )
    mask = cv2.erode((depth_m > 0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    return float(np.corrcoef(color_edges[mask], depth_edges[mask])[0, 1])


def test_real_bag_extrinsics_direction_puts_depth_edges_on_colour_edges(sdk_bag: Path) -> None:
    """The tf topics map depth → colour: inverting them (or ignoring them) misaligns the edges."""
    with open_recording(sdk_bag) as rec:
        (frame,) = list(rec.iter_frames(align=False))
        assert frame.depth_m is None and frame.depth_raw is not None
        scores = {
            name: _edge_agreement(
                frame.color_rgb,
                DepthAligner(rec.depth_intrinsics, rec.color_intrinsics, T, 0.001).align(frame.depth_raw),
            )
            for name, T in (
                ("read", rec.depth_to_color),
                ("inverted", rec.depth_to_color.inverse()),
                ("identity", RigidTransform.identity()),
            )
        }
    assert scores["read"] > 1.5 * max(scores["inverted"], scores["identity"]), scores


def _header_stamps_s(path: Path, topic: str) -> list[float]:
    typestore = get_typestore(Stores.EMPTY)
    with Reader(path) as reader:
        for conn in reader.connections:
            typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        conn = next(c for c in reader.connections if c.topic == topic)
        stamps = []
        for _, _, raw in reader.messages(connections=[conn]):
            stamp = typestore.deserialize_ros1(raw, conn.msgtype).header.stamp
            stamps.append(stamp.sec + stamp.nanosec * 1e-9)
    return stamps


def test_real_bag_pairs_the_depth_frame_nearest_in_capture_time(sdk_bag: Path) -> None:
    (t_color,) = _header_stamps_s(sdk_bag, "/device_0/sensor_1/Color_0/image/data")
    t_depths = _header_stamps_s(sdk_bag, "/device_0/sensor_0/Depth_0/image/data")
    nearest = int(np.argmin(np.abs(np.array(t_depths) - t_color)))
    with open_recording(sdk_bag) as rec:
        (frame,) = list(rec.iter_frames(align=False))
        report = rec.last_report
    assert frame.t_s == 0.0 and frame.t_color_s == 0.0
    assert frame.t_depth_s == pytest.approx(t_depths[nearest] - t_color, abs=1e-6)
    assert report is not None and report.n_output_frames == 1
    assert report.max_depth_offset_s == pytest.approx(abs(t_depths[nearest] - t_color), abs=1e-6)


def test_writer_reproduces_the_sdk_layout(sdk_bag: Path, tmp_path: Path) -> None:
    """Every topic our writer emits exists in the SDK's recording, with the same type and hash."""
    ours = write_recording(tmp_path / "ours.bag", [0.0], [0.0])
    with Reader(sdk_bag) as sdk, Reader(ours) as mine:
        sdk_topics = {c.topic: (c.msgtype, c.digest) for c in sdk.connections}
        my_topics = {c.topic: (c.msgtype, c.digest) for c in mine.connections}
    assert set(my_topics) <= set(sdk_topics), set(my_topics) - set(sdk_topics)
    for topic, (msgtype, digest) in my_topics.items():
        assert sdk_topics[topic] == (msgtype, digest), topic
    assert "/file_version" in my_topics and "/device_0/sensor_0/option/Depth Units/value" in my_topics


# ---------------------------------------------------------------------- synthetic recordings


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "yuyv"])
def test_round_trip_of_streams_intrinsics_extrinsics_and_units(encoding: str, tmp_path: Path) -> None:
    color = Intrinsics(64, 48, 60.5, 61.0, 31.7, 24.2, "brown_conrady", (-0.05, 0.06, 5e-4, -3e-4, -0.02))
    depth = Intrinsics(40, 30, 35.1, 35.1, 20.2, 15.3, "none")
    R = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
    d2c = RigidTransform(R, np.array([0.0149, -0.0002, 0.0003]))
    rng = np.random.default_rng(0)
    u, v = np.meshgrid(np.linspace(0, 1, color.width), np.linspace(0, 1, color.height))
    rgb = np.stack([40 + 180 * u, 200 - 120 * v, 60 + 90 * u * v], axis=-1).astype(np.uint8)  # smooth
    raw = rng.integers(0, 4000, (depth.height, depth.width), dtype=np.uint16)
    path = tmp_path / f"{encoding}.bag"
    with RealSenseBagWriter(
        path, color, depth, d2c, 1e-4, color_fps=15, depth_fps=30, color_encoding=encoding
    ) as w:
        w.add_depth(0.5, raw)
        w.add_color(0.51, rgb)
    with open_recording(path) as rec:
        assert rec.color_intrinsics == color and rec.depth_intrinsics == depth
        np.testing.assert_allclose(rec.depth_to_color.R, R, atol=1e-9)
        np.testing.assert_allclose(rec.depth_to_color.t_m, d2c.t_m, atol=1e-12)
        assert rec.depth_units_m == pytest.approx(1e-4, rel=1e-6)  # stored as float32, like the SDK
        assert (rec.color_fps, rec.depth_fps, rec.color_encoding) == (15.0, 30.0, encoding)
        (frame,) = list(rec.iter_frames(align=False))
    np.testing.assert_array_equal(frame.depth_raw, raw)
    assert frame.color_rgb.flags.writeable and frame.depth_raw.flags.writeable
    if encoding == "yuyv":  # 4:2:2 chroma subsampling and 8-bit Y'CbCr are lossy
        assert np.abs(frame.color_rgb.astype(int) - rgb).mean() < 2.0
        assert np.abs(frame.color_rgb.astype(int) - rgb).max() <= 6
    else:
        np.testing.assert_array_equal(frame.color_rgb, rgb)


def test_streams_are_found_by_topic_and_stream_info_not_sensor_number(tmp_path: Path) -> None:
    src = write_recording(tmp_path / "src.bag", [0.0, 1 / 30], [0.0, 1 / 30])
    renamed = copy_bag(
        src,
        tmp_path / "renamed.bag",
        lambda topic: topic.replace("/sensor_1/", "/sensor_7/").replace("/sensor_0/", "/sensor_3/"),
    )
    with open_recording(renamed) as rec:
        assert rec.color_intrinsics == SMALL_COLOR and rec.depth_intrinsics == SMALL_DEPTH
        assert rec.depth_units_m == pytest.approx(0.001)
        frames = list(rec.iter_frames(align=False))
    assert [frame_index(f.color_rgb) for f in frames] == [0, 1]
    np.testing.assert_array_equal(frames[1].depth_raw, depth_frame(1))


def test_missing_depth_units_and_extrinsics_fall_back_with_warnings(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    src = write_recording(tmp_path / "src.bag", [0.0], [0.0])
    bare = copy_bag(src, tmp_path / "bare.bag", lambda t: None if "Depth Units" in t or "/tf/" in t else t)
    with caplog.at_level(logging.WARNING), open_recording(bare) as rec:
        assert rec.depth_units_m == 0.001
        np.testing.assert_array_equal(rec.depth_to_color.matrix, np.eye(4))
    assert "Depth Units" in caplog.text and "assuming depth units of 0.001 m" in caplog.text
    assert "no extrinsics topic" in caplog.text


def test_frames_on_the_timeline_with_and_without_depth(tmp_path: Path) -> None:
    times = np.arange(13) / 30
    path = write_recording(tmp_path / "r.bag", times, times + 0.004)
    with open_recording(path) as rec:
        assert rec.n_color_frames == rec.n_depth_frames == 13
        assert rec.duration_s == pytest.approx(12 / 30)
        full = list(rec.iter_frames())
        colour_only = list(rec.iter_frames(with_depth=False))
        half_rate = list(rec.iter_frames(fps=15, align=False))
    assert [f.t_s for f in full] == [k / 30 for k in range(13)]
    assert [frame_index(f.color_rgb) for f in full] == list(range(13))
    for f in full:
        assert f.depth_m is not None and f.depth_m.shape == (SMALL_COLOR.height, SMALL_COLOR.width)
        assert f.depth_raw is not None and int(f.depth_raw[0, 0]) == 1000 + f.index
        assert f.t_depth_s - f.t_color_s == pytest.approx(0.004, abs=1e-6)
        valid = f.depth_m[f.depth_m > 0]
        assert valid.size > 0.8 * f.depth_m.size
        np.testing.assert_allclose(valid, 1.0 + 0.001 * f.index, atol=1e-5)  # a fronto-parallel wall
    assert all(f.depth_m is None and f.depth_raw is None and np.isnan(f.t_depth_s) for f in colour_only)
    assert [frame_index(f.color_rgb) for f in colour_only] == list(range(13))
    assert [f.t_s for f in half_rate] == [k / 15 for k in range(7)]
    assert [frame_index(f.color_rgb) for f in half_rate] == [0, 2, 4, 6, 8, 10, 12]


def test_iteration_memory_is_flat_in_recording_length(tmp_path: Path) -> None:
    """tracemalloc peak while iterating a recording and one 4x as long is about the same."""
    peaks = []
    for n in (25, 100):
        times = np.arange(n) / 30
        path = write_recording(tmp_path / f"r{n}.bag", times, times)
        with open_recording(path) as rec:
            rec.aligner  # noqa: B018 - built before measuring: its ray tables do not depend on length
            tracemalloc.start()
            count = sum(1 for _ in rec.iter_frames())
            peaks.append(tracemalloc.get_traced_memory()[1])
            tracemalloc.stop()
        assert count == n
    frame_bytes = SMALL_COLOR.width * SMALL_COLOR.height * 3 + SMALL_DEPTH.width * SMALL_DEPTH.height * 2
    assert peaks[1] < 1.3 * peaks[0], peaks
    assert peaks[1] < 100 * frame_bytes, (peaks, 100 * frame_bytes)  # less than holding the recording


def test_roi_alignment_through_the_recording_aligner(tmp_path: Path) -> None:
    path = write_recording(tmp_path / "r.bag", [0.0], [0.0])
    with open_recording(path) as rec:
        (frame,) = list(rec.iter_frames(align=False))
        assert frame.depth_raw is not None
        roi = (40, 30, 100, 90)
        part = rec.aligner.align(frame.depth_raw, roi)
        full = rec.aligner.align(frame.depth_raw)
    np.testing.assert_array_equal(part[30:90, 40:100], full[30:90, 40:100])
    assert np.count_nonzero(part) == np.count_nonzero(part[30:90, 40:100]) > 0


def test_writer_streams_and_validates(tmp_path: Path) -> None:
    path = tmp_path / "w.bag"
    with RealSenseBagWriter(path, SMALL_COLOR, SMALL_DEPTH, BASELINE, 0.001) as writer:
        with pytest.raises(ValueError, match=r"\(120, 160, 3\) uint8"):
            writer.add_color(0.0, np.zeros((10, 10, 3), np.uint8))
        with pytest.raises(ValueError, match=r"\(96, 128\) uint16"):
            writer.add_depth(0.0, np.zeros((96, 128), np.float32))
        with pytest.raises(ValueError, match="≥ 0"):
            writer.add_color(-1.0, color_frame(0))
        writer.add_color(0.0, color_frame(0))
    with pytest.raises(FileExistsError, match=str(path)):
        RealSenseBagWriter(path, SMALL_COLOR, SMALL_DEPTH, BASELINE, 0.001).__enter__()
    with pytest.raises(ValueError, match="even image width"):
        RealSenseBagWriter(
            tmp_path / "odd.bag",
            Intrinsics(161, 120, 150, 150, 80, 60),
            SMALL_DEPTH,
            BASELINE,
            1e-3,
            color_encoding="yuyv",
        )
