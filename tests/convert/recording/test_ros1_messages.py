"""The SDK message decoders against rosbags: same fields, on the real SDK bag and on our writer's bags;
the md5 routing (another definition goes through rosbags); bad bytes give specific errors."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from bag_helpers import color_frame, depth_frame, write_recording
from rosbags.interfaces import Connection
from rosbags.rosbag1 import Reader, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lerobot_handshadow.convert.recording.bag_reader import RecordingError, open_recording
from lerobot_handshadow.convert.recording.bag_writer import STREAM_INFO_MSG, STREAM_INFO_TYPE
from lerobot_handshadow.convert.recording.ros1_messages import LAYOUTS, Ros1DecodeError, layout_for

_IMAGE = "sensor_msgs/msg/Image"
_COLOR_DATA = "/device_0/sensor_1/Color_0/image/data"


def _assert_same_message(ours: Any, theirs: Any, where: str) -> None:
    """Every field of rosbags' message equals ours: numpy arrays (dtype, values), strings, numbers."""
    names = [f.name for f in dataclasses.fields(theirs) if not f.name.startswith("__")]
    assert list(ours._fields) == names, where
    for name in names:
        a, b = getattr(ours, name), getattr(theirs, name)
        if isinstance(b, np.ndarray):
            assert isinstance(a, np.ndarray) and a.dtype == b.dtype, (where, name)
            np.testing.assert_array_equal(a, b, err_msg=f"{where}.{name}", strict=True)
            assert not a.flags.writeable, (where, name)
        elif dataclasses.is_dataclass(b):
            _assert_same_message(a, b, f"{where}.{name}")
        else:
            assert type(a) is type(b) and a == b, (where, name, a, b)


def _bag_typestore(reader: Reader) -> Any:
    typestore = get_typestore(Stores.EMPTY)
    for conn in reader.connections:
        typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
    return typestore


def _assert_decoders_equal_rosbags(path: Path) -> int:
    """Every message of every connection with a known layout; returns how many were compared."""
    compared = 0
    with Reader(path) as reader:
        typestore = _bag_typestore(reader)
        for conn in reader.connections:
            if conn.msgtype not in LAYOUTS:
                continue
            layout = layout_for(conn.msgtype, conn.digest)
            assert layout is not None, f"{conn.topic}: {conn.msgtype} with md5 {conn.digest}"
            for _, _, raw in reader.messages(connections=[conn]):
                payload = np.frombuffer(raw, np.uint8)
                ours = layout.decode(payload)
                _assert_same_message(ours, typestore.deserialize_ros1(raw, conn.msgtype), conn.topic)
                if conn.msgtype == _IMAGE:  # the pixels are the payload's bytes, not a copy
                    assert np.shares_memory(ours.data, payload) and ours.data.size > 0
                compared += 1
    return compared


def test_decoders_equal_rosbags_on_the_real_sdk_bag(sdk_bag: Path) -> None:
    with Reader(sdk_bag) as reader:
        decoded_types = {c.msgtype for c in reader.connections if c.msgtype in LAYOUTS}
    assert decoded_types == set(LAYOUTS)  # every layout is one the SDK writes
    assert _assert_decoders_equal_rosbags(sdk_bag) > 60


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "yuyv"])
def test_decoders_equal_rosbags_on_our_writers_bags(encoding: str, tmp_path: Path) -> None:
    times = np.arange(4) / 30
    path = write_recording(tmp_path / f"{encoding}.bag", times, times + 0.002, color_encoding=encoding)
    # file version; device and sensor infos; per stream: info, camera_info, tf; depth units
    static = 1 + 3 + 2 * 3 + 1
    per_frame = 1 + 3  # the image and its three metadata KeyValues
    assert _assert_decoders_equal_rosbags(path) == static + 2 * len(times) * per_frame


def test_md5_constants_are_rosbags_hashes_of_the_definitions(sdk_bag: Path) -> None:
    """ROS1 md5sums as rosbags computes them: of the standard (Noetic) definitions, and for the
    SDK's own StreamInfo of the definition the real SDK bag carries (and that our writer writes)."""
    noetic = get_typestore(Stores.ROS1_NOETIC)
    for msgtype, layout in LAYOUTS.items():
        if msgtype != STREAM_INFO_TYPE:
            assert noetic.generate_msgdef(msgtype)[1] == layout.md5, msgtype
    with Reader(sdk_bag) as reader:
        info = next(c for c in reader.connections if c.msgtype == STREAM_INFO_TYPE)
        recorded = get_typestore(Stores.EMPTY)
        recorded.register(get_types_from_msg(info.msgdef.data, info.msgtype))
        assert recorded.generate_msgdef(STREAM_INFO_TYPE)[1] == info.digest == LAYOUTS[STREAM_INFO_TYPE].md5
        for conn in reader.connections:  # and the SDK recorded the same md5 for every other type
            if conn.msgtype in LAYOUTS:
                assert conn.digest == LAYOUTS[conn.msgtype].md5, conn.topic
    ours = get_typestore(Stores.EMPTY)
    ours.register(get_types_from_msg(STREAM_INFO_MSG, STREAM_INFO_TYPE))
    assert ours.generate_msgdef(STREAM_INFO_TYPE)[1] == LAYOUTS[STREAM_INFO_TYPE].md5
    assert layout_for(_IMAGE, "0" * 32) is None and layout_for("std_msgs/msg/String", "x") is None


# ------------------------------------------------------------------- bags rewritten for the cases

Rewrite = Callable[[Connection], tuple[str, str, Callable[[bytes], bytes]] | None]
"""Connection → (definition, md5, payload transform) for a changed copy, or None to copy it as is."""


def _rewritten(src: Path, dst: Path, rewrite: Rewrite) -> Path:
    with Reader(src) as reader, Writer(dst) as writer:
        out = {}
        for conn in reader.connections:
            msgdef, md5, transform = rewrite(conn) or (conn.msgdef.data, conn.digest, bytes)
            out[conn.id] = (
                writer.add_connection(conn.topic, conn.msgtype, msgdef=msgdef, md5sum=md5),
                transform,
            )
        for conn, t_ns, raw in reader.messages():
            new_conn, transform = out[conn.id]
            writer.write(new_conn, t_ns, transform(bytes(raw)))
    return dst


def _frames(path: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    with open_recording(path) as rec:
        return [(f.color_rgb, f.depth_raw) for f in rec.iter_frames(align=False)]


@pytest.fixture
def small_bag(tmp_path: Path) -> Path:
    times = np.arange(5) / 30
    return write_recording(tmp_path / "small.bag", times, times)


@pytest.mark.parametrize("source", ["sdk", "ours"])
def test_every_type_under_another_md5_is_read_by_rosbags(
    source: str, request: pytest.FixtureRequest, tmp_path: Path
) -> None:
    """The same bytes and definitions, other md5sums: nothing takes the fast path, and the
    recording reads the same (metadata and frames) as through the fast decoders."""
    src = request.getfixturevalue("sdk_bag" if source == "sdk" else "small_bag")
    other = _rewritten(src, tmp_path / "other_md5.bag", lambda c: (c.msgdef.data, "f" * 32, bytes))
    with Reader(other) as reader:
        assert all(layout_for(c.msgtype, c.digest) is None for c in reader.connections)
    with open_recording(src) as fast, open_recording(other) as slow:
        for name in ("color_intrinsics", "depth_intrinsics", "depth_units_m", "color_fps", "depth_fps"):
            assert getattr(slow, name) == getattr(fast, name), name
        assert (slow.color_encoding, slow.file_version) == (fast.color_encoding, fast.file_version)
        np.testing.assert_array_equal(slow.depth_to_color.matrix, fast.depth_to_color.matrix)
    fast_frames, slow_frames = _frames(src), _frames(other)
    assert len(slow_frames) == len(fast_frames) > 0
    for (rgb, raw), (rgb_fast, raw_fast) in zip(slow_frames, fast_frames, strict=True):
        np.testing.assert_array_equal(rgb, rgb_fast, strict=True)
        np.testing.assert_array_equal(raw, raw_fast, strict=True)
    if source == "ours":
        for k, (rgb, raw) in enumerate(slow_frames):
            np.testing.assert_array_equal(rgb, color_frame(k))
            np.testing.assert_array_equal(raw, depth_frame(k))


def _image_with_exposure(small_bag: Path, tmp_path: Path) -> Path:
    """The colour Image type with an extra field before ``data`` (another definition, another md5):
    read as the SDK's Image, its pixels would be off by 4 bytes and the payload too long."""
    noetic = get_typestore(Stores.ROS1_NOETIC)
    msgdef = noetic.generate_msgdef(_IMAGE)[0].replace("uint8[] data", "uint32 exposure_us\nuint8[] data", 1)
    custom = get_typestore(Stores.EMPTY)
    custom.register(get_types_from_msg(msgdef, _IMAGE))
    md5 = custom.generate_msgdef(_IMAGE)[1]
    assert md5 != LAYOUTS[_IMAGE].md5

    def with_exposure(raw: bytes) -> bytes:
        image = noetic.deserialize_ros1(raw, _IMAGE)
        names = ("header", "height", "width", "encoding", "is_bigendian", "step")
        fields = {name: getattr(image, name) for name in names}
        changed = custom.types[_IMAGE](**fields, exposure_us=8000, data=image.data)
        return bytes(custom.serialize_ros1(changed, _IMAGE))

    return _rewritten(
        small_bag,
        tmp_path / "exposure.bag",
        lambda c: (msgdef, md5, with_exposure) if c.topic == _COLOR_DATA else None,
    )


def test_an_image_type_with_another_definition_is_read_by_rosbags(small_bag: Path, tmp_path: Path) -> None:
    path = _image_with_exposure(small_bag, tmp_path)
    with Reader(path) as reader:  # the SDK's layout cannot read it
        conn = next(c for c in reader.connections if c.topic == _COLOR_DATA)
        with pytest.raises(Ros1DecodeError, match=rf"{_IMAGE}: \d+ bytes left after the last field"):
            LAYOUTS[_IMAGE].decode(next(reader.messages(connections=[conn]))[2])
    frames = _frames(path)
    assert len(frames) == 5
    for k, (rgb, raw) in enumerate(frames):
        np.testing.assert_array_equal(rgb, color_frame(k))
        np.testing.assert_array_equal(raw, depth_frame(k))
        assert not rgb.flags.writeable


@pytest.mark.parametrize(
    "garbage",
    ["uint32 height\nbad type!! x\n", "this is not a message definition\n"],
    ids=["syntax", "undefined_sub_type"],
)
def test_a_definition_is_parsed_only_when_needed(garbage: str, small_bag: Path, tmp_path: Path) -> None:
    """An unusable definition on a topic the reader never decodes is no error; on the colour
    images (under another md5, so rosbags would need it) it is, naming the topic, at opening."""

    def on(suffix: str) -> Rewrite:
        return lambda c: (garbage, "e" * 32, bytes) if c.topic.endswith(suffix) else None

    unused = _rewritten(small_bag, tmp_path / "unused.bag", on("Depth Units/description"))
    assert len(_frames(unused)) == 5
    needed = _rewritten(small_bag, tmp_path / "needed.bag", on(_COLOR_DATA))
    with pytest.raises(RecordingError, match=f"unreadable message definition for {_COLOR_DATA}") as info:
        open_recording(needed)
    assert str(needed) in str(info.value)


# ------------------------------------------------------------------------------------- bad bytes


def _one_payload_per_layout(path: Path) -> dict[str, bytes]:
    with Reader(path) as reader:
        conns = {c.msgtype: c for c in reader.connections if c.msgtype in LAYOUTS}
        return {t: bytes(next(reader.messages(connections=[c]))[2]) for t, c in conns.items()}


def test_truncated_overlong_and_non_utf8_payloads_raise(small_bag: Path) -> None:
    payloads = _one_payload_per_layout(small_bag)
    assert set(payloads) == set(LAYOUTS)
    for msgtype, raw in payloads.items():
        layout = LAYOUTS[msgtype]
        for cut in sorted({0, 1, len(raw) // 2, len(raw) - 1}):
            with pytest.raises(Ros1DecodeError, match=f"truncated {msgtype}: .* the message has {cut}"):
                layout.decode(raw[:cut])
        with pytest.raises(Ros1DecodeError, match=f"{msgtype}: 1 bytes left after the last field"):
            layout.decode(raw + b"\x00")
    key_value = payloads["diagnostic_msgs/msg/KeyValue"]
    with pytest.raises(Ros1DecodeError, match="not UTF-8"):
        LAYOUTS["diagnostic_msgs/msg/KeyValue"].decode(key_value[:4] + b"\xff" + key_value[5:])


def _cut(n: int) -> Callable[[bytes], bytes]:
    return lambda raw: raw[:-n]


@pytest.mark.parametrize("md5", ["sdk", "other"], ids=["fast_path", "rosbags"])
def test_truncated_messages_in_a_recording_name_the_topic(md5: str, small_bag: Path, tmp_path: Path) -> None:
    def digest(conn: Connection) -> str:
        return conn.digest if md5 == "sdk" else "d" * 32

    images = _rewritten(
        small_bag,
        tmp_path / "short_images.bag",
        lambda c: (c.msgdef.data, digest(c), _cut(7)) if c.topic == _COLOR_DATA else None,
    )
    with open_recording(images) as rec, pytest.raises(RecordingError) as info:
        list(rec.iter_frames(align=False))
    assert f"corrupt image message in {_COLOR_DATA}" in str(info.value) and str(images) in str(info.value)
    camera_info = "/device_0/sensor_0/Depth_0/info/camera_info"
    info_bag = _rewritten(
        small_bag,
        tmp_path / "short_info.bag",
        lambda c: (c.msgdef.data, digest(c), _cut(3)) if c.topic == camera_info else None,
    )
    with pytest.raises(RecordingError, match=f"corrupt message in {camera_info}"):
        open_recording(info_bag)
