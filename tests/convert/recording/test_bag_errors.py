"""Bad recordings: one clear RecordingError each, naming the file and the problem."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from bag_helpers import BASELINE, SMALL_COLOR, SMALL_DEPTH, copy_bag, corrupt_record, write_recording
from rosbags.rosbag1 import Writer

from lerobot_handshadow.convert.recording.bag_reader import RecordingError, open_recording
from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter


@pytest.fixture
def good_bag(tmp_path: Path) -> Path:
    times = np.arange(20) / 30
    return write_recording(tmp_path / "good.bag", times, times)


def _read_all(path: Path) -> int:
    with open_recording(path) as rec:
        return sum(1 for _ in rec.iter_frames())


def _raises(path: Path, *fragments: str) -> RecordingError:
    with pytest.raises(RecordingError) as info:
        _read_all(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, message
    assert isinstance(info.value, ValueError)
    return info.value


def test_the_good_bag_reads(good_bag: Path) -> None:
    assert _read_all(good_bag) == 20


def test_missing_file(tmp_path: Path) -> None:
    _raises(tmp_path / "nope.bag", "no such file")


def test_not_a_bag(tmp_path: Path) -> None:
    path = tmp_path / "image.bag"
    path.write_bytes(cv2.imencode(".png", np.zeros((8, 8, 3), np.uint8))[1].tobytes())
    _raises(path, "not a ROS1 bag", "PNG")


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.bag"
    path.touch()
    _raises(path, "empty")


@pytest.mark.parametrize("fraction", [0.01, 0.5, 0.99])
def test_truncated_bag(good_bag: Path, tmp_path: Path, fraction: float) -> None:
    data = good_bag.read_bytes()
    path = tmp_path / "truncated.bag"
    path.write_bytes(data[: int(len(data) * fraction)])
    _raises(path, "truncated or corrupt")


def test_recording_that_was_never_closed(tmp_path: Path) -> None:
    path = tmp_path / "crashed.bag"
    writer = Writer(path)
    writer.open()
    writer.abort()  # what a crash mid-recording leaves: no index
    _raises(path, "no index", "not closed properly")


def test_corrupt_record_inside_the_data(good_bag: Path, tmp_path: Path) -> None:
    path = corrupt_record(good_bag, tmp_path / "corrupt.bag")
    _raises(path, "corrupt data while reading /device_0/sensor_1/Color_0/image/data")


def test_no_colour_stream(good_bag: Path, tmp_path: Path) -> None:
    path = copy_bag(good_bag, tmp_path / "depth_only.bag", lambda t: None if "/Color_0/" in t else t)
    _raises(path, "no colour stream", "/device_0/sensor_0/Depth_0 (mono16)")


def test_no_depth_stream(good_bag: Path, tmp_path: Path) -> None:
    path = copy_bag(good_bag, tmp_path / "colour_only.bag", lambda t: None if "/Depth_0/" in t else t)
    _raises(path, "no depth stream", "/device_0/sensor_1/Color_0 (rgb8)")


def test_no_intrinsics(good_bag: Path, tmp_path: Path) -> None:
    path = copy_bag(
        good_bag, tmp_path / "no_info.bag", lambda t: None if t.endswith("Color_0/info/camera_info") else t
    )
    _raises(path, "no intrinsics for /device_0/sensor_1/Color_0", "camera_info")


def test_zero_frames(tmp_path: Path) -> None:
    path = tmp_path / "zero.bag"
    with RealSenseBagWriter(path, SMALL_COLOR, SMALL_DEPTH, BASELINE, 0.001) as writer:
        writer.add_depth(0.0, np.zeros((SMALL_DEPTH.height, SMALL_DEPTH.width), np.uint16))
    _raises(path, "colour stream /device_0/sensor_1/Color_0 has no frames")


def test_a_generic_ros_bag_is_not_a_realsense_recording(good_bag: Path, tmp_path: Path) -> None:
    """A bag from another tool (e.g. realsense-ros topics): no SDK-layout streams to read."""
    path = copy_bag(
        good_bag, tmp_path / "ros.bag", lambda t: t.replace("/device_0/sensor_1/Color_0", "/camera/color")
    )
    _raises(path, "no colour stream", "/device_N/sensor_M/Color_K")
