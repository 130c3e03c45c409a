"""Episode videos encoded with PyAV as the frames come, before LeRobot is even imported.

LeRobot's own streaming encoder (``lerobot.datasets.video_utils.StreamingVideoEncoder``) can only
start once LeRobot and torch are imported (5–7 s), goes through PIL for every frame, and computes
histogram quantiles of every frame on its thread (≈ 5 ms/frame together). :class:`VideoEncoder`
writes the same video (same codec options, same RGB → YUV conversion in libswscale) from the first
frame on, with exact per-channel statistics from integer histograms (≈ 0.1 ms/frame).
:class:`EncodedEpisode` then hands the finished files to LeRobot's ``save_episode`` in the place of
LeRobot's encoder, through the interface ``save_episode`` and ``add_frame`` call.
"""

from __future__ import annotations

import queue
import shutil
import threading
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import av
import numpy as np

from lerobot_handshadow.convert.dataset.output_config import OutputConfig
from lerobot_handshadow.convert.errors import ConversionError

LEROBOT_DEFAULT_CRF = 30
"""``crf`` of LeRobot's ``VideoEncoderConfig`` when none is given."""
LEROBOT_SVTAV1_DEFAULT_PRESET = 12
"""``preset`` LeRobot gives ``libsvtav1`` when none is given (``LIBSVTAV1_DEFAULT_PRESET``)."""
LEROBOT_FAST_DECODE = 0
"""``fast_decode`` of LeRobot's ``VideoEncoderConfig`` (off; ``libsvtav1`` still gets it spelled out)."""
STATS_QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
"""Quantiles LeRobot stores per channel (``compute_stats.DEFAULT_QUANTILES``), as ``q01`` … ``q99``."""
STATS_TARGET_PX = 150
STATS_DOWNSAMPLE_ABOVE_PX = 300
"""LeRobot computes image statistics on every k-th pixel, k = long side // 150, for images of at
least 300 px (``compute_stats.auto_downsample_height_width``)."""

FrameConverter = Callable[[np.ndarray], av.VideoFrame]


@dataclass(frozen=True)
class VideoCodec:
    """An encoder as PyAV opens it: codec name, pixel format, codec options (strings)."""

    vcodec: str
    pix_fmt: str
    options: dict[str, str]


def rgb_codec(output: OutputConfig) -> VideoCodec:
    """The codec of ``output`` with the options LeRobot's ``RGBEncoderConfig(**output.encoder_options())
    .get_codec_options(output.encoder_threads)`` gives it (the tests check they are equal)."""
    crf = LEROBOT_DEFAULT_CRF if output.crf is None else output.crf
    options = {"g": str(output.gop), "crf": str(crf)}
    preset = output.preset
    if output.vcodec == "libsvtav1":
        options["preset"] = str(LEROBOT_SVTAV1_DEFAULT_PRESET) if preset is None else preset
        svtav1_params = [f"fast-decode={LEROBOT_FAST_DECODE}"]
        if output.encoder_threads is not None:
            svtav1_params.append(f"lp={output.encoder_threads}")
        options["svtav1-params"] = ":".join(svtav1_params)
    else:  # h264, hevc
        if preset is not None:
            options["preset"] = preset
        if output.encoder_threads is not None:
            options["threads"] = str(output.encoder_threads)
    return VideoCodec(output.vcodec, output.pix_fmt, options)


def rgb_frame(image_hwc: np.ndarray) -> av.VideoFrame:
    """(H, W, 3) uint8 RGB → a PyAV frame (the encoder converts it to its pixel format)."""
    return av.VideoFrame.from_ndarray(np.ascontiguousarray(image_hwc), format="rgb24")


def rgb_encoding(output: OutputConfig) -> tuple[VideoCodec, FrameConverter]:
    """The colour videos' codec (:func:`rgb_codec`) and frame converter, as :class:`VideoEncoder`
    takes them."""
    return rgb_codec(output), rgb_frame


def lerobot_depth_encoding(encoder_threads: int | None) -> tuple[VideoCodec, FrameConverter]:
    """LeRobot's default depth encoder and its 12-bit depth quantiser (imports LeRobot and torch)."""
    from lerobot.configs.video import depth_encoder_defaults
    from lerobot.datasets.depth_utils import quantize_depth

    config = depth_encoder_defaults()
    options = config.get_codec_options(encoder_threads, as_strings=True)
    codec = VideoCodec(config.vcodec, config.pix_fmt, options)

    def convert(depth_mm: np.ndarray) -> av.VideoFrame:
        return quantize_depth(
            depth_mm, depth_min=config.depth_min, depth_max=config.depth_max, shift=config.shift,
            use_log=config.use_log, video_backend=config.video_backend,
        )

    return codec, convert


class FrameStats:
    """Per-channel min, max, mean, std and quantiles of an integer image stream.

    Exact, from one histogram of every value per channel, over the pixels LeRobot samples
    (:data:`STATS_TARGET_PX`) of every ``every_frames``-th frame (the first, then every k-th);
    returned in the layout of LeRobot's ``RunningQuantileStats`` (pixel units; LeRobot divides RGB
    by 255 itself). ``every_frames=1`` gives the statistics of LeRobot's streaming encoder, which
    counts every frame; its offline ``compute_episode_stats`` samples 100 frames of an episode of up
    to 464 frames, ``n ** 0.75`` of a longer one.
    """

    def __init__(self, channels: int, levels: int, every_frames: int = 1) -> None:
        if every_frames < 1:
            raise ValueError(f"FrameStats needs every_frames >= 1, got {every_frames}")
        self.levels = levels
        self.every_frames = every_frames
        self._histogram = np.zeros((channels, levels), dtype=np.int64)
        self.frames = 0

    def update(self, image_hwc: np.ndarray) -> None:
        """Add one (H, W, C) frame (counted if it is one of the sampled frames)."""
        self.frames += 1
        if (self.frames - 1) % self.every_frames:
            return
        h, w = image_hwc.shape[:2]
        step = max(h, w) // STATS_TARGET_PX if max(h, w) >= STATS_DOWNSAMPLE_ABOVE_PX else 1
        sampled = image_hwc[::step, ::step]
        for channel, histogram in enumerate(self._histogram):  # C channels: 3 calls of 0.06 ms
            histogram += np.bincount(sampled[..., channel].ravel(), minlength=self.levels)

    def result(self) -> dict[str, np.ndarray] | None:
        """The statistics, or ``None`` below two frames added (as LeRobot's streaming encoder)."""
        if self.frames < 2:
            return None
        histogram = self._histogram
        values = np.arange(self.levels, dtype=np.float64)
        count = histogram.sum(axis=1)
        mean = histogram @ values / count
        variance = histogram @ values**2 / count - mean**2
        cumulative = np.cumsum(histogram, axis=1)
        present = histogram > 0
        stats = {
            "min": np.argmax(present, axis=1).astype(np.float64),
            "max": (self.levels - 1 - np.argmax(present[:, ::-1], axis=1)).astype(np.float64),
            "mean": mean,
            "std": np.sqrt(np.maximum(variance, 0.0)),
            "count": np.array([int(count[0])]),
        }
        for q in STATS_QUANTILES:
            rank = np.array([np.searchsorted(c, q * n) for c, n in zip(cumulative, count, strict=True)])
            stats[f"q{round(q * 100):02d}"] = rank.astype(np.float64)
        return stats


class VideoEncoder:
    """Encodes one camera's frames into ``path`` (MP4) on its own thread, with their statistics.

    ``codec`` gives the codec and the frame converter; it is called on the encoder thread before the
    first frame (so a codec that needs LeRobot imports it there). :meth:`put` blocks while
    ``queue_frames`` frames wait: no frame is ever dropped.
    """

    def __init__(
        self,
        name: str,
        path: Path,
        fps: int,
        codec: Callable[[], tuple[VideoCodec, FrameConverter]],
        stats: FrameStats,
        queue_frames: int,
    ) -> None:
        self.name = name
        self.path = path
        self.stats = stats
        self.frames = 0
        self._fps = fps
        self._codec = codec
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=queue_frames)
        self._error: BaseException | None = None
        self._codec_text = "its codec"
        self._cancelled = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"encode-{name}", daemon=True)
        self._thread.start()

    def put(self, image: np.ndarray) -> None:
        """Queue one frame (kept as given: pass an array nobody writes to afterwards)."""
        while True:
            self._raise_if_failed()
            try:
                self._queue.put(image, timeout=0.1)
                return
            except queue.Full:
                continue

    def finish(self) -> tuple[Path, dict[str, np.ndarray] | None]:
        """Flush and close the file; its path and the statistics (raises if encoding failed)."""
        self._put_end()
        self._thread.join()
        self._raise_if_failed()
        return self.path, self.stats.result()

    def _put_end(self) -> None:
        while self._thread.is_alive():
            try:
                self._queue.put(None, timeout=0.1)
                return
            except queue.Full:
                continue

    def cancel(self) -> None:
        """Stop encoding and delete the file."""
        self._cancelled.set()
        self._put_end()
        self._thread.join()
        self.path.unlink(missing_ok=True)

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise ConversionError(
                f"encoding {self.name} with {self._codec_text} failed: {self._error}"
            ) from self._error

    def _run(self) -> None:
        av.logging.set_level(av.logging.WARNING)  # not x264's statistics of every file
        try:
            codec, convert = self._codec()
            self._codec_text = f"{codec.vcodec} {codec.pix_fmt} {codec.options}"
            with av.open(str(self.path), "w") as container:
                stream: Any = None
                while not self._cancelled.is_set():
                    image = self._queue.get()
                    if image is None:
                        break
                    if stream is None:
                        stream = container.add_stream(codec.vcodec, self._fps, options=codec.options)
                        stream.pix_fmt = codec.pix_fmt
                        stream.height, stream.width = image.shape[:2]
                        stream.time_base = Fraction(1, self._fps)
                    frame = convert(image)
                    frame.pts = self.frames
                    frame.time_base = Fraction(1, self._fps)
                    container.mux(stream.encode(frame))
                    self.stats.update(image)
                    self.frames += 1
                if stream is not None:
                    container.mux(stream.encode())
        except BaseException as err:  # reported to the producer by put()/finish()
            self._error = err
            while True:  # unblock a producer waiting in put()
                try:
                    self._queue.get_nowait()
                except queue.Empty:
                    break


class EncodedEpisode:
    """Already encoded videos of one episode, in the place of LeRobot's ``StreamingVideoEncoder``.

    LeRobot's ``add_frame`` starts an episode and feeds every frame to its streaming encoder; its
    ``save_episode`` then takes ``{video_key: (mp4 path, statistics)}`` from ``finish_episode`` and
    moves the files into the dataset. This object answers the same calls with the files of
    :class:`VideoEncoder` and checks that LeRobot saw as many frames as each video holds.
    """

    def __init__(self, videos: dict[str, tuple[Path, dict[str, np.ndarray] | None]], frames: int) -> None:
        self.videos = videos
        self.frames = frames
        self._fed = dict.fromkeys(videos, 0)

    def start_episode(
        self, video_keys: list[str], temp_dir: Path, depth_video_keys: list[str] | None = None
    ) -> None:
        if sorted(video_keys) != sorted(self.videos):
            raise ConversionError(
                f"the dataset has videos {sorted(video_keys)}, encoded were {sorted(self.videos)}"
            )
        self._fed = dict.fromkeys(self.videos, 0)

    def feed_frame(self, video_key: str, image: np.ndarray) -> None:
        self._fed[video_key] += 1

    def finish_episode(self) -> dict[str, tuple[Path, dict[str, np.ndarray] | None]]:
        short = {key: fed for key, fed in self._fed.items() if fed != self.frames}
        if short:
            raise ConversionError(f"the episode table has {short} frames, the videos {self.frames}")
        return self.videos

    def cancel_episode(self) -> None:
        for path, _ in self.videos.values():
            shutil.rmtree(path.parent, ignore_errors=True)

    def close(self) -> None:
        """Nothing runs: the videos were finished before."""
