"""Live shadowing: a generated bag played back by the RealSense SDK (``pyrealsense2``, real time) into
``handshadow_live`` driving ``so101_sim``, against the offline converter on the same recording.

The recording is the scripted pick-and-place as a ground-truth bag (``synthetic_recordings``): the
hand's pixels come from its landmark file (the converter's replay detector; MediaPipe's own tests are
in ``tests/convert/hands``), depth and timing from the SDK's playback. The hand is in view for the first
3.5 s (frames 0–104), then gone until the end (5 s), so one playback shows engage, follow, hold, rest.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from synthetic_recordings import write_ground_truth_recording

from lerobot_handshadow.convert.config import load_config
from lerobot_handshadow.convert.hands.replay_detector import ReplayDetector
from lerobot_handshadow.convert.pipeline import retarget_recording
from lerobot_handshadow.convert.recording.bag_reader import open_recording
from lerobot_handshadow.convert.retarget.filters import estimate_lag_frames
from lerobot_handshadow.convert.sample.builtin import SampleConfig
from lerobot_handshadow.live.config_handshadow_live import HandshadowLiveConfig
from lerobot_handshadow.live.handshadow_live import HandshadowLive
from lerobot_handshadow.robot.config_so101_sim import SO101SimConfig
from lerobot_handshadow.robot.kinematics import load_chain
from lerobot_handshadow.robot.so101 import ACTION_NAMES, BUILTIN_URDF
from lerobot_handshadow.robot.so101_sim import SO101Sim

pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the RealSense SDK) is not importable")

REPO = Path(__file__).resolve().parents[2]
FPS = 30
DURATION_S = 5.0
LAST_HAND_FRAME = 104
"""Frames after this one have no hand (tracking loss at 3.5 s)."""
ENGAGE_S = 0.5
REST_AFTER_S = 0.5
REST_SPEED = 240.0
"""°/s: the engage ease from rest to the hand (wrist roll ≈ −149°) takes ≈ 0.6 s."""
MAX_STEP = 10.0
STALL_S = 3.0
"""On the shared CI host (load ≈ 19 on 2 cores) the SDK's real-time playback stalled for > 0.5 s
(the default ``stall_s``); the engage / hold / rest timing under test is camera time."""
TRACK_TOLERANCE = np.array([8.0, 8.0, 8.0, 8.0, 8.0, 12.0])
"""Largest |live − offline| while engaged, arm joints in °, gripper in 0–100: measured 5.0° (wrist
roll) and 7.2 (gripper, while it closes), median 0.2 over all; the live path filters causally
(one-euro, it lags) where the converter filters forward-backward."""
LAG_BOUND_FRAMES = 3.0
"""Measured lag of the live actions behind the converter's, by camera time: 1.5 frames (the one-euro
filter's; the host's processing latency comes on top, see benchmarks/live_latency.py)."""


def _live_config(work: Path, **overrides: object) -> HandshadowLiveConfig:
    settings = dict(
        config=str(work / "setup.yaml"), bag=str(work / "hand.bag"),
        landmarks=str(work / "hand.landmarks.json"), fps=FPS, engage_s=ENGAGE_S, rest_after_s=REST_AFTER_S,
        rest_speed=REST_SPEED, max_step=MAX_STEP, stall_s=STALL_S, calibration_dir=work / "calibration",
        id="live_test", log_every_s=0.0,
    )
    settings.update(overrides)
    return HandshadowLiveConfig(**settings)


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    work = tmp_path_factory.mktemp("live")
    write_ground_truth_recording(
        work / "hand.bag", work / "hand.landmarks.json", SampleConfig(duration_s=DURATION_S, fps=FPS),
        drop_frames=tuple(range(LAST_HAND_FRAME + 1, round(DURATION_S * FPS) + 1)),
    )
    (work / "setup.yaml").write_text("camera: {preset: paper_stand}\n")
    return work


@pytest.fixture(scope="module")
def offline(work: Path) -> np.ndarray:
    """The converter's actions (T, 6) for the same recording and configuration, one row per frame."""
    with open_recording(work / "hand.bag") as recording:
        trajectory = retarget_recording(
            recording, load_config(work / "setup.yaml"), FPS, load_chain(BUILTIN_URDF),
            ReplayDetector(work / "hand.landmarks.json"), progress=False,
        )
    return trajectory.action


@pytest.fixture(scope="module")
def run(work: Path) -> SimpleNamespace:
    """One real-time playback: ``get_action`` → ``so101_sim`` at 30 Hz, as ``lerobot-record`` does."""
    teleop = HandshadowLive(_live_config(work))
    robot = SO101Sim(SO101SimConfig(fps=FPS, cameras={}, calibration_dir=work / "calibration"))
    robot.connect()
    teleop.connect()
    rows = []
    try:
        start = time.perf_counter()
        for k in range(round((DURATION_S + 1.0) * FPS)):
            state = robot.get_observation()
            t0 = time.perf_counter()
            action = teleop.get_action()
            blocked_s = time.perf_counter() - t0
            robot.send_action(action)
            rows.append((blocked_s, teleop.camera_t_s, teleop.state, teleop.action_frame_t_s,
                         [action[n] for n in ACTION_NAMES], [state[n] for n in ACTION_NAMES]))
            time.sleep(max(0.0, (k + 1) / FPS - (time.perf_counter() - start)))
    finally:
        teleop.disconnect()
        robot.disconnect()
    blocked, camera_t, state, frame_t, action, observed = zip(*rows, strict=True)
    return SimpleNamespace(
        blocked_s=np.array(blocked), camera_t_s=np.array(camera_t), state=list(state),
        frame_t_s=np.array(frame_t), action=np.array(action), observed=np.array(observed), teleop=teleop,
    )


def test_actions_track_the_offline_converter_after_engaging(
    run: SimpleNamespace, offline: np.ndarray
) -> None:
    engaged = np.array([s == "engaged" for s in run.state])
    assert engaged.sum() >= 60, f"engaged in only {engaged.sum()} calls: {run.state}"
    following = [i for i, s in enumerate(run.state) if s in ("engaging", "engaged")]
    assert run.camera_t_s[following[0]] >= ENGAGE_S, "the arm followed before engage_s of steady tracking"
    assert all(s == "waiting" for s in run.state[: following[0]])
    np.testing.assert_allclose(run.action[: following[0]], 0.0)
    frames = np.rint(run.frame_t_s[engaged] * FPS).astype(int)
    assert frames.max() <= LAST_HAND_FRAME
    error = np.abs(run.action[engaged] - offline[frames])
    print(f"live − offline while engaged ({engaged.sum()} calls): median {np.median(error):.2f}, max per "
          "joint", dict(zip(ACTION_NAMES, error.max(axis=0).round(2), strict=True)))
    assert (error.max(axis=0) < TRACK_TOLERANCE).all()
    # Lag by frame time: the live actions as a per-frame track (frames skipped by the 30 Hz loop
    # interpolated), against the converter's zero-lag track.
    live = np.full_like(offline, np.nan)
    live[frames] = run.action[engaged]
    span = np.arange(frames.min(), frames.max() + 1)
    for j in range(live.shape[1]):
        live[span, j] = np.interp(span, frames, run.action[engaged][:, j])
    lag = estimate_lag_frames(offline[span], live[span], max_shift_frames=4.0)
    print(f"live actions lag the converter's by {lag:.2f} frames")
    assert 0.0 <= lag < LAG_BOUND_FRAMES
    # The simulated follower, one frame later, is where the live action sent it.
    assert np.abs(run.observed[1:][engaged[:-1]] - run.action[:-1][engaged[:-1]]).max() < 2.0


def test_tracking_loss_holds_then_rests(run: SimpleNamespace) -> None:
    states = run.state
    last_engaged = max(i for i, s in enumerate(states) if s == "engaged")
    holding = [i for i, s in enumerate(states) if s == "holding" and i > last_engaged]
    resting = [i for i, s in enumerate(states) if s == "resting" and i > last_engaged]
    assert holding and resting and holding[-1] < resting[0], states[last_engaged:]
    # Hold: the last engaged action, unchanged, until rest_after_s after the hand was last seen.
    np.testing.assert_array_equal(run.action[holding], np.repeat(run.action[last_engaged:last_engaged + 1],
                                                                 len(holding), axis=0))
    # ...until rest_after_s (camera time) after the last frame with the hand.
    held_s = run.camera_t_s[resting[0]] - LAST_HAND_FRAME / FPS
    assert REST_AFTER_S <= held_s <= REST_AFTER_S + 3.0 / FPS, held_s
    # Rest: at most rest_speed per call, reaching the rest pose (all zeros) and staying there.
    steps = np.abs(np.diff(run.action[resting[0] - 1:], axis=0))
    assert steps.max() <= REST_SPEED / FPS + 1e-9
    np.testing.assert_allclose(run.action[-5:], 0.0, atol=1e-9)
    assert np.abs(run.observed[-1]).max() < 1.0, "so101_sim came to rest"


def test_every_step_is_bounded_and_frames_are_not_queued(run: SimpleNamespace) -> None:
    steps = np.abs(np.diff(run.action, axis=0))
    assert steps.max() <= max(MAX_STEP, REST_SPEED / FPS) + 1e-9
    latency = run.teleop.latency
    summary = latency.summary()
    print("latency ms median/p90:", {k: tuple(round(x, 2) for x in v) for k, v in summary.items()})
    print(f"{latency.processed} frames processed, {latency.dropped} dropped, {latency.action_rate_hz:.1f}/s")
    assert latency.processed + latency.dropped >= 0.9 * DURATION_S * FPS
    assert latency.processed >= 0.8 * DURATION_S * FPS, "the live pipeline kept up with 30 fps"
    # A frame is processed when it is the newest: its age at pick-up stays within a frame period.
    assert summary["wait"][0] < 1e3 / FPS
    # get_action waits at most half a period for a fresh action (scheduling on a loaded host aside).
    blocked_ms = run.blocked_s * 1e3
    print(f"get_action blocked: median {np.median(blocked_ms):.1f} ms, max {blocked_ms.max():.1f} ms")
    assert np.median(run.blocked_s) <= 0.5 / FPS + 0.002


def test_pinch_gesture_engages_only_after_a_held_pinch(work: Path, offline: np.ndarray) -> None:
    """The clutch: open-hand tracking never engages; the pick's pinch (gripper ≈ 30, open ≈ 61) held
    for engage_s does."""
    pinch_below = 40.0
    teleop = HandshadowLive(_live_config(work, engage_gesture="pinch", pinch_below=pinch_below))
    teleop.connect()
    rows = []
    try:
        start = time.perf_counter()
        for k in range(round((LAST_HAND_FRAME / FPS) * FPS)):
            teleop.get_action()
            rows.append((teleop.state, teleop.camera_t_s))
            time.sleep(max(0.0, (k + 1) / FPS - (time.perf_counter() - start)))
    finally:
        teleop.disconnect()
    following = [t for state, t in rows if state in ("engaging", "engaged")]
    assert following, "the held pinch engaged the arm"
    first_pinch_s = int(np.argmax(offline[:, 5] <= pinch_below)) / FPS
    print(f"pinch from {first_pinch_s:.2f} s (offline), engaged at {following[0]:.2f} s")
    assert following[0] >= first_pinch_s + ENGAGE_S - 2.0 / FPS, "engaged before engage_s of pinching"


def test_a_looping_bag_starts_the_stages_over(tmp_path: Path, work: Path) -> None:
    """``bag_loop``: at the end the SDK starts the bag again; the frame times jump back and the live
    pipeline restarts (fresh detector, tracks, filter) and keeps turning frames into actions."""
    write_ground_truth_recording(tmp_path / "short.bag", tmp_path / "short.landmarks.json",
                                 SampleConfig(duration_s=1.0, fps=FPS))
    teleop = HandshadowLive(_live_config(
        work, bag=str(tmp_path / "short.bag"), landmarks=str(tmp_path / "short.landmarks.json"),
        bag_loop=True,
    ))
    teleop.connect()
    try:
        time.sleep(2.6)
    finally:
        teleop.disconnect()
    t_s = np.array([s.t_frame_s for s in teleop.samples])
    restarts = np.flatnonzero(np.diff(t_s) < -0.5)
    assert len(restarts) >= 1, t_s
    after = list(teleop.samples)[restarts[0] + 1:]
    assert sum(s.action is not None for s in after) >= 0.8 * len(after) > 0


def test_connect_refuses_a_config_without_camera_pose(work: Path) -> None:
    (work / "no_camera.yaml").write_text("ik: {z_min_m: 0.05}\n")
    teleop = HandshadowLive(_live_config(work, config=str(work / "no_camera.yaml")))
    with pytest.raises(ValueError, match="no 'camera' section"):
        teleop.connect()
    assert not teleop.is_connected
    with pytest.raises(ValueError, match=r"--teleop\.config is required"):
        _live_config(work, config=None)
    with pytest.raises(ValueError, match="rest_action needs 6 values"):
        _live_config(work, rest_action=[0.0])


@pytest.mark.slow
def test_lerobot_record_writes_a_dataset_from_live_actions(work: Path, offline: np.ndarray) -> None:
    from lerobot.datasets import LeRobotDataset

    out = work / "recorded"
    cmd = [
        str(Path(sys.executable).with_name("lerobot-record")),
        "--robot.type=so101_sim", f"--robot.fps={FPS}", "--robot.cameras={front: {width: 64, height: 48}}",
        "--teleop.type=handshadow_live", f"--teleop.config={work / 'setup.yaml'}",
        f"--teleop.bag={work / 'hand.bag'}", f"--teleop.landmarks={work / 'hand.landmarks.json'}",
        f"--teleop.engage_s={ENGAGE_S}", f"--teleop.rest_speed={REST_SPEED}", f"--teleop.fps={FPS}",
        "--dataset.repo_id=local/live", f"--dataset.root={out}", f"--dataset.fps={FPS}",
        "--dataset.episode_time_s=4", "--dataset.num_episodes=1", "--dataset.push_to_hub=false",
        "--dataset.single_task=shadow the hand", "--play_sounds=false",
    ]
    env = {key: value for key, value in os.environ.items() if key not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PYTHONPATH=str(REPO), HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1",
               HF_LEROBOT_HOME=str(work / "hf"), HF_LEROBOT_CALIBRATION=str(work / "calibration"))
    proc = subprocess.run(cmd, cwd=work, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert "handshadow_live:" in proc.stderr and "frames processed" in proc.stderr, "latency logged"

    dataset = LeRobotDataset("local/live", root=out, download_videos=False)
    table = dataset.hf_dataset.with_format("numpy")
    actions = np.asarray(table["action"], np.float64)
    states = np.asarray(table["observation.state"], np.float64)
    assert dataset.meta.robot_type == "so101_sim"
    assert dataset.meta.features["observation.images.front"]["shape"] == (48, 64, 3)
    assert len(actions) >= 0.8 * 4 * FPS
    np.testing.assert_allclose(actions[0], 0.0, atol=1e-9)  # waiting at rest before engaging
    # After engaging the recorded actions are the hand's: each near the converter's action of some
    # hand frame (the recording does not say which frame an action came from).
    following = actions[np.abs(actions).max(axis=1) > 100.0]  # wrist roll near the hand's −149°
    assert len(following) >= FPS, "the recorded arm followed the hand for at least a second"
    nearest = np.abs(following[:, None, :] - offline[None, : LAST_HAND_FRAME + 1]).max(axis=2).min(axis=1)
    assert np.median(nearest) < TRACK_TOLERANCE.min()
    assert np.abs(states[1:] - actions[:-1]).max() < 2.0 * MAX_STEP
