"""ROS 2 bags (sqlite3 and MCAP, written by rosbags' own rosbag2 writer) as realsense-ros records
them, through the same reader interface as RealSense .bag files."""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
import pytest
from rgbd_sources import NS, write_ros2_recording

from lerobot_handshadow.convert.recording.base import RecordingError
from lerobot_handshadow.convert.recording.rosbag2_reader import Rosbag2Config, Rosbag2Recording
from lerobot_handshadow.convert.recording.sources import RecordingConfig, find_recordings, open_recording
from lerobot_handshadow.types import Intrinsics, RigidTransform

COLOR = Intrinsics(96, 72, 90.5, 91.0, 47.7, 36.2, "plumb_bob", (0.05, -0.02, 1e-3, -2e-3, 0.01))
DEPTH = Intrinsics(64, 48, 55.1, 55.1, 31.2, 23.9, "plumb_bob", (0.0, 0.0, 0.0, 0.0, 0.0))
D2C = RigidTransform(cv2.Rodrigues(np.array([0.03, -0.05, 0.02]))[0], np.array([0.0149, -0.0021, 0.0033]))


def _frames(n: int, fps: float, intr: Intrinsics, seed: int, depth: bool, t0_s: float = 100.0):
    rng = np.random.default_rng(seed)
    t = t0_s + np.arange(n) / fps + rng.uniform(-1e-3, 1e-3, n)
    shape = (intr.height, intr.width) if depth else (intr.height, intr.width, 3)
    high, dtype = (6000, np.uint16) if depth else (256, np.uint8)
    return [(float(ti), rng.integers(0, high, shape, dtype=dtype)) for ti in t]


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("as_file", [False, True])
def test_aligned_depth_bag_reads_like_a_camera(storage: str, as_file: bool, tmp_path: Path) -> None:
    color = _frames(9, 30, COLOR, 0, depth=False)
    depth = _frames(9, 30, COLOR, 1, depth=True)
    bag = write_ros2_recording(tmp_path / "rec", COLOR, COLOR, color, depth, storage=storage)
    path = next(bag.glob("*.mcap" if storage == "mcap" else "*.db3")) if as_file else bag
    with open_recording(path) as rec:
        assert isinstance(rec, Rosbag2Recording)
        assert rec.color_intrinsics == COLOR and rec.depth_intrinsics == COLOR
        np.testing.assert_array_equal(rec.depth_to_color.R, np.eye(3))
        assert rec.depth_units_m == 0.001 and rec.color_encoding == "rgb8"
        assert (rec.n_color_frames, rec.n_depth_frames) == (9, 9)
        assert rec.color_fps == rec.depth_fps == 30.0 and rec.measured_color_fps == pytest.approx(
            30, rel=0.05
        )
        assert rec.duration_s == pytest.approx(color[-1][0] - color[0][0], abs=1e-9)
        frames = list(rec.iter_frames(align=False))
    assert len(frames) == 9
    for frame, (t_c, rgb), (t_d, codes) in zip(frames, color, depth, strict=True):
        np.testing.assert_array_equal(frame.color_rgb, rgb)
        np.testing.assert_array_equal(frame.depth_raw, codes)
        assert frame.t_color_s == pytest.approx(t_c - color[0][0], abs=1e-9)  # header stamps
        assert frame.t_depth_s == pytest.approx(t_d - color[0][0], abs=1e-9)
        assert not frame.color_rgb.flags.writeable and not frame.depth_raw.flags.writeable


@pytest.mark.parametrize("extrinsics", ["topic", "tf_static"])
def test_raw_depth_with_extrinsics_topic_or_tf_static(extrinsics: str, tmp_path: Path) -> None:
    """Raw depth at its own resolution and rate; the depth → colour transform from
    realsense-ros's extrinsics topic (column-major) or composed through /tf_static."""
    color = _frames(6, 15, COLOR, 2, depth=False)
    depth = _frames(12, 30, DEPTH, 3, depth=True)
    bag = write_ros2_recording(
        tmp_path / "raw", COLOR, DEPTH, color, depth, aligned=False, depth_to_color=D2C, extrinsics=extrinsics
    )
    with open_recording(bag) as rec:
        assert rec.color_intrinsics == COLOR and rec.depth_intrinsics == DEPTH
        np.testing.assert_allclose(rec.depth_to_color.R, D2C.R, atol=1e-9)
        np.testing.assert_allclose(rec.depth_to_color.t_m, D2C.t_m, atol=1e-12)
        assert (rec.color_fps, rec.depth_fps) == (15.0, 30.0)
        frames = list(rec.iter_frames(align=True))
    assert len(frames) == 6
    for frame in frames:  # the depth frame nearest in capture time, aligned into the colour image
        nearest = int(np.argmin([abs(t - color[frame.index][0]) for t, _ in depth]))
        np.testing.assert_array_equal(frame.depth_raw, depth[nearest][1])
        assert frame.depth_m.shape == (COLOR.height, COLOR.width) and (frame.depth_m > 0).mean() > 0.5


def test_compressed_colour_and_depth(tmp_path: Path) -> None:
    """JPEG colour (lossy: smooth image) and compressedDepth PNG (lossless)."""
    u, v = np.meshgrid(np.linspace(0, 1, COLOR.width), np.linspace(0, 1, COLOR.height))
    rgb = np.stack([40 + 180 * u, 200 - 120 * v, 60 + 90 * u * v], axis=-1).astype(np.uint8)
    color = [(100 + k / 30, rgb) for k in range(3)]
    depth = _frames(3, 30, COLOR, 4, depth=True)
    bag = write_ros2_recording(tmp_path / "c", COLOR, COLOR, color, depth, compressed=True)
    with open_recording(bag) as rec:
        assert rec.color_encoding == "rgb8; jpeg compressed bgr8"
        frames = list(rec.iter_frames(align=False))
    for frame, (_, codes) in zip(frames, depth, strict=True):
        np.testing.assert_array_equal(frame.depth_raw, codes)
        assert np.abs(frame.color_rgb.astype(int) - rgb).mean() < 2.0


def test_topics_found_automatically_or_named(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """Two cameras in one bag: the first namespace by default (logged), the other by name."""
    bag = tmp_path / "two"
    color_a, depth_a = _frames(3, 30, COLOR, 5, depth=False), _frames(3, 30, COLOR, 6, depth=True)
    write_ros2_recording(bag, COLOR, COLOR, color_a, depth_a, namespace="/cam_a/cam_a")
    color_b = [(t, rgb) for (t, _), (_, rgb) in zip(color_a, color_a[::-1], strict=True)]  # images reversed
    other = write_ros2_recording(tmp_path / "b", COLOR, COLOR, color_b, depth_a, namespace="/cam_b/cam_b")
    merged = tmp_path / "merged"
    _merge(bag, other, merged)
    caplog.set_level(logging.INFO)
    with open_recording(merged) as rec:
        assert "several colour topics, using /cam_a/cam_a/color/image_raw" in caplog.text
        first = next(rec.iter_frames(align=False))
    np.testing.assert_array_equal(first.color_rgb, color_a[0][1])
    config = RecordingConfig(
        Rosbag2Config(
            color_topic="/cam_b/cam_b/color/image_raw",
            depth_topic="/cam_b/cam_b/aligned_depth_to_color/image_raw",
        )
    )
    with open_recording(merged, config) as rec:
        first = next(rec.iter_frames(align=False))
    np.testing.assert_array_equal(first.color_rgb, color_a[-1][1])  # cam_b holds the frames reversed
    with pytest.raises(ValueError, match="absolute topic name"):
        Rosbag2Config(color_topic="color/image_raw")


def _merge(a: Path, b: Path, out: Path) -> None:
    """One MCAP bag with the topics of two (rosbags' reader and writer)."""
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer

    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for src in (a, b):
            with Reader(src) as reader:
                conns = {
                    c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, rihs01=c.digest)
                    for c in reader.connections
                }
                for conn, t_ns, raw in reader.messages():
                    writer.write(conns[conn.id], t_ns, raw)


def test_bad_ros2_bags_name_the_file_and_the_problem(tmp_path: Path) -> None:
    color, depth = _frames(3, 30, COLOR, 7, depth=False), _frames(3, 30, DEPTH, 8, depth=True)
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not an mcap file at all")
    no_extrinsics = write_ros2_recording(
        tmp_path / "noext", COLOR, DEPTH, color, depth, aligned=False, extrinsics="none"
    )
    cases = (
        (garbage, RecordingConfig(), "not a readable ROS 2 bag"),
        (no_extrinsics, RecordingConfig(), "without extrinsics"),
        (
            no_extrinsics,
            RecordingConfig(Rosbag2Config(color_topic="/nope")),
            "colour topic /nope is not an image topic",
        ),
        (
            no_extrinsics,
            RecordingConfig(Rosbag2Config(depth_info_topic=f"{NS}/color/image_raw")),
            "no intrinsics for the depth stream",
        ),
        (tmp_path / "missing.mcap", RecordingConfig(), "no such file"),
    )
    for path, config, problem in cases:
        with pytest.raises(RecordingError, match=problem) as err:
            open_recording(path, config)
        assert str(path) in str(err.value)


def test_folders_of_recordings_are_expanded(tmp_path: Path) -> None:
    color, depth = _frames(2, 30, COLOR, 9, depth=True), _frames(2, 30, COLOR, 10, depth=True)
    folder = tmp_path / "recordings"
    folder.mkdir()
    bag = write_ros2_recording(
        folder / "a_ros2", COLOR, COLOR, [(t, np.zeros((72, 96, 3), np.uint8)) for t, _ in color], depth
    )
    (folder / "notes.txt").write_text("not a recording")
    assert find_recordings([folder]) == [bag]
    assert find_recordings([bag]) == [bag]  # a rosbag2 folder is one recording
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(RecordingError, match="contains no recordings"):
        find_recordings([empty])
