"""The LeRobotDataset under construction, written by a child process while pass 1 runs.

Pass 1 (MediaPipe, numpy) and LeRobot's writing both need the GIL: as threads of one process they
shared ≈ 1.1 cores. The writer process decodes each recording again itself and encodes the frames
that will be in the episode (:mod:`video_encoder`, from the first frame on) on the other core, while
it imports LeRobot (5–7 s) on the side. Which frames those are, a :class:`FrameGate` in the child
decides from pass 1's accepted frames (one small message per accepted frame).
:meth:`EpisodeWriter.save` sends the actions; the child then adds the episode's rows to LeRobot and
hands it the finished videos (:class:`EncodedEpisode`). LeRobot calls run in one thread of the
child, episode videos in another, each in the order sent.

The process is started before its dataset is known and imports LeRobot at once; the command line
starts it before its own imports (:mod:`writer_process`), so that this import, the converter's longest
fixed cost, overlaps everything else.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lerobot_handshadow.convert.dataset.spec import DatasetSpec
from lerobot_handshadow.convert.dataset.writer_process import WriterProcess, take_warm
from lerobot_handshadow.convert.errors import DatasetWriteError

if TYPE_CHECKING:
    pass

logger = logging.getLogger(__name__)


class EpisodeWriter:
    """Parent-side handle of the writer process; every call only sends it work, in order.

    Takes the process started by an enclosing :func:`~writer_process.warm_writer` if there is one,
    else starts one.
    """

    def __init__(self, spec: DatasetSpec, progress: bool = True) -> None:
        process = take_warm(progress) or WriterProcess(progress)
        self._conn, self._process = process.conn, process.process
        self._error: str | None = None
        self._created = False
        self._closed = False
        self._close_sent = False
        self._send("spec", spec)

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
            raise DatasetWriteError(f"writing the dataset failed: {self._error}")

    def wait_created(self) -> None:
        """Block until LeRobot has created the dataset folder (``DatasetSpec.root``), so that other
        files may be written into it while the writer works on."""
        self.check()  # reads every message already sent, "created" too
        while not self._created:
            self._conn.poll(0.1)  # until the next message (or 0.1 s, to notice a dead child)
            self.check()

    def close(self, failed: bool = False) -> None:
        """Wait for all work sent and finalise the dataset. With ``failed``, discard the open
        episode, finalise only to stop LeRobot's threads, and raise nothing of the writer's own."""
        if self._closed:
            return
        try:
            if not self._close_sent:  # a close cut short by a stop signal waits again when called again
                self._close_sent = True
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
            self._closed = True
        if not failed:
            if self._error is None and self._process.exitcode != 0:
                self._error = f"the writer process exited with code {self._process.exitcode}"
            if self._error is not None:
                raise DatasetWriteError(f"writing the dataset failed: {self._error}")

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
