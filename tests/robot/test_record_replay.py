"""End to end: the real ``lerobot-record`` replays a converted dataset through ``--teleop.type=handshadow``.

1. ``--robot.type=so101_follower`` on a fake servo bus (``tests/launchers/record_mock_follower.py``):
   the goal positions written to the bus, in order, are the follower's bounded-speed approach
   (``--robot.max_relative_target``) during the lead-in, then exactly the converted actions, then
   the last one held; the recorded dataset's actions are the teleoperator's programme.
2. The same through ``python -m lerobot_handshadow.robot.servo_profile record``: the paper's profile
   is written right after connect, before the first goal.
3. ``--robot.type=so101_sim``: the whole recording happens in simulation; the simulated joints track
   the actions (per-joint tracking error printed and bounded).

No network (HF offline), no keyboard (stdin closed, no DISPLAY), no display.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset
from lerobot.robots.so_follower import SO101Follower, SO101FollowerConfig
from replay_helpers import dataset_columns

from lerobot_handshadow.robot.servo_profile import apply_paper_servo_profile
from lerobot_handshadow.robot.so101 import ACTION_NAMES, MOTORS

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
LAUNCHER = REPO / "tests" / "launchers" / "record_mock_follower.py"
FPS = 15
LEAD_IN_S = 1.0
LEAD_IN = round(LEAD_IN_S * FPS)
CAP = 12.0
"""--robot.max_relative_target (action units per frame); the converted source moves < 9 per frame."""


@pytest.fixture(scope="module")
def source(converted_dataset) -> tuple[Path, np.ndarray]:
    """The converter's output (15 fps, from a ground-truth recording: see conftest.py)."""
    assert converted_dataset.fps == FPS
    dataset = LeRobotDataset(converted_dataset.repo_id, root=converted_dataset.root)
    actions = np.asarray(dataset.hf_dataset.with_format("numpy")["action"], np.float64)
    assert np.abs(np.diff(actions, axis=0)).max() < CAP
    return converted_dataset.root, actions


def _episode_time_s(source_actions: np.ndarray) -> float:
    """Lead-in, the whole converted episode, and half a second of holding the last action."""
    return LEAD_IN_S + len(source_actions) / FPS + 0.5


def _record(
    cmd: list[str],
    source_root: Path,
    out: Path,
    work: Path,
    extra_env: dict[str, str],
    episode_time_s: float,
) -> None:
    source = LeRobotDataset("local/handshadow_gt", root=source_root)
    first = source.hf_dataset.with_format("numpy")[0]["action"]
    flags = [
        "--teleop.type=handshadow",
        "--teleop.repo_id=local/handshadow_gt",
        f"--teleop.root={source_root}",
        # The arm's start pose is the source's first action: the follower's max_relative_target
        # makes the approach (checked below), the programme starts with the lead-in hold.
        f"--teleop.start_action=[{', '.join(repr(float(v)) for v in first)}]",
        f"--teleop.lead_in_s={LEAD_IN_S}",
        f"--teleop.max_step={CAP}",
        f"--teleop.fps={FPS}",
        "--dataset.repo_id=local/replayed",
        f"--dataset.root={out}",
        f"--dataset.fps={FPS}",
        f"--dataset.episode_time_s={episode_time_s}",
        "--dataset.num_episodes=1",
        "--dataset.push_to_hub=false",
        "--dataset.single_task=replay a hand-shadowing demonstration",
        "--play_sounds=false",
    ]
    env = {key: value for key, value in os.environ.items() if key not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(
        PYTHONPATH=str(REPO),
        HF_HUB_OFFLINE="1",
        HF_DATASETS_OFFLINE="1",
        HF_LEROBOT_HOME=str(work / "hf"),
        HF_LEROBOT_CALIBRATION=str(work / "calibration"),
        **extra_env,
    )
    proc = subprocess.run(
        [*cmd, *flags],
        cwd=work,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stderr[-4000:]}"


def _expected_programme(source_actions: np.ndarray, n_calls: int) -> np.ndarray:
    """What the teleoperator returns per call: first action held, the episode, then the last one held."""
    hold_end = max(n_calls - LEAD_IN - len(source_actions), 0)
    return np.vstack(
        [
            np.repeat(source_actions[:1], LEAD_IN, axis=0),
            source_actions,
            np.repeat(source_actions[-1:], hold_end, 0),
        ]
    )[:n_calls]


def _bus_log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_record_on_mocked_so101_follower_writes_the_converted_actions(
    source: tuple[Path, np.ndarray], tmp_path: Path
) -> None:
    source_root, source_actions = source
    start = source_actions[0] + np.array([35.0, -30.0, 40.0, -25.0, 30.0, -45.0])  # far from the first action
    log = tmp_path / "bus.jsonl"
    robot = [
        "--robot.type=so101_follower",
        "--robot.port=/dev/null",
        "--robot.id=replay_test_arm",
        "--robot.cameras={}",
        f"--robot.max_relative_target={CAP}",
    ]
    _record(
        [sys.executable, str(LAUNCHER), *robot],
        source_root,
        tmp_path / "out",
        tmp_path,
        {"HANDSHADOW_BUS_LOG": str(log), "HANDSHADOW_BUS_START": json.dumps(start.tolist())},
        _episode_time_s(source_actions),
    )

    entries = _bus_log(log)
    goals = np.array([[e["values"][m] for m in MOTORS] for e in entries if e.get("data") == "Goal_Position"])
    dataset, actions, states = dataset_columns(tmp_path / "out", "local/replayed")
    assert dataset.meta.robot_type == "so_follower"  # what so101_follower recordings carry
    assert dataset.meta.features["action"]["names"] == list(ACTION_NAMES)
    assert len(goals) == len(actions), "one goal written per recorded frame"
    assert len(actions) >= LEAD_IN + len(source_actions), f"only {len(actions)} frames: machine too slow"

    # Lead-in: the follower approaches the held first action at most CAP per frame and gets there.
    steps = np.abs(np.diff(np.vstack([start, goals[:LEAD_IN]]), axis=0))
    assert steps.max() <= CAP + 1e-4
    assert steps.max() >= CAP - 1e-4, "the start was far away: the cap must have been active"
    np.testing.assert_allclose(goals[LEAD_IN - 1], source_actions[0], atol=1e-4)
    # Then the bus receives exactly the converted actions, in order, then the last one is held.
    np.testing.assert_allclose(
        goals[LEAD_IN:], _expected_programme(source_actions, len(goals))[LEAD_IN:], atol=1e-4
    )
    # The recorded actions are the teleoperator's programme; states are what the (ideal) servos reached.
    np.testing.assert_allclose(actions, _expected_programme(source_actions, len(actions)), atol=1e-4)
    np.testing.assert_allclose(states[1:], goals[:-1], atol=1e-4)
    assert not [e for e in entries if e["op"] == "write"], (
        "no register is written unless the profile is opted in"
    )


def test_servo_profile_cli_writes_the_paper_profile_after_connect(
    source: tuple[Path, np.ndarray], tmp_path: Path
) -> None:
    source_root, source_actions = source
    log = tmp_path / "bus.jsonl"
    robot = ["--robot.type=so101_follower", "--robot.port=/dev/null", "--robot.cameras={}"]
    _record(
        [sys.executable, str(LAUNCHER), "--servo-profile", *robot],
        source_root,
        tmp_path / "out",
        tmp_path,
        {"HANDSHADOW_BUS_LOG": str(log), "HANDSHADOW_BUS_START": json.dumps(source_actions[0].tolist())},
        episode_time_s=0.3,
    )

    entries = _bus_log(log)
    first_goal = next(i for i, e in enumerate(entries) if e.get("data") == "Goal_Position")
    writes = {(e["motor"], e["data"]): e["value"] for e in entries[:first_goal] if e["op"] == "write"}
    for motor in MOTORS:
        assert (
            writes[(motor, "P_Coefficient")],
            writes[(motor, "I_Coefficient")],
            writes[(motor, "D_Coefficient")],
        ) == (12, 0, 24)
        assert writes[(motor, "Acceleration")] == (100 if motor == "gripper" else 50)
    assert entries[0] == {"op": "torque", "enabled": False}
    assert entries[first_goal - 1] == {"op": "torque", "enabled": True}


def test_record_in_simulation_tracks_the_converted_actions(
    source: tuple[Path, np.ndarray], tmp_path: Path
) -> None:
    source_root, source_actions = source
    robot = [
        "--robot.type=so101_sim",
        f"--robot.fps={FPS}",
        "--robot.cameras={front: {width: 64, height: 48}}",
        f"--robot.max_relative_target={CAP}",
    ]
    _record(
        [str(Path(sys.executable).with_name("lerobot-record")), *robot],
        source_root,
        tmp_path / "out",
        tmp_path,
        {},
        _episode_time_s(source_actions),
    )

    dataset, actions, states = dataset_columns(tmp_path / "out", "local/replayed")
    assert dataset.meta.robot_type == "so101_sim"
    assert dataset.meta.features["observation.images.front"]["shape"] == (48, 64, 3)
    assert len(actions) >= LEAD_IN + len(source_actions), f"only {len(actions)} frames: machine too slow"
    np.testing.assert_allclose(actions, _expected_programme(source_actions, len(actions)), atol=1e-4)

    # The lead-in brought the simulated arm from its rest pose (all zeros) to the first action...
    assert np.abs(states[0]).max() < 0.5
    assert np.abs(states[LEAD_IN] - source_actions[0]).max() < 1.0
    # ...and during playback the state read one frame later tracks each action.
    n = min(len(source_actions), len(states) - LEAD_IN - 1)  # a loaded machine may record one frame less
    error = states[LEAD_IN + 1 : LEAD_IN + n + 1] - actions[LEAD_IN : LEAD_IN + n]
    rms, worst = np.sqrt(np.mean(error**2, axis=0)), np.abs(error).max(axis=0)
    print("so101_sim tracking error after 1/fps (action units: deg, gripper 0-100):")
    for name, r, w in zip(ACTION_NAMES, rms, worst, strict=True):
        print(f"  {name:18s} rms {r:.3f}  max {w:.3f}")
    # measured (issue 22): max 0.027° (wrist_flex) on the arm, 0.032 on the gripper; bounds ~2x
    assert worst[:5].max() < 0.06 and worst[5] < 0.07, worst


def test_lerobot_replay_sends_the_converted_actions(source: tuple[Path, np.ndarray], tmp_path: Path) -> None:
    """The README's ``lerobot-replay`` command (``--play_sounds=false``: no speech engine needed) on
    the mocked follower: the goals written are the converted episode's actions, in order."""
    source_root, source_actions = source
    log = tmp_path / "bus.jsonl"
    env = {key: value for key, value in os.environ.items() if key not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(PYTHONPATH=str(REPO), HF_HUB_OFFLINE="1", HF_DATASETS_OFFLINE="1",
               HF_LEROBOT_CALIBRATION=str(tmp_path / "calibration"), HANDSHADOW_BUS_LOG=str(log),
               HANDSHADOW_BUS_START=json.dumps(source_actions[0].tolist()))
    cmd = [sys.executable, str(LAUNCHER), "--replay", "--robot.type=so101_follower",
           "--robot.port=/dev/null", "--robot.id=replay_arm", "--robot.cameras={}",
           "--dataset.repo_id=local/handshadow_gt", f"--dataset.root={source_root}", "--dataset.episode=0",
           f"--dataset.fps={FPS}", "--play_sounds=false"]
    proc = subprocess.run(cmd, cwd=tmp_path, env=env, stdin=subprocess.DEVNULL, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-4000:]
    entries = _bus_log(log)
    goals = np.array([[e["values"][m] for m in MOTORS] for e in entries if e.get("data") == "Goal_Position"])
    np.testing.assert_allclose(goals, source_actions, atol=1e-4)


def test_servo_profile_needs_a_connected_follower(tmp_path: Path) -> None:
    follower = SO101Follower(SO101FollowerConfig(port="/dev/null", calibration_dir=tmp_path))
    with pytest.raises(ConnectionError, match=r"call robot\.connect\(\) before"):
        apply_paper_servo_profile(follower)
