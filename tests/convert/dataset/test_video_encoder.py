"""Our PyAV encoder against LeRobot's own streaming encoder: same codec options, same video, same stats."""

from __future__ import annotations

import itertools
from functools import partial
from pathlib import Path

import av
import numpy as np
import pytest
from lerobot.configs.video import RGBEncoderConfig, depth_encoder_defaults
from lerobot.datasets.compute_stats import DEFAULT_QUANTILES
from lerobot.datasets.video_utils import StreamingVideoEncoder

from lerobot_handshadow.convert.dataset.output_config import VIDEO_CODECS, OutputConfig
from lerobot_handshadow.convert.dataset.video_encoder import (
    STATS_QUANTILES,
    FrameStats,
    VideoEncoder,
    lerobot_depth_encoding,
    rgb_codec,
    rgb_encoding,
)
from lerobot_handshadow.convert.errors import ConversionError

PRESETS = {"h264": [None, "veryfast"], "hevc": [None, "ultrafast"], "libsvtav1": [None, "10"]}


@pytest.mark.parametrize("vcodec", VIDEO_CODECS)
def test_codec_options_are_lerobots(vcodec: str) -> None:
    for crf, preset, threads, gop in itertools.product([None, 23], PRESETS[vcodec], [None, 1, 2], [2, 10]):
        output = OutputConfig(vcodec=vcodec, crf=crf, preset=preset, encoder_threads=threads, gop=gop)
        lerobot = RGBEncoderConfig(**output.encoder_options())
        ours = rgb_codec(output)
        assert ours.vcodec == lerobot.vcodec and ours.pix_fmt == lerobot.pix_fmt
        assert ours.options == lerobot.get_codec_options(threads, as_strings=True), (crf, preset, threads)


def test_unsupported_codec_and_preset_are_refused_with_the_choices() -> None:
    with pytest.raises(ValueError, match="h264, hevc, libsvtav1"):
        OutputConfig(vcodec="mjpeg")
    with pytest.raises(ValueError, match="0-13"):
        OutputConfig(vcodec="libsvtav1", preset="ultrafast")


def _frames(n: int, h: int, w: int, seed: int = 0) -> list[np.ndarray]:
    """A moving gradient with noise: real content for the codec, every level present."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    frames = []
    for t in range(n):
        base = np.stack([(x + 4 * t) % 256, (y + 2 * t) % 256, (x + y + t) % 256], axis=-1)
        frames.append(np.clip(base + rng.integers(-20, 21, size=base.shape), 0, 255).astype(np.uint8))
    return frames


def _decoded(path: Path) -> list[np.ndarray]:
    with av.open(str(path)) as container:
        return [frame.to_ndarray() for frame in container.decode(video=0)]


def _lerobot_streaming(tmp_path: Path, key: str, frames: list[np.ndarray], **kwargs: object) -> tuple:
    encoder = StreamingVideoEncoder(fps=30, queue_maxsize=len(frames) + 1, **kwargs)
    depth_keys = [key] if frames[0].dtype == np.uint16 else []
    encoder.start_episode([key], tmp_path, depth_video_keys=depth_keys)
    for frame in frames:
        encoder.feed_frame(key, frame)
    return encoder.finish_episode()[key]


def _ours(tmp_path: Path, frames: list[np.ndarray], codec, levels: int) -> tuple:
    stats = FrameStats(channels=frames[0].shape[2], levels=levels)
    encoder = VideoEncoder("camera", tmp_path / "ours.mp4", 30, codec, stats, queue_frames=4)
    for frame in frames:
        encoder.put(frame)
    result = encoder.finish()
    assert encoder.frames == len(frames)
    return result


def _assert_stats_match(ours: dict, lerobot: dict, level: float) -> None:
    assert set(ours) == set(lerobot)
    assert ours["count"].tolist() == lerobot["count"].tolist()
    for key in ("min", "max", "mean", "std"):
        np.testing.assert_allclose(ours[key], lerobot[key], rtol=1e-4, err_msg=key)
    for key in ours.keys() - {"count", "min", "max", "mean", "std"}:  # LeRobot interpolates its bins
        np.testing.assert_allclose(ours[key], lerobot[key], atol=level, err_msg=key)


def test_rgb_video_and_statistics_equal_lerobots_streaming_encoder(tmp_path: Path) -> None:
    frames = _frames(24, 240, 320)  # ≥ 300 px: statistics on every 2nd pixel, as LeRobot samples
    output = OutputConfig()
    lerobot_path, lerobot_stats = _lerobot_streaming(
        tmp_path, "observation.images.cam", frames,
        rgb_encoder=RGBEncoderConfig(**output.encoder_options()), encoder_threads=output.encoder_threads,
    )
    path, stats = _ours(tmp_path, frames, partial(rgb_encoding, output), levels=256)
    ours, theirs = _decoded(path), _decoded(lerobot_path)
    assert len(ours) == len(theirs) == 24
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_array_equal(a, b)  # the same YUV planes: same conversion, same x264 settings
    assert list(STATS_QUANTILES) == DEFAULT_QUANTILES
    _assert_stats_match(stats, lerobot_stats, level=1.0)
    assert stats["count"][0] == 24 * 120 * 160


def test_depth_video_and_statistics_equal_lerobots_streaming_encoder(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    y, x = np.mgrid[0:240, 0:320]
    frames = [
        np.clip(400 + 3 * x + 2 * y + 10 * t + rng.integers(0, 30, size=x.shape), 0, 4000)
        .astype(np.uint16)[..., None]
        for t in range(12)
    ]
    lerobot_path, lerobot_stats = _lerobot_streaming(
        tmp_path, "observation.images.cam_depth", frames,
        depth_encoder=depth_encoder_defaults(), encoder_threads=1,
    )
    path, stats = _ours(tmp_path, frames, partial(lerobot_depth_encoding, 1), levels=1 << 16)
    for a, b in zip(_decoded(path), _decoded(lerobot_path), strict=True):
        np.testing.assert_array_equal(a, b)
    _assert_stats_match(stats, lerobot_stats, level=1.0)


def test_statistics_are_exact_order_statistics() -> None:
    frames = _frames(5, 48, 64, seed=4)  # < 300 px: every pixel
    stats = FrameStats(channels=3, levels=256)
    for frame in frames:
        stats.update(frame)
    pixels = np.concatenate([f.reshape(-1, 3) for f in frames]).astype(np.float64)
    result = stats.result()
    assert result is not None
    np.testing.assert_allclose(result["mean"], pixels.mean(axis=0))
    np.testing.assert_allclose(result["std"], pixels.std(axis=0))
    np.testing.assert_array_equal(result["min"], pixels.min(axis=0))
    np.testing.assert_array_equal(result["q50"], np.quantile(pixels, 0.5, axis=0, method="inverted_cdf"))
    np.testing.assert_array_equal(result["q99"], np.quantile(pixels, 0.99, axis=0, method="inverted_cdf"))
    one = FrameStats(channels=3, levels=256)
    one.update(frames[0])
    assert one.result() is None  # as LeRobot: no statistics of a single frame


def test_statistics_of_every_kth_frame_are_those_of_the_frames_sampled() -> None:
    frames = _frames(10, 48, 64, seed=5)
    every_third, sampled = FrameStats(3, 256, every_frames=3), FrameStats(3, 256)
    for frame in frames:
        every_third.update(frame)
    for frame in frames[::3]:  # frames 0, 3, 6, 9
        sampled.update(frame)
    ours, expected = every_third.result(), sampled.result()
    assert ours is not None and expected is not None and every_third.frames == 10
    assert ours.keys() == expected.keys()
    for key in ours:
        np.testing.assert_array_equal(ours[key], expected[key], err_msg=key)
    assert ours["count"][0] == 4 * 48 * 64
    with pytest.raises(ValueError, match="every_frames >= 1"):
        FrameStats(3, 256, every_frames=0)


def test_a_codec_that_fails_to_open_is_reported_with_its_options(tmp_path: Path) -> None:
    output = OutputConfig(preset="no_such_preset")
    encoder = VideoEncoder(
        "observation.images.cam", tmp_path / "v.mp4", 30, partial(rgb_encoding, output),
        FrameStats(3, 256), queue_frames=2,
    )
    with pytest.raises(ConversionError, match=r"observation\.images\.cam with h264 .*no_such_preset"):
        for frame in _frames(10, 48, 64):
            encoder.put(frame)
        encoder.finish()


def test_cancel_removes_the_file(tmp_path: Path) -> None:
    output = OutputConfig()
    encoder = VideoEncoder("cam", tmp_path / "v.mp4", 30, partial(rgb_encoding, output),
                           FrameStats(3, 256), queue_frames=2)
    for frame in _frames(3, 48, 64):
        encoder.put(frame)
    encoder.cancel()
    assert not (tmp_path / "v.mp4").exists()
