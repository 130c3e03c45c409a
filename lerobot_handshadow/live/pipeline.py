"""One camera frame → one follower action, with the converter's stages (no thread, no device).

Per frame: detection (MediaPipe VIDEO mode, or a landmark file) → hand selection → lifting (depth
aligned in the landmark windows, then the converter's ``lift`` method: :func:`lift_landmarks`) →
causal one-euro filter on the
3-D landmarks (camera frame) → camera → base → gripper target (clamped into the workspace box) →
IK warm-started from the last solution → gripper angle → follower units. Each stage is timed.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from lerobot_handshadow.convert.camera_pose.extrinsics import camera_to_base
from lerobot_handshadow.convert.config import ConvertConfig
from lerobot_handshadow.convert.depth.align import DepthAligner
from lerobot_handshadow.convert.depth.deproject import DeprojectConfig
from lerobot_handshadow.convert.hands.detector import HandDetector
from lerobot_handshadow.convert.hands.mediapipe_detector import MediaPipeHandDetector
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector
from lerobot_handshadow.convert.hands.tracking import HandSelector
from lerobot_handshadow.convert.lift import LiftConfig
from lerobot_handshadow.convert.lift.hands import LiftedHand, bone_depths, lift_hands
from lerobot_handshadow.convert.retarget.filters import OneEuroFilter
from lerobot_handshadow.convert.retarget.gripper import GripperEstimator
from lerobot_handshadow.convert.retarget.hand_pose import gripper_target_from_landmarks
from lerobot_handshadow.robot.ik import solve_ik
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.robot.so101 import BUILTIN_URDF, ActionUnits, joints_to_action
from lerobot_handshadow.types import HandDetection

STAGES: tuple[str, ...] = ("wait", "detect", "select", "lift", "filter", "target", "ik", "gripper", "total")
"""Timed stages: ``wait`` = frame arrival → processing start (the frame's age when picked up),
``total`` = frame arrival → action ready (what the follower's action lags the camera by, on the host)."""


def lift_landmarks(
    aligner: DepthAligner, hand: HandDetection, depth_raw: np.ndarray, deproject: DeprojectConfig,
    lift: LiftConfig,
) -> LiftedHand:
    """The followed hand's pixels + the frame's raw depth → camera-frame landmarks (m), validity and
    acceptance: depth aligned to colour in the landmark windows only, then lifted exactly as the
    converter's pass 1 lifts (:func:`~lerobot_handshadow.convert.lift.hands.lift_hands`)."""
    windows_m = aligner.align_window_stack(depth_raw, hand.uv_px, deproject.window_px)
    bones = bone_depths(aligner, [depth_raw], hand.uv_px[None], deproject, lift)
    intr = aligner.color_intr
    return lift_hands(hand.uv_px[None], [hand.p_world_m], windows_m[None], intr, deproject, lift, bones)[0]


def make_detector(config: ConvertConfig, landmarks: str | None) -> HandDetector:
    """The converter's MediaPipe detector (VIDEO mode), or a landmark file replayed by frame time."""
    return ReplayDetector(landmarks) if landmarks else MediaPipeHandDetector(config.detector)


@dataclass(frozen=True)
class LiveFilterConfig:
    """The causal one-euro filter on the 3-D landmarks (camera frame, m)."""

    min_cutoff_hz: float = 1.5
    beta: float = 10.0
    d_cutoff_hz: float = 1.0


@dataclass
class LiveSample:
    """What one processed frame gave."""

    t_frame_s: float
    """Frame time (the SDK's colour timestamp, s: the recorded frame time in playback)."""
    t_arrival_s: float
    """``time.perf_counter()`` when the frame reached the host."""
    action: np.ndarray | None
    """(6,) follower action for the hand in this frame, None without a valid gripper target."""
    latency_s: dict[str, float] = field(default_factory=dict)
    """Seconds per stage of :data:`STAGES` (stages not reached are absent)."""


class LatencyLog:
    """Per-stage latencies of the recent frames, and how many frames were processed or dropped."""

    def __init__(self, window: int = 3000) -> None:
        self._rows: deque[dict[str, float]] = deque(maxlen=window)
        self.processed = 0
        self.dropped = 0
        self._first_s: float | None = None
        self._last_s: float | None = None

    def add(self, sample: LiveSample) -> None:
        self._rows.append(sample.latency_s)
        self.processed += 1
        now = time.perf_counter()
        self._first_s = now if self._first_s is None else self._first_s
        self._last_s = now

    def summary(self) -> dict[str, tuple[float, float]]:
        """Stage → (median, p90) in ms over the recent frames that reached it."""
        out = {}
        for stage in STAGES:
            values = [row[stage] for row in self._rows if stage in row]
            if values:
                out[stage] = tuple(float(v) * 1e3 for v in np.percentile(values, [50, 90]))
        return out

    @property
    def action_rate_hz(self) -> float:
        """Frames processed per second (each gives an action or a hold)."""
        if self._first_s is None or self._last_s is None or self.processed < 2:
            return 0.0
        return (self.processed - 1) / max(self._last_s - self._first_s, 1e-9)

    def line(self) -> str:
        stages = " ".join(f"{k} {m:.1f}/{p:.1f}" for k, (m, p) in self.summary().items())
        return (f"{self.processed} frames processed, {self.dropped} dropped, "
                f"{self.action_rate_hz:.1f} actions/s; ms median/p90: {stages}")


class LivePipeline:
    """Stateful per-frame retargeting with the converter's configuration."""

    def __init__(
        self, config: ConvertConfig, aligner: DepthAligner, detector: HandDetector, units: ActionUnits,
        filter_config: LiveFilterConfig, workspace_m: tuple[np.ndarray, np.ndarray], lost_s: float,
    ) -> None:
        self.config = config
        self.aligner = aligner
        self.detector = detector
        self.units = units
        self.workspace_m = workspace_m
        self.lost_s = lost_s
        self.chain = load_chain(config.urdf or BUILTIN_URDF)
        self.cam_to_base = camera_to_base(config.camera)
        self.selector = HandSelector(config.selection)
        f = filter_config
        self.filter = OneEuroFilter(f.min_cutoff_hz, f.beta, f.d_cutoff_hz)
        self.gripper = GripperEstimator(config.gripper)
        self.q_rad = np.zeros(self.chain.n_joints)
        """Last IK solution: the next frame's seed (warm start), kept across tracking losses."""
        self._last_valid_t_s: float | None = None

    def warm_up(self, color_shape: tuple[int, int, int], depth_shape: tuple[int, int]) -> None:
        """Pay the stages' first-call costs (alignment tables ≈ 0.3 s, the detector's first frame, IK)
        before the first camera frame, so that no frame is dropped to them. The detector sees one
        black frame at ``t_s = -1``."""
        self.detector.detect(np.zeros(color_shape, dtype=np.uint8), -1.0)
        intr = self.aligner.color_intr
        grid = np.stack(np.meshgrid(np.arange(7), np.arange(3)), axis=-1).reshape(-1, 2) * 10.0
        uv_px = grid + np.array([intr.cx, intr.cy])
        hand = HandDetection(uv_px=uv_px, presence=np.ones(len(grid)), handedness="Right", score=1.0)
        depth_raw = np.full(depth_shape, round(0.5 / self.aligner.depth_units_m), dtype=np.uint16)
        lift_landmarks(self.aligner, hand, depth_raw, self.config.deproject, self.config.lift)
        solve_ik(self.chain, self.chain.fk(self.q_rad), self.q_rad, self.config.ik)

    def restart(self, detector: HandDetector) -> None:
        """A new stream (e.g. a looping bag started over): fresh detector, tracks and filter."""
        self.detector.close()
        self.detector = detector
        self.selector.reset()
        self.filter.reset()
        self.gripper.reset()
        self._last_valid_t_s = None

    def process(self, color_rgb: np.ndarray, depth_raw: np.ndarray, t_frame_s: float,
                t_arrival_s: float) -> LiveSample:
        """The action for one frame (``color_rgb`` (H, W, 3) uint8, ``depth_raw`` (Hd, Wd) uint16)."""
        lat: dict[str, float] = {}
        t0 = time.perf_counter()
        lat["wait"] = t0 - t_arrival_s
        detections = self.detector.detect(color_rgb, t_frame_s)
        t1 = time.perf_counter()
        lat["detect"] = t1 - t0
        hand = self.selector.update(detections, t_frame_s)
        t2 = time.perf_counter()
        lat["select"] = t2 - t1
        sample = LiveSample(t_frame_s, t_arrival_s, None, lat)
        if hand is None:
            return self._done(sample, t2)
        lifted = lift_landmarks(self.aligner, hand, depth_raw, self.config.deproject, self.config.lift)
        t3 = time.perf_counter()
        lat["lift"] = t3 - t2
        if not lifted.accepted:
            return self._done(sample, t3)
        if self._last_valid_t_s is None or t_frame_s - self._last_valid_t_s > self.lost_s:
            self.filter.reset()  # a new run of the hand: no memory of where it was before the loss
        self._last_valid_t_s = t_frame_s
        p_cam = self.filter(np.where(lifted.valid[:, None], lifted.p_cam_m, np.nan), t_frame_s)
        ok = np.isfinite(p_cam).all(axis=1)
        p_base = self.cam_to_base.apply(p_cam)
        t4 = time.perf_counter()
        lat["filter"] = t4 - t3
        target = gripper_target_from_landmarks(p_base, ok, self.config.hand_pose)
        t5 = time.perf_counter()
        lat["target"] = t5 - t4
        if target is None:
            return self._done(sample, t5)
        T = target.T_base_tool.copy()
        T[:3, 3] = np.clip(T[:3, 3], *self.workspace_m)
        self.q_rad = solve_ik(self.chain, T, self.q_rad, self.config.ik).q_rad
        t6 = time.perf_counter()
        lat["ik"] = t6 - t5
        gripper_rad = self.gripper.update(p_base, ok).angle_rad
        sample.action = joints_to_action(self.q_rad, np.float64(gripper_rad), self.units)
        return self._done(sample, t6, "gripper")

    @staticmethod
    def _done(sample: LiveSample, t_start: float, stage: str | None = None) -> LiveSample:
        now = time.perf_counter()
        if stage is not None:
            sample.latency_s[stage] = now - t_start
        sample.latency_s["total"] = now - sample.t_arrival_s
        return sample

    def close(self) -> None:
        self.detector.close()
