"""The LeRobotDataset under construction, written by a child process while pass 1 runs.

Pass 1 (MediaPipe, numpy) and LeRobot's writing (its imports, ``add_frame``, its encoder thread's
PIL and numpy work) both need the GIL: as threads of one process they shared ≈ 1.1 cores. The
writer process imports LeRobot (≈ 5 s, while detection starts), decodes each recording again
itself and streams the frames that will be in the episode into LeRobot's video encoder on the
other core. Which frames those are, a :class:`FrameGate` in the child decides from pass 1's
accepted frames (one small message per accepted frame). Frames are added with a placeholder
action; :meth:`EpisodeWriter.save` sends the actions, which the child puts into the episode buffer
before LeRobot writes it. All LeRobot calls run in one thread of the child, in the order sent.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from lerobot_handshadow.convert.bag_reader import open_recording
from lerobot_handshadow.convert.config import OutputConfig
from lerobot_handshadow.convert.dataset_writer import ROBOT_TYPE, SimView, dataset_features, frame_dict
from lerobot_handshadow.convert.errors import ConversionError
from lerobot_handshadow.convert.frame_gate import Fate, FrameGate
from lerobot_handshadow.robot.so101 import ACTION_NAMES

logger = logging.getLogger(__name__)

ENCODER_LOGGER = "lerobot.datasets.video_utils"
"""LeRobot's streaming encoder warns on this logger when its queue is full and it drops a frame."""
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


@dataclass(frozen=True)
class DatasetSpec:
    """What the dataset is: where LeRobot writes it, its rate, image size and contents."""

    repo_id: str
    root: Path
    """Folder LeRobot creates and writes (the converter's staging folder)."""
    fps: int
    height: int
    width: int
    """Colour image size (px)."""
    output: OutputConfig
    task: str
    urdf: str | None = None
    """SO-101 URDF of the optional simulated view."""


class EpisodeWriter:
    """Parent-side handle of the writer process; every call only sends it work, in order."""

    def __init__(self, spec: DatasetSpec, progress: bool = True) -> None:
        context = multiprocessing.get_context("spawn")  # no fork of a process running threads
        self._conn, child_conn = context.Pipe()
        log_level = logging.getLogger().getEffectiveLevel()
        self._process = context.Process(
            target=_child_main,
            args=(child_conn, spec, progress, log_level),
            name="handshadow-writer",
            daemon=True,
        )
        self._process.start()
        child_conn.close()
        self._error: str | None = None
        self._created = False
        self._closed = False

    def stream(
        self,
        bag: Path,
        fps: float,
        trim_ends: bool,
        keep: np.ndarray | None = None,
        sim_q: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Start streaming the frames of ``bag`` (timeline at ``fps``) into a new episode.

        Which frames: decided by :meth:`observe` / :meth:`finish` (a live :class:`FrameGate` with
        ``trim_ends``), or by the finished mask ``keep`` (T,). ``sim_q``: arm joints (T, 5) and
        gripper (T,) in rad to render the simulated view beside each frame (``output.sim_view``).
        """
        self._send("stream", bag, fps, trim_ends, keep, sim_q)

    def observe(self, index: int) -> None:
        """Pass 1 accepted the hand of timeline frame ``index`` (frames in timeline order)."""
        self._send("observe", index)

    def finish(self) -> None:
        """Pass 1 is done with the recording being streamed."""
        self._send("finish")

    def abort(self) -> None:
        """The recording being streamed failed: stop streaming it."""
        self._send("abort")

    def save(self, action: np.ndarray, kept: np.ndarray) -> None:
        """Give the streamed frames their actions (N, 6), for timeline frames ``kept`` (N,), and save."""
        self._send("save", np.asarray(action, dtype=np.float32), np.asarray(kept, dtype=np.int64))

    def check(self) -> None:
        """Raise if the writer has failed (pass 1 calls this to stop early)."""
        while self._error is None and self._conn.poll(0):
            self._receive()
        if self._error is None and not self._process.is_alive():
            self._error = f"the writer process exited with code {self._process.exitcode}"
        if self._error is not None:
            raise ConversionError(f"writing the dataset failed: {self._error}")

    def wait_created(self) -> None:
        """Block until LeRobot has created the dataset folder (``DatasetSpec.root``), so that other
        files may be written into it while the writer works on."""
        while not self._created:
            self.check()
            if self._conn.poll(0.1):
                self._receive()

    def close(self, failed: bool = False) -> None:
        """Wait for all work sent and finalise the dataset. With ``failed``, discard the open
        episode, finalise only to stop LeRobot's threads, and raise nothing of the writer's own."""
        if self._closed:
            return
        self._closed = True
        try:
            self._send("close", failed)
            while self._process.is_alive() or self._conn.poll(0):
                if self._conn.poll(0.5) and self._receive() == "closed":
                    break
        except (BrokenPipeError, EOFError, ConnectionResetError):
            pass  # the child is gone; its exit code tells below
        finally:
            self._process.join(timeout=30)
            if self._process.is_alive():
                self._process.kill()
                self._process.join()
            self._conn.close()
        if not failed:
            if self._error is None and self._process.exitcode != 0:
                self._error = f"the writer process exited with code {self._process.exitcode}"
            if self._error is not None:
                raise ConversionError(f"writing the dataset failed: {self._error}")

    def _send(self, *message: Any) -> None:
        try:
            self._conn.send(message)
        except (BrokenPipeError, ConnectionResetError):
            self.check()  # the child died: say why
            raise

    def _receive(self) -> str:
        kind, *rest = self._conn.recv()
        if kind == "error" and self._error is None:
            self._error = rest[0]
        self._created |= kind == "created"
        return kind


# -- the writer process -------------------------------------------------------------------------


def _child_main(conn: Connection, spec: DatasetSpec, progress: bool, log_level: int) -> None:
    """Entry point of the writer process: dataset work in one thread, messages in this one."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's; it then closes us
    logging.basicConfig(level=log_level, format=LOG_FORMAT, datefmt="%H:%M:%S")
    send_lock = threading.Lock()

    def report(*message: Any) -> None:
        with send_lock:
            conn.send(message)

    writer = _DatasetWriter(spec, progress)
    work = ThreadPoolExecutor(1, thread_name_prefix="handshadow-dataset")
    failed: list[bool] = []

    def run(step: Callable[..., None], *args: Any) -> None:
        if failed:
            return  # an earlier step failed: nothing more is written
        try:
            step(*args)
        except Exception as err:
            failed.append(True)
            logger.debug("writer step %s failed", step.__name__, exc_info=True)
            own = isinstance(err, ConversionError)
            report("error", str(err) if own else f"{type(err).__name__}: {err}")

    work.submit(run, writer.create)
    work.submit(run, report, "created")
    gate: FrameGate | None = None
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
                work.submit(run, writer.stream, bag, gate, fps, sim_q)
            elif kind == "save":
                work.submit(run, writer.save, *args)
            elif kind == "close":
                (close_failed,) = args
                if close_failed and gate is not None:
                    gate.abort()
                work.submit(writer.finalize, close_failed or bool(failed)).result()
                break
    finally:
        work.shutdown(wait=True)
        with contextlib.suppress(OSError):
            report("closed")
        conn.close()


class _DropCounter(logging.Handler):
    """Counts LeRobot's "dropped frame" warnings: a dropped frame would desynchronise video and table."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        if "dropped" in record.getMessage():
            self.count += 1


class _DatasetWriter:
    """The child's LeRobotDataset and the episode being streamed into it."""

    def __init__(self, spec: DatasetSpec, progress: bool) -> None:
        self.spec = spec
        self.progress = progress
        self.dataset: Any = None
        self.written = np.zeros(0, dtype=np.int64)
        self.drops = _DropCounter()

    def create(self) -> None:
        from lerobot.configs.video import RGBEncoderConfig
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        spec, output = self.spec, self.spec.output
        logging.getLogger(ENCODER_LOGGER).addHandler(self.drops)
        self.dataset = LeRobotDataset.create(
            spec.repo_id,
            fps=spec.fps,
            features=dataset_features(spec.height, spec.width, output),
            root=spec.root,
            robot_type=ROBOT_TYPE,
            use_videos=True,
            video_backend="pyav",  # decoding backend; skips LeRobot's noisy torchcodec probe
            rgb_encoder=RGBEncoderConfig(**output.encoder_options()),
            streaming_encoding=True,
            encoder_queue_maxsize=output.encoder_queue_frames,
            encoder_threads=output.encoder_threads,
        )
        # Imports done: from now on this thread, and the encoder threads LeRobot starts from it,
        # yield the CPU to detection.
        os.nice(output.writer_niceness)

    def stream(
        self, bag: Path, gate: FrameGate, fps: float, sim_q: tuple[np.ndarray, np.ndarray] | None
    ) -> None:
        spec, output = self.spec, self.spec.output
        placeholder = np.zeros(len(ACTION_NAMES), dtype=np.float32)
        sim = SimView(output, spec.urdf) if sim_q is not None else None
        written: list[int] = []
        with open_recording(bag) as recording:
            frames = recording.iter_frames(fps=fps, with_depth=output.depth_video, align=output.depth_video)
            bar = tqdm(
                total=int(recording.duration_s * fps) + 1,
                desc=f"write {bag.name}",
                unit="frame",
                position=1,
                disable=not self.progress,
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
                    sim_rgb = None
                    if sim is not None and sim_q is not None:
                        sim_rgb = sim.render(sim_q[0][k], float(sim_q[1][k]))
                    payload = frame_dict(
                        placeholder, placeholder, frame.color_rgb, frame.depth_m, spec.task, output, sim_rgb
                    )
                    _wait_for_encoder_room(self.dataset)
                    self.dataset.add_frame(payload)
                    written.append(k)
            finally:
                frames.close()
                bar.close()
                if sim is not None:
                    sim.close()
        self.written = np.asarray(written, dtype=np.int64)

    def save(self, action: np.ndarray, kept: np.ndarray) -> None:
        if not np.array_equal(self.written, kept):
            raise ConversionError(
                f"the video got timeline frames {_span(self.written)} but the episode is frames {_span(kept)}"
            )
        if self.drops.count:
            raise ConversionError(
                f"LeRobot's video encoder could not keep up and dropped {self.drops.count} frame(s), so "
                "the video would not match the actions; convert again on a less loaded machine, or raise "
                "output.encoder_queue_frames"
            )
        state = np.vstack([action[:1], action[:-1]])  # the follower's position when the action was sent
        buffer = self.dataset.writer.episode_buffer
        buffer["action"] = list(action)
        buffer["observation.state"] = list(state)
        with without_image_embedding(self.dataset):
            self.dataset.save_episode()

    def finalize(self, failed: bool) -> None:
        if self.dataset is None:
            return
        try:
            if failed and self.dataset.has_pending_frames():
                self.dataset.clear_episode_buffer()
        finally:
            self.dataset.finalize()


def _wait_for_encoder_room(dataset: Any, poll_s: float = 0.002) -> None:
    """Block while LeRobot's streaming encoder queues are full.

    LeRobot's ``feed_frame`` drops a frame when its queue stays full for 0.1 s (it is made for live
    cameras, which cannot wait); a converter can, so it waits here instead. This reads LeRobot 0.6's
    private ``_streaming_encoder._frame_queues``; without them it does not wait, and the drop count
    still fails the conversion rather than write a video that misses frames.
    """
    encoder = getattr(dataset.writer, "_streaming_encoder", None)
    for frame_queue in getattr(encoder, "_frame_queues", {}).values():
        while frame_queue.full():
            time.sleep(poll_s)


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
