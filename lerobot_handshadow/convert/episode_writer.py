"""The LeRobotDataset under construction, written by one background thread while pass 1 runs.

All LeRobot calls run in the writer's single thread, in submission order. It creates the dataset
(importing LeRobot and torch, ≈ 5 s, overlaps the start of detection), then streams each
recording's colour frames into LeRobot's video encoder as soon as a :class:`FrameGate` admits them,
so that video encoding (one core) runs beside MediaPipe (the other core) instead of after it.
Frames are added with a placeholder action; :meth:`EpisodeWriter.save` puts the real actions and
states (known only after the offline retargeting) into the episode buffer before LeRobot writes it.
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from lerobot_handshadow.convert.bag_reader import open_recording
from lerobot_handshadow.convert.config import OutputConfig
from lerobot_handshadow.convert.dataset_writer import ROBOT_TYPE, SimView, dataset_features, frame_dict
from lerobot_handshadow.convert.errors import ConversionError
from lerobot_handshadow.convert.frame_gate import Fate, FrameGate
from lerobot_handshadow.convert.trajectory import Trajectory
from lerobot_handshadow.robot.so101 import ACTION_NAMES

logger = logging.getLogger(__name__)

ENCODER_LOGGER = "lerobot.datasets.video_utils"
"""LeRobot's streaming encoder warns on this logger when its queue is full and it drops a frame."""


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


class _DropCounter(logging.Handler):
    """Counts LeRobot's "dropped frame" warnings: a dropped frame would desynchronise video and table."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.count = 0

    def emit(self, record: logging.LogRecord) -> None:
        if "dropped" in record.getMessage():
            self.count += 1


class EpisodeWriter:
    """Owns the LeRobotDataset being written; every method only queues work for the writer thread."""

    def __init__(self, spec: DatasetSpec, progress: bool = True) -> None:
        self._spec = spec
        self._progress = progress
        self._executor = ThreadPoolExecutor(1, thread_name_prefix="handshadow-writer")
        self._error: BaseException | None = None
        self._dataset: Any = None
        self._drops = _DropCounter()
        self._submit(self._create)

    def _submit(self, fn: Callable[..., Any], *args: Any) -> Future:
        def run() -> Any:
            if self._error is not None:  # an earlier step failed: nothing more is written
                raise ConversionError("the dataset writer stopped after an earlier error") from self._error
            try:
                return fn(*args)
            except BaseException as err:
                self._error = err
                raise

        return self._executor.submit(run)

    def check(self) -> None:
        """Raise if the writer thread has failed (pass 1 calls this to stop early)."""
        if isinstance(self._error, Exception):
            raise ConversionError(f"writing the dataset failed: {self._error}") from self._error
        if self._error is not None:  # KeyboardInterrupt, SystemExit: as they are
            raise self._error

    def stream(self, bag: Path, gate: FrameGate, fps: float, sim_of: Trajectory | None = None) -> Future:
        """Queue: add the frames of ``bag`` that ``gate`` admits (timeline at ``fps``).

        ``sim_of``: the finished trajectory whose simulated view is rendered beside each frame
        (``output.sim_view``). The future's result is the (N,) timeline indices written.
        """
        return self._submit(self._stream, bag, gate, fps, sim_of)

    def save(self, trajectory: Trajectory, written: Future) -> Future:
        """Queue: give the streamed frames the trajectory's actions and save the episode."""
        return self._submit(self._save, trajectory, written)

    def close(self, failed: bool = False) -> None:
        """Wait for all queued work and finalise the dataset. With ``failed``, discard the open
        episode, finalise only to stop LeRobot's threads, and raise nothing of the writer's own."""
        try:
            done = self._executor.submit(self._finalize, failed)
            self._executor.shutdown(wait=True)
            error = done.exception()
        finally:
            logging.getLogger(ENCODER_LOGGER).removeHandler(self._drops)
        if not failed:
            self.check()
            if error is not None:
                raise error

    # -- writer thread ---------------------------------------------------------------------

    def _create(self) -> None:
        from lerobot.configs.video import RGBEncoderConfig
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        spec, output = self._spec, self._spec.output
        logging.getLogger(ENCODER_LOGGER).addHandler(self._drops)
        self._dataset = LeRobotDataset.create(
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

    def _stream(self, bag: Path, gate: FrameGate, fps: float, sim_of: Trajectory | None) -> np.ndarray:
        spec, output = self._spec, self._spec.output
        placeholder = np.zeros(len(ACTION_NAMES), dtype=np.float32)
        sim = SimView(output, spec.urdf) if sim_of is not None else None
        written: list[int] = []
        with open_recording(bag) as recording:
            frames = recording.iter_frames(fps=fps, with_depth=output.depth_video, align=output.depth_video)
            bar = tqdm(
                total=int(recording.duration_s * fps) + 1,
                desc=f"write {bag.name}",
                unit="frame",
                position=1,
                disable=not self._progress,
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
                    if sim is not None and sim_of is not None:
                        sim_rgb = sim.render(sim_of.q_rad[k], float(sim_of.gripper_rad[k]))
                    payload = frame_dict(
                        placeholder, placeholder, frame.color_rgb, frame.depth_m, spec.task, output, sim_rgb
                    )
                    self._dataset.add_frame(payload)
                    written.append(k)
            finally:
                frames.close()
                bar.close()
                if sim is not None:
                    sim.close()
        return np.asarray(written, dtype=np.int64)

    def _save(self, trajectory: Trajectory, written: Future) -> None:
        indices = written.result()
        kept = np.flatnonzero(trajectory.keep)
        if not np.array_equal(indices, kept):
            raise ConversionError(
                f"the video got timeline frames {_span(indices)} but the episode is frames {_span(kept)}"
            )
        if self._drops.count:
            raise ConversionError(
                f"LeRobot's video encoder could not keep up and dropped {self._drops.count} frame(s), so "
                "the video would not match the actions; convert again on a less loaded machine, or raise "
                "output.encoder_queue_frames"
            )
        action = trajectory.action[kept].astype(np.float32)
        state = np.vstack([action[:1], action[:-1]])  # the follower's position when the action was sent
        buffer = self._dataset.writer.episode_buffer
        buffer["action"] = list(action)
        buffer["observation.state"] = list(state)
        with without_image_embedding(self._dataset):
            self._dataset.save_episode()

    def _finalize(self, failed: bool) -> None:
        if self._dataset is None:
            return
        try:
            if failed and self._dataset.has_pending_frames():
                self._dataset.clear_episode_buffer()
        finally:
            self._dataset.finalize()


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
