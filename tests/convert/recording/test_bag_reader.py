"""Reading RealSense SDK recordings: the real SDK bag, and bags from our SDK-layout writer."""

from __future__ import annotations

import logging
import mmap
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
from rosbags.rosbag1 import Reader, Writer
from rosbags.rosbag1.reader import decompressors
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from lerobot_handshadow.convert.depth.align import DepthAligner
from lerobot_handshadow.convert.recording.bag_chunks import IndexedMessageReader, MessageReaderConfig
from lerobot_handshadow.convert.recording.bag_reader import BagReaderConfig, RecordingError, open_recording
from lerobot_handshadow.convert.recording.bag_writer import RealSenseBagWriter
from lerobot_handshadow.convert.recording.timeline import ConstantRateTimeline
from lerobot_handshadow.types import Intrinsics, RGBDFrame, RigidTransform

# ---------------------------------------------------------------------------- the real SDK bag


def test_real_bag_intrinsics_units_and_streams(sdk_bag: Path) -> None:
    with open_recording(sdk_bag) as rec:
        c, d = rec.color_intrinsics, rec.depth_intrinsics
        assert (c.width, c.height, d.width, d.height) == (640, 480, 640, 480)
        # the values: test_extrinsics_reference.py, against rosbags' decoding of camera_info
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
    assert 0.5 < valid.mean() < 1.0  # bit for bit against rosbags: test_extrinsics_reference.py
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
    assert not frame.color_rgb.flags.writeable and not frame.depth_raw.flags.writeable  # views, no copies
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


@pytest.mark.parametrize("compression", ["none", "lz4"])
def test_iteration_memory_is_flat_in_recording_length(compression: str, tmp_path: Path) -> None:
    """tracemalloc peak while iterating a recording and one 4x as long is about the same
    (uncompressed: one buffer per message; lz4: plus the cache of decompressed chunks)."""
    peaks = []
    for n in (25, 100):
        times = np.arange(n) / 30
        src = write_recording(tmp_path / f"src{n}.bag", times, times)
        path = _recompressed(src, tmp_path / f"r{n}.bag", compression)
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


def test_the_mapped_file_stays_resident_only_near_the_reading_position(tmp_path: Path) -> None:
    """Frames are views of the memory-mapped file: pages far behind the reader are given back, so
    the resident size stays flat, and a frame whose pages were given back still reads correctly."""
    psutil = pytest.importorskip("psutil")
    big_color = Intrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    big_depth = Intrinsics(640, 480, 380.0, 380.0, 319.5, 239.5)
    n = 120  # 1.5 MB per frame: a 180 MB recording
    path = tmp_path / "long.bag"
    with RealSenseBagWriter(path, big_color, big_depth, BASELINE, 0.001, color_fps=30, depth_fps=30) as w:
        for k in range(n):
            w.add_depth(k / 30, depth_frame(k, big_depth))
            w.add_color(k / 30, color_frame(k, big_color))
    window = 16 * 2**20
    config = BagReaderConfig(messages=MessageReaderConfig(mapped_behind_bytes=window))
    process = psutil.Process()
    with open_recording(path, config) as rec:
        frames = []
        for frame in rec.iter_frames(align=False):
            frame.color_rgb.reshape(-1)[:: mmap.PAGESIZE].max()  # touch every page, as a copy would
            frame.depth_raw.reshape(-1)[:: mmap.PAGESIZE // 2].max()
            frames.append(frame)
            if frame.index == 20:
                resident_early = process.memory_info().rss
        resident_late = process.memory_info().rss
    growth_mb = (resident_late - resident_early) / 2**20
    # without the release it would grow by the 150 MB read since frame 20
    assert growth_mb < 48, f"resident memory grew by {growth_mb:.0f} MB over 100 frames"
    for frame in frames[::17]:  # long given back, still the recording's pixels
        assert frame_index(frame.color_rgb) == frame.index % 80  # the red channel cycles
        assert int(frame.depth_raw[0, 0]) == 1000 + frame.index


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


# ------------------------------------------------- reading by the index (bag_chunks) vs rosbags

_COMPRESSION = {"lz4": Writer.CompressionFormat.LZ4, "bz2": Writer.CompressionFormat.BZ2}


def _recompressed(src: Path, dst: Path, compression: str) -> Path:
    """A message-by-message copy of ``src`` with ``compression`` ("none", "lz4", "bz2") chunks."""
    writer = Writer(dst)
    if compression != "none":
        writer.set_compression(_COMPRESSION[compression])
    with Reader(src) as reader, writer:
        out = {
            c.id: writer.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
            for c in reader.connections
        }
        for conn, t_ns, raw in reader.messages():
            writer.write(out[conn.id], t_ns, raw)
    with Reader(dst) as reader:  # the copy really has the chunks asked for
        assert {c.decompressor is decompressors[compression] for c in reader.chunks.values()} == {True}
        assert len(reader.chunks) >= 2
    return dst


def _irregular_recording(path: Path, encoding: str = "rgb8") -> Path:
    """Colour at 30 fps with jitter, a frame missing and an extra one between two; depth at 15 fps:
    the timeline duplicates and drops colour frames and pairs most depth frames twice."""
    rng = np.random.default_rng(1)
    t_color = np.sort(np.append(np.delete(np.arange(24), 7), 15.45) / 30 + rng.uniform(-0.004, 0.004, 24))
    t_depth = np.arange(12) / 15 + 0.003
    return write_recording(path, t_color, t_depth, color_encoding=encoding)


@pytest.fixture(scope="module", params=["none", "lz4", "bz2"])
def irregular_bag(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp(f"irregular_{request.param}")
    return _recompressed(_irregular_recording(work / "src.bag"), work / "rec.bag", request.param)


def _rosbags_payloads(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    with Reader(path) as reader:
        return {
            conn.topic: [(t_ns, bytes(raw)) for _, t_ns, raw in reader.messages(connections=[conn])]
            for conn in reader.connections
        }


@pytest.mark.parametrize(
    "config",
    [MessageReaderConfig(), MessageReaderConfig(head_bytes=8, cached_chunks=1)],
    ids=["default", "tight"],
)
def test_indexed_payloads_equal_rosbags_messages(
    config: MessageReaderConfig, sdk_bag: Path, irregular_bag: Path
) -> None:
    """Every message of every topic (SDK bag: lz4 chunks; ours: none, lz4, bz2), in order, byte for byte.

    ``tight`` re-reads every record header (8 bytes first) and keeps one decompressed chunk, so
    the two image streams, read alternately, decompress their chunks again and again."""
    for path in (sdk_bag, irregular_bag):
        expected = _rosbags_payloads(path)
        with Reader(path) as reader:
            payloads = IndexedMessageReader(reader, config)
            streams = {c.topic: payloads.messages(c) for c in reader.connections}
            got: dict[str, list[tuple[int, bytes]]] = {topic: [] for topic in streams}
            while streams:  # all topics read interleaved, as colour and depth are
                for topic, messages in list(streams.items()):
                    message = next(messages, None)
                    if message is None:
                        del streams[topic]
                        continue
                    assert message.payload.dtype == np.uint8 and not message.payload.flags.writeable
                    got[topic].append((message.t_ns, message.payload.tobytes()))
        assert got == expected, path


Expected = tuple[float, float, float, np.ndarray, np.ndarray | None]


def _rosbags_frames(path: Path, fps: float, with_depth: bool) -> list[Expected]:
    """(t_s, t_color_s, t_depth_s, RGB, raw depth) per output frame, from rosbags' ``messages()``,
    header stamps and the constant-rate timeline: what the reader did before reading by the index."""
    typestore = get_typestore(Stores.EMPTY)
    with Reader(path) as reader:
        for conn in reader.connections:
            typestore.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))

        def images(suffix: str) -> list[tuple[float, object]]:
            conn = next(c for c in reader.connections if c.topic.endswith(suffix))
            msgs = [typestore.deserialize_ros1(raw, conn.msgtype) for _, _, raw in reader.messages([conn])]
            return [(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, m) for m in msgs]

        color, depth = images("Color_0/image/data"), images("Depth_0/image/data")
    frames = []
    for p in ConstantRateTimeline(fps).pair(color, depth if with_depth else None):
        c = p.color
        pixels = np.asarray(c.data).reshape(c.height, c.width, 3)
        rgb = pixels[..., ::-1] if c.encoding == "bgr8" else pixels
        d = p.depth
        raw = None if d is None else np.asarray(d.data).view("<u2").reshape(d.height, d.width)
        frames.append((p.t_s, p.t_color_s, p.t_depth_s, rgb, raw))
    return frames


def _assert_frames_equal_rosbags(path: Path, fps: float, with_depth: bool) -> list[RGBDFrame]:
    """Each frame equals the rosbags path, is read-only (a view of the recording, which nothing may
    write into), and stays valid after the recording is closed."""
    expected = _rosbags_frames(path, fps, with_depth)
    kept = []
    with open_recording(path) as rec:
        for frame, (t_s, t_color_s, t_depth_s, rgb, raw) in zip(
            rec.iter_frames(fps=fps, with_depth=with_depth, align=False), expected, strict=True
        ):
            assert (frame.t_s, frame.t_color_s) == (t_s, t_color_s)
            np.testing.assert_array_equal(frame.t_depth_s, t_depth_s)  # NaN == NaN without depth
            np.testing.assert_array_equal(frame.color_rgb, rgb, strict=True)
            with pytest.raises(ValueError, match="read-only"):
                frame.color_rgb[:] = 0
            if with_depth:
                np.testing.assert_array_equal(frame.depth_raw, raw, strict=True)
                assert not frame.depth_raw.flags.writeable
            else:
                assert frame.depth_raw is None and frame.depth_m is None
            kept.append((frame, rgb, raw))
    for frame, rgb, raw in kept:  # the recording is closed: the views still hold its bytes
        np.testing.assert_array_equal(frame.color_rgb, rgb, strict=True)
        if with_depth:
            np.testing.assert_array_equal(frame.depth_raw, raw, strict=True)
    return [frame for frame, _, _ in kept]


def test_real_bag_frames_equal_the_rosbags_path(sdk_bag: Path) -> None:
    for with_depth in (True, False):
        assert len(_assert_frames_equal_rosbags(sdk_bag, 6.0, with_depth)) == 1


@pytest.mark.parametrize("with_depth", [True, False])
def test_frames_equal_the_rosbags_path_with_duplicates_and_drops(
    irregular_bag: Path, with_depth: bool
) -> None:
    frames = _assert_frames_equal_rosbags(irregular_bag, 30.0, with_depth)
    with open_recording(irregular_bag) as rec:
        report = rec.timeline(30.0)
    assert report.duplicated_color >= 1 and report.dropped_color >= 1, report
    if with_depth:
        t_depth = [f.t_depth_s for f in frames]
        assert len(set(t_depth)) < len(t_depth) - 5  # most depth frames serve two output frames


def test_bgr_frames_equal_the_rosbags_path(tmp_path: Path) -> None:
    """bgr8 is converted (a copy), rgb8 handed out in the message buffer: both paths agree."""
    path = _recompressed(_irregular_recording(tmp_path / "src.bag", "bgr8"), tmp_path / "lz4.bag", "lz4")
    _assert_frames_equal_rosbags(path, 30.0, with_depth=True)


def test_corrupt_compressed_chunk_names_the_stream(tmp_path: Path) -> None:
    path = _recompressed(_irregular_recording(tmp_path / "src.bag"), tmp_path / "bz2.bag", "bz2")
    with Reader(path) as reader:
        last = reader.chunks[reader.chunk_infos[-1].pos]
    data = bytearray(path.read_bytes())
    data[last.datapos + 100 : last.datapos + 164] = b"\x00" * 64
    path.write_bytes(bytes(data))
    with open_recording(path) as rec, pytest.raises(RecordingError) as info:
        sum(1 for _ in rec.iter_frames(align=False))
    message = str(info.value)
    assert str(path) in message and "cannot be decompressed" in message
    assert "corrupt data while reading /device_0/sensor_" in message and "/image/data" in message


def test_message_reader_config_is_validated() -> None:
    with pytest.raises(ValueError, match=r"head_bytes=4 \(need ≥ 8\)"):
        MessageReaderConfig(head_bytes=4)
    with pytest.raises(ValueError, match=r"cached_chunks=0 \(need ≥ 1\)"):
        MessageReaderConfig(cached_chunks=0)


@pytest.mark.parametrize(
    ("field", "replacement", "problem"),
    [
        (b"", b"\x00\x00\x00\x00", "has no valid 'op' field"),  # the header length: an empty header
        (b"time=", b"\x07\x00\x00\x00", "does not match the index"),  # the seconds of the record time
        (b"conn=", b"\x63\x00\x00\x00", "the index points at a message of connection 99"),
    ],
    ids=["header_length", "time", "conn"],
)
def test_record_header_that_disagrees_with_the_index(
    field: bytes, replacement: bytes, problem: str, tmp_path: Path
) -> None:
    """A colour record whose header was altered: the index and the record disagree, reading stops."""
    good = write_recording(tmp_path / "good.bag", np.arange(12) / 30, np.arange(12) / 30)
    with Reader(good) as reader:
        conn = next(c for c in reader.connections if c.topic.endswith("Color_0/image/data"))
        entry = reader.indexes[conn.id][10]
        record = reader.chunks[entry.chunk_pos].datapos + entry.offset
    data = bytearray(good.read_bytes())
    at = record + (data.index(field, record) + len(field) - record if field else 0)
    data[at : at + len(replacement)] = replacement
    path = tmp_path / "altered.bag"
    path.write_bytes(bytes(data))
    with open_recording(path) as rec, pytest.raises(RecordingError) as info:
        sum(1 for _ in rec.iter_frames(align=False))
    message = str(info.value)
    assert "corrupt data while reading /device_0/sensor_1/Color_0/image/data" in message
    assert problem in message and str(path) in message
