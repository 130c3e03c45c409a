"""``handshadow_live``: a LeRobot ``Teleoperator`` whose follower mirrors a hand in front of a RealSense.

Two background threads: the capture thread keeps the newest colour + depth frame
(:class:`~lerobot_handshadow.live.realsense_source.RealSenseSource`; older frames are dropped, never
queued), the processing thread turns the newest frame into a hand action
(:class:`~lerobot_handshadow.live.pipeline.LivePipeline`, the converter's stages). ``get_action``
waits at most half a period of ``fps`` for a fresh hand action (not at all if an unseen one is ready),
then applies the safety logic:

* ``waiting`` / ``resting``: ease to ``rest_action`` at ``rest_speed``; once the hand has been
  tracked steadily for ``engage_s`` (with ``engage_gesture="pinch"``: pinched, i.e. the gripper
  action at most ``pinch_below``, all that time) →
* ``engaging``: towards the hand at ``rest_speed`` until within one ``rest_speed`` step of it →
* ``engaged``: follow the hand, at most ``max_step`` per call;
* ``holding``: no valid target for ``lost_s``: keep the last action (the hand back before
  ``rest_after_s``: ``engaged`` again); ``rest_after_s`` after the hand was last seen → ``resting``
  (and it must engage again).

These times are camera time (the frames' timestamps: a played-back bag behaves as recorded, however
busy the host), plus, once no frame at all has arrived for ``stall_s`` (wall clock), the time since
the last one: a stalled camera is a tracking loss.

Every action is clamped to the follower's joint limits. Per-stage latencies are logged every
``log_every_s`` and at disconnect.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml
from lerobot.lerobot_types import RobotAction
from lerobot.teleoperators.teleoperator import Teleoperator
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_handshadow.convert.config import load_config
from lerobot_handshadow.convert.depth.align import DepthAligner
from lerobot_handshadow.live.config_handshadow_live import HandshadowLiveConfig
from lerobot_handshadow.live.pipeline import (
    LatencyLog,
    LiveFilterConfig,
    LivePipeline,
    LiveSample,
    make_detector,
)
from lerobot_handshadow.live.realsense_source import RealSenseSource
from lerobot_handshadow.robot.so101 import ACTION_NAMES, ActionUnits, action_limits

logger = logging.getLogger(__name__)

WAIT_PERIODS = 0.5
"""``get_action`` waits at most this fraction of a period of ``fps`` for a fresh hand action when the
newest one was already returned: fresher actions when the pipeline keeps up, and the caller's loop
(``lerobot-record`` sleeps the rest of its period) keeps its rate when the pipeline falls behind."""
RESTART_BACK_S = 0.5
"""A frame time this much earlier than the previous one means the stream started over (a looping bag);
smaller steps back are duplicates and skipped."""


def require_camera_pose(path: str) -> None:
    """Refuse a converter YAML without an explicit ``camera`` section (the default preset is some other
    rig's pose: the arm would move to the wrong place)."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"--teleop.config={path} does not exist")
    data = yaml.safe_load(Path(path).read_text())
    if not isinstance(data, dict) or not data.get("camera"):
        raise ValueError(
            f"--teleop.config={path} has no 'camera' section: live shadowing needs this rig's camera pose "
            "(e.g. 'camera: {position_m: [x, y, z], look_at_m: [x, y, z]}' in the base frame, m, or "
            "'camera: {preset: paper_stand}' for the paper's stand; see configs/cameras/)"
        )


class HandshadowLive(Teleoperator):
    """Live hand shadowing (``--teleop.type=handshadow_live``)."""

    config_class = HandshadowLiveConfig
    name = "handshadow_live"

    def __init__(self, config: HandshadowLiveConfig) -> None:
        super().__init__(config)
        self.config = config
        self.units = ActionUnits.DEGREES if config.use_degrees else ActionUnits.RANGE_M100_100
        self._low, self._high = action_limits(self.units)
        self._rest = np.clip(np.asarray(config.rest_action, dtype=np.float64), self._low, self._high)
        self._source: RealSenseSource | None = None
        self._pipeline: LivePipeline | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._cond = threading.Condition()
        self.latency = LatencyLog()
        self.samples: deque[LiveSample] = deque(maxlen=9000)
        """The processed frames' samples, newest last (the last 5 min at 30 fps, ≈ 1 kB each)."""
        self._hand_action: np.ndarray | None = None
        self._hand_frame_t_s = np.nan
        self._last_target_t_s: float | None = None
        """Camera time of the newest frame with a valid target."""
        self._run_start_t_s: float | None = None
        self._run_last_t_s: float | None = None
        """Camera time of the first and the newest frame of the current run of frames that count for
        engaging (a valid target, and the ``engage_gesture``), gaps below ``lost_s``."""
        self._frame_t_s: float | None = None
        self._frame_arrival_s = 0.0
        """Camera time and arrival (``perf_counter``) of the newest processed frame."""
        self._sequence = 0
        self._consumed = 0
        self._last: np.ndarray | None = None
        self.state = "waiting"
        """``waiting``, ``engaging``, ``engaged``, ``holding`` or ``resting`` (after the last call)."""
        self.action_frame_t_s = np.nan
        """Camera time of the hand action the last call followed (NaN when not following)."""
        self.camera_t_s = np.nan
        """Camera time of the newest processed frame at the last call."""

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(ACTION_NAMES, float)

    @cached_property
    def feedback_features(self) -> dict[str, type]:
        return {}

    @property
    def is_connected(self) -> bool:
        return self._source is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        """Load the converter configuration (refused without a camera pose), start capture and processing."""
        cfg = self.config
        require_camera_pose(cfg.config)
        convert = load_config(cfg.config)
        detector = make_detector(convert, cfg.landmarks)
        try:
            source = RealSenseSource(cfg.bag, cfg.serial, cfg.width, cfg.height, cfg.camera_fps, cfg.bag_loop)
        except Exception:
            detector.close()
            raise
        try:
            g = source.geometry
            aligner = DepthAligner(g.depth, g.color, g.depth_to_color, g.depth_units_m)
            workspace = (np.asarray(cfg.workspace_min_m, float), np.asarray(cfg.workspace_max_m, float))
            self._pipeline = LivePipeline(
                convert, aligner, detector, self.units,
                LiveFilterConfig(cfg.one_euro_min_cutoff_hz, cfg.one_euro_beta, cfg.one_euro_d_cutoff_hz),
                workspace, cfg.lost_s,
            )
            self._pipeline.warm_up((g.color.height, g.color.width, 3), (g.depth.height, g.depth.width))
        except Exception:
            source.close()
            detector.close()
            raise
        self._source = source
        self._stop.clear()
        self._thread = threading.Thread(target=self._process_loop, name="handshadow-live", daemon=True)
        self._thread.start()
        source.resume()
        logger.info("handshadow_live: %s → follower; engages after %.1f s of steady tracking", source.name,
                    cfg.engage_s)

    def _process_loop(self) -> None:
        try:
            self._process_frames()
        except Exception:  # the arm then holds and rests as for a stalled camera (stall_s)
            logger.exception("handshadow_live: processing failed; no more hand actions (the arm rests)")

    def _process_frames(self) -> None:
        assert self._source is not None and self._pipeline is not None
        last_t_s: float | None = None
        next_log_s = time.perf_counter() + self.config.log_every_s
        while not self._stop.is_set():
            frame = self._source.take(0.1)
            if frame is None:
                continue
            t_s = frame.t_frame_s
            if last_t_s is not None and t_s <= last_t_s:
                if last_t_s - t_s < RESTART_BACK_S:
                    continue  # a duplicate
                self._pipeline.restart(make_detector(self._pipeline.config, self.config.landmarks))
                with self._cond:
                    self._last_target_t_s = self._run_start_t_s = self._run_last_t_s = None
            last_t_s = t_s
            sample = self._pipeline.process(frame.color_rgb, frame.depth_raw, t_s, frame.t_arrival_s)
            self.latency.dropped = self._source.dropped
            self.latency.add(sample)
            with self._cond:
                self.samples.append(sample)
                self._frame_t_s, self._frame_arrival_s = t_s, frame.t_arrival_s
                if sample.action is not None:
                    self._last_target_t_s = t_s
                    if self.config.engage_gesture == "none" or sample.action[5] <= self.config.pinch_below:
                        gap = None if self._run_last_t_s is None else t_s - self._run_last_t_s
                        if gap is None or gap > self.config.lost_s:
                            self._run_start_t_s = t_s
                        self._run_last_t_s = t_s
                    self._hand_action = np.clip(sample.action, self._low, self._high)
                    self._hand_frame_t_s = t_s
                self._sequence += 1
                self._cond.notify_all()
            if self.config.log_every_s and time.perf_counter() >= next_log_s:
                logger.info("handshadow_live: %s", self.latency.line())
                next_log_s += self.config.log_every_s

    def calibrate(self) -> None:
        """Nothing to calibrate: the camera pose comes from ``--teleop.config``."""

    def configure(self) -> None:
        """Nothing to configure."""

    @check_if_not_connected
    def get_action(self) -> RobotAction:
        """The action for the newest processed frame (waits at most ``WAIT_PERIODS`` of a period for it)."""
        cfg = self.config
        with self._cond:
            if self._sequence == self._consumed:
                self._cond.wait(WAIT_PERIODS / cfg.fps)
            self._consumed = self._sequence
            hand, frame_t_s = self._hand_action, self._hand_frame_t_s
            last_seen, run_start, run_last = self._last_target_t_s, self._run_start_t_s, self._run_last_t_s
            frame_t_now, arrival = self._frame_t_s, self._frame_arrival_s
        silent_s = time.perf_counter() - arrival
        missing_s = np.inf if last_seen is None or frame_t_now is None else (
            frame_t_now - last_seen + (silent_s if silent_s > cfg.stall_s else 0.0))
        tracked = missing_s <= cfg.lost_s
        steady = (tracked and run_start is not None and run_last is not None and frame_t_now - run_last
                  <= cfg.lost_s and run_last - run_start >= cfg.engage_s)
        self.camera_t_s = np.nan if frame_t_now is None else frame_t_now
        if self.state in ("waiting", "resting") and steady:
            self.state = "engaging"
        elif self.state in ("engaging", "engaged", "holding"):
            if tracked:
                self.state = "engaged" if self.state == "holding" else self.state
            elif missing_s > cfg.rest_after_s:
                self.state = "resting"
            else:
                self.state = "holding"
        ease = cfg.rest_speed / cfg.fps
        following = self.state in ("engaging", "engaged") and hand is not None
        if following:
            target, cap = hand, (ease if self.state == "engaging" else cfg.max_step)
        elif self.state == "holding" and self._last is not None:
            target, cap = self._last, cfg.max_step
        else:
            target, cap = self._rest, min(ease, cfg.max_step)
        if self._last is not None:
            target = self._last + np.clip(target - self._last, -cap, cap)
        if self.state == "engaging" and hand is not None and np.abs(hand - target).max() <= ease:
            self.state = "engaged"
        self._last = np.clip(target, self._low, self._high)
        self.action_frame_t_s = frame_t_s if following else np.nan
        return dict(zip(ACTION_NAMES, self._last.tolist(), strict=True))

    def send_feedback(self, feedback: dict[str, float]) -> None:
        """``handshadow_live`` takes no feedback (``feedback_features`` is empty)."""

    @check_if_not_connected
    def disconnect(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        assert self._source is not None and self._pipeline is not None
        self._source.close()
        self._pipeline.close()
        logger.info("handshadow_live: %s", self.latency.line())
        self._source, self._pipeline, self._thread = None, None, None
        logger.info("%s disconnected", self)
