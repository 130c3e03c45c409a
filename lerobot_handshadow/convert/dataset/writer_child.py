"""The writer process itself: LeRobot in one thread, episode videos in another, messages from the parent.

The parent side is :class:`~lerobot_handshadow.convert.dataset.episode_writer.EpisodeWriter`; the
process is started by :mod:`.writer_process` and runs :func:`child_main`. It decodes each recording
again itself and encodes the frames a :class:`FrameGate` keeps (:mod:`.video_encoder`), then adds
the episode's rows to LeRobot and hands it the finished videos.
"""

from __future__ import annotations

import contextlib
import inspect
import logging
import os
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from multiprocessing.connection import Connection
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm import tqdm

from lerobot_handshadow.console import configure_logging
from lerobot_handshadow.convert.dataset.dataset_writer import (
    ROBOT_TYPE,
    SimView,
    camera_images,
    dataset_features,
)
from lerobot_handshadow.convert.dataset.fast_exit import exit_now
from lerobot_handshadow.convert.dataset.spec import DatasetSpec
from lerobot_handshadow.convert.errors import ConversionError
from lerobot_handshadow.convert.recording.bag_chunks import watch_recordings
from lerobot_handshadow.convert.recording.frame_gate import Fate, FrameGate
from lerobot_handshadow.convert.recording.sources import open_recording

if TYPE_CHECKING:
    from lerobot_handshadow.convert.dataset.video_encoder import VideoEncoder

logger = logging.getLogger(__name__)


@dataclass
class EpisodeVideos:
    """One episode's finished videos: which timeline frames they hold, and per video key its file,
    statistics and an image of the key's shape and dtype (what LeRobot's ``add_frame`` validates)."""

    written: np.ndarray
    """(N,) timeline frame indices, in order."""
    videos: dict[str, tuple[Path, dict[str, np.ndarray] | None]]
    templates: dict[str, np.ndarray]


def child_main(conn: Connection, progress: bool, log_level: int) -> None:
    """Entry point of the writer process: LeRobot in one thread, videos in another, messages here.

    The first message is ``("spec", DatasetSpec)``; a parent that closes the pipe before sending it
    ends the process, which has written nothing.
    """
    watch_recordings()  # a recording truncated while mapped fails its reading, not this process
    configure_logging(log_level)
    # tqdm's default lock is a multiprocessing semaphore, which the exit below would leave to the
    # resource tracker (a "leaked semaphore" warning); the bars of this process need a thread lock.
    tqdm.set_lock(threading.RLock())
    send_lock = threading.Lock()

    def report(*message: Any) -> None:
        with send_lock:
            conn.send(message)

    work = ThreadPoolExecutor(1, thread_name_prefix="handshadow-dataset")
    failed: list[bool] = []

    def run(step: Callable[..., Any], *args: Any) -> Any:
        if failed:
            return None  # an earlier step failed: nothing more is written
        try:
            return step(*args)
        except Exception as err:
            failed.append(True)
            logger.debug("writer step %s failed", getattr(step, "__name__", step), exc_info=True)
            own = isinstance(err, ConversionError)
            report("error", str(err) if own else f"{type(err).__name__}: {err}")
            return None

    work.submit(run, _import_lerobot)  # before the dataset is known: the longest step of all
    try:
        kind, *args = conn.recv()
    except EOFError:
        kind, args = "stop", []
    if kind != "spec":  # never given a dataset: nothing to write, nothing to wait for
        conn.close()
        exit_now(0)
    (spec,) = args
    writer = _DatasetWriter(spec)
    # Videos (and the encoder threads they start) yield to detection; importing LeRobot does not,
    # since on a short recording it is the last thing to finish.
    streams = ThreadPoolExecutor(
        1, thread_name_prefix="handshadow-video", initializer=os.nice, initargs=(spec.output.writer_niceness,)
    )
    work.submit(run, writer.create)
    work.submit(run, report, "created")
    gate: FrameGate | None = None
    episode: Future[EpisodeVideos | None] | None = None
    episodes = 0
    try:
        while True:
            try:
                kind, *args = conn.recv()
            except EOFError:  # the parent is gone
                kind, args = "close", [True]
            if kind == "observe" and gate is not None:
                gate.observe(args[0], True)
            elif kind == "finish" and gate is not None:
                gate.finish()
            elif kind == "abort" and gate is not None:
                gate.abort()
            elif kind == "stream":
                bag, fps, trim_ends, keep, sim_q = args
                gate = FrameGate(trim_ends) if keep is None else FrameGate.decided(keep)
                folder = spec.scratch / f"episode_{episodes:06d}"
                episodes += 1
                stream = partial(_stream_videos, spec, bag, gate, fps, sim_q, folder, progress)
                episode = streams.submit(run, stream)
            elif kind == "save" and episode is not None:
                work.submit(run, writer.save, episode, *args)
            elif kind == "close":
                (close_failed,) = args
                if close_failed and gate is not None:
                    gate.abort()
                streams.shutdown(wait=True)
                work.submit(writer.finalize, close_failed or bool(failed)).result()
                break
    finally:
        streams.shutdown(wait=True)
        work.shutdown(wait=True)
        with contextlib.suppress(OSError):
            report("closed")
        conn.close()
    exit_now(0)  # all written and reported


def _import_lerobot() -> None:
    started = time.perf_counter()
    import lerobot.datasets.lerobot_dataset  # noqa: F401  (what _DatasetWriter.create needs)

    logger.debug("LeRobot imported in %.1f s", time.perf_counter() - started)


def _stream_videos(
    spec: DatasetSpec,
    bag: Path,
    gate: FrameGate,
    fps: float,
    sim_q: tuple[np.ndarray, np.ndarray] | None,
    folder: Path,
    progress: bool,
) -> EpisodeVideos | None:
    """Decode ``bag`` and encode the frames ``gate`` keeps into one video per camera in ``folder``
    (``None`` if the gate was aborted: nothing is kept)."""
    output = spec.output
    sim = SimView(output, spec.urdf) if sim_q is not None else None
    encoders: dict[str, VideoEncoder] = {}
    templates: dict[str, np.ndarray] = {}
    written: list[int] = []
    done = False
    with open_recording(bag, spec.recording) as recording:
        frames = recording.iter_frames(fps=fps, with_depth=output.depth_video, align=output.depth_video)
        bar = tqdm(
            total=int(recording.duration_s * fps) + 1,
            desc=f"write {bag.name}",
            unit="frame",
            position=1,
            disable=not progress,
        )
        try:
            for frame in frames:
                fate = gate.wait(frame.index)
                if fate is Fate.END:
                    break
                bar.update()
                if fate is Fate.SKIP:
                    continue
                k = frame.index
                sim_rgb = sim.render(sim_q[0][k], float(sim_q[1][k])) if sim and sim_q else None
                for key, image in camera_images(frame.color_rgb, frame.depth_m, output, sim_rgb).items():
                    if key not in encoders:
                        encoders[key] = _encoder(key, image, folder, spec)
                        templates[key] = np.broadcast_to(np.zeros(1, image.dtype), image.shape)
                    encoders[key].put(image)
                written.append(k)
            if not gate.aborted:
                videos = {key: encoder.finish() for key, encoder in encoders.items()}
                done = True
                logger.debug("%s: %d frames encoded", bag.name, len(written))
        finally:
            frames.close()
            bar.close()
            if sim is not None:
                sim.close()
            if not done:
                for encoder in encoders.values():
                    encoder.cancel()
    if not done:
        return None
    return EpisodeVideos(np.asarray(written, dtype=np.int64), videos, templates)


def _encoder(key: str, image: np.ndarray, folder: Path, spec: DatasetSpec) -> VideoEncoder:
    """The encoder of video feature ``key``, whose first frame is ``image``."""
    # PyAV only here: the parent process, which imports this module too, never encodes.
    from lerobot_handshadow.convert.dataset.video_encoder import (
        FrameStats,
        VideoEncoder,
        lerobot_depth_encoding,
        rgb_encoding,
    )

    path = folder / key / "video.mp4"  # LeRobot moves the file, then removes its folder
    path.parent.mkdir(parents=True)
    output = spec.output
    if image.dtype == np.uint16:  # camera_images: depth in mm, colour as uint8
        codec = partial(lerobot_depth_encoding, output.encoder_threads)
    else:
        codec = partial(rgb_encoding, output)
    levels = 1 << (8 * image.dtype.itemsize)
    stats = FrameStats(channels=image.shape[2], levels=levels, every_frames=output.stats_every_frames)
    return VideoEncoder(key, path, spec.fps, codec, stats, output.encoder_queue_frames)


class _DatasetWriter:
    """The child's LeRobotDataset; episodes are added with their finished videos."""

    def __init__(self, spec: DatasetSpec) -> None:
        self.spec = spec
        self.dataset: Any = None

    def create(self) -> None:
        started = time.perf_counter()
        from lerobot.configs.video import RGBEncoderConfig
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        spec, output = self.spec, self.spec.output
        self.dataset = LeRobotDataset.create(
            spec.repo_id,
            fps=spec.fps,
            features=dataset_features(spec.height, spec.width, output),
            root=spec.root,
            robot_type=ROBOT_TYPE,
            use_videos=True,
            video_backend="pyav",  # decoding backend; skips LeRobot's noisy torchcodec probe
            rgb_encoder=RGBEncoderConfig(**output.encoder_options()),
            streaming_encoding=True,  # save_episode takes finished videos (EncodedEpisode)
            encoder_threads=output.encoder_threads,
            **never_drop_frames(LeRobotDataset.create),
        )
        logger.debug("dataset created in %.2f s", time.perf_counter() - started)

    def save(self, episode: Future[EpisodeVideos | None], action: np.ndarray, kept: np.ndarray) -> None:
        videos = episode.result()
        if videos is None:
            return  # streaming failed and said why
        started = time.perf_counter()
        if not np.array_equal(videos.written, kept):
            raise ConversionError(
                f"the video got timeline frames {_span(videos.written)} but the episode is frames "
                f"{_span(kept)}"
            )
        writer = self.dataset.writer
        if not hasattr(writer, "_streaming_encoder"):
            raise ConversionError(
                "this LeRobot version takes no finished videos (no writer._streaming_encoder)"
            )
        from lerobot_handshadow.convert.dataset.video_encoder import EncodedEpisode

        writer._streaming_encoder = EncodedEpisode(videos.videos, len(kept))
        state = np.vstack([action[:1], action[:-1]])  # the follower's position when the action was sent
        for action_t, state_t in zip(action, state, strict=True):
            self.dataset.add_frame(
                {"action": action_t, "observation.state": state_t, "task": self.spec.task, **videos.templates}
            )
        with without_image_embedding(self.dataset):
            self.dataset.save_episode()
        logger.debug("episode of %d frames saved in %.2f s", len(kept), time.perf_counter() - started)

    def finalize(self, failed: bool) -> None:
        if self.dataset is None:
            return
        try:
            if failed and self.dataset.has_pending_frames():
                self.dataset.clear_episode_buffer()
        finally:
            self.dataset.finalize()


def never_drop_frames(create: Callable[..., Any]) -> dict[str, bool]:
    """``LeRobotDataset.create``'s option that keeps a full streaming encoder from dropping frames
    (LeRobot >= 0.7, ``encoder_drop_on_full``, True by default for live capture); empty for a LeRobot
    without it, which never drops. We write offline: every frame must be in the video."""
    if "encoder_drop_on_full" in inspect.signature(create).parameters:
        return {"encoder_drop_on_full": False}
    return {}


@contextlib.contextmanager
def without_image_embedding(dataset: Any) -> Iterator[None]:
    """Skip LeRobot's image-embedding pass in ``save_episode`` for a dataset without image features.

    LeRobot 0.6's ``save_episode`` runs ``io_utils.embed_images`` over the episode table row by row
    (``datasets.map``, not batched; 1–2 ms per frame here, the largest per-frame cost after detection
    and encoding) to inline image files into the parquet. A dataset whose cameras are all videos has
    no such files, and the pass returns the table unchanged.
    """
    import lerobot.datasets.dataset_writer as lerobot_writer

    has_images = any(feature["dtype"] == "image" for feature in dataset.features.values())
    if has_images or not hasattr(lerobot_writer, "embed_images"):
        yield
        return
    original = lerobot_writer.embed_images
    lerobot_writer.embed_images = _unchanged
    try:
        yield
    finally:
        lerobot_writer.embed_images = original


def _unchanged(table: Any) -> Any:
    return table


def _span(indices: np.ndarray) -> str:
    return f"{indices[0]}..{indices[-1]} ({len(indices)})" if len(indices) else "none"
