"""Replay through LeRobot's real ``FeetechMotorsBus`` (0.6.1) with only the serial port faked.

``tests/fake_feetech_serial.py`` answers the Feetech packets; LeRobot's ``SOFollower`` connects
(model and firmware checks), finds its calibration file matching the servos' registers (no
prompt), ``configure()`` writes the servo registers, and every ``send_action`` is normalised back
to ticks by the bus. The expected ticks are physical, not LeRobot's formula: an STS3215 turns 4096
steps per revolution, so in degree mode ``2048 + deg · 4096 / 360`` on a range centred at tick
2048; in ``[-100, 100]`` mode the paper's ``a_norm`` over the calibrated range (REFERENCE §1.8);
the gripper ``range_min + g / 100 · (range_max − range_min)``. LeRobot 0.7 replaces this bus with
``SerialMotorsBus`` (rustypot); this test is for 0.6.1.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip(
    "scservo_sdk",
    reason="the fake serial port sits under LeRobot 0.6's FeetechMotorsBus (scservo_sdk); LeRobot 0.7's "
    "SerialMotorsBus drives the servos through rustypot, which this fake does not cover yet",
)
from fake_feetech_serial import ADDR, ServoChain
from lerobot.datasets import LeRobotDataset
from lerobot.motors import MotorNormMode
from lerobot.robots.so_follower import SOFollower, SOFollowerRobotConfig
from lerobot.teleoperators.utils import make_teleoperator_from_config
from lerobot_units import MOTOR_NAMES, calibrated_bus
from replay_helpers import make_source_dataset

from lerobot_handshadow.robot.config_handshadow import HandshadowConfig

P_COEFFICIENT, D_COEFFICIENT, I_COEFFICIENT, OPERATING_MODE = 21, 22, 23, 33
N = 20
REPO = Path(__file__).resolve().parents[2]


def _source_actions() -> np.ndarray:
    """(N, 6) follower actions: arm ±60 (degrees or [-100, 100]), gripper 10…90."""
    t = np.arange(N) / 30.0
    arm = 60.0 * np.sin(2 * np.pi * 0.8 * t[:, None] + np.arange(5))
    return np.c_[arm, 50.0 + 40.0 * np.sin(2 * np.pi * 0.8 * t)]


@pytest.mark.parametrize("use_degrees", [True, False], ids=["degrees", "range_m100_100"])
def test_replay_writes_the_expected_servo_ticks(tmp_path: Path, use_degrees: bool) -> None:
    actions = _source_actions()
    make_source_dataset(tmp_path / "src", fps=30, image_hw=None, actions=[actions])
    calibration = calibrated_bus(
        MotorNormMode.DEGREES if use_degrees else MotorNormMode.RANGE_M100_100
    ).calibration
    (tmp_path / "cal").mkdir()
    (tmp_path / "cal" / "arm.json").write_text(
        json.dumps({m: dataclasses.asdict(c) for m, c in calibration.items()})
    )
    lo = np.array([calibration[m].range_min for m in MOTOR_NAMES], dtype=np.float64)
    hi = np.array([calibration[m].range_max for m in MOTOR_NAMES], dtype=np.float64)
    servos = ServoChain({i + 1: (int(lo[i]), int(hi[i]), 2048) for i in range(6)})

    with servos.as_serial_port():
        robot = SOFollower(
            SOFollowerRobotConfig(
                port="/dev/ttyACM_fake",
                id="arm",
                cameras={},
                calibration_dir=tmp_path / "cal",
                use_degrees=use_degrees,
            )
        )
        robot.connect()  # a mismatching calibration would prompt (input) and fail here: stdin is closed
        for i in range(1, 7):  # configure() wrote LeRobot's servo settings
            assert (
                servos.byte(i, P_COEFFICIENT),
                servos.byte(i, I_COEFFICIENT),
                servos.byte(i, D_COEFFICIENT),
            ) == (16, 0, 32)
            assert servos.byte(i, OPERATING_MODE) == 0 and servos.byte(i, ADDR["Torque_Enable"]) == 1
        teleop = make_teleoperator_from_config(
            HandshadowConfig(
                repo_id="local/handshadow_source",
                root=str(tmp_path / "src"),
                calibration_dir=tmp_path / "tcal",
                lead_in_s=0.0,
                use_degrees=use_degrees,
                max_step=200.0,
            )
        )
        teleop.connect()
        observed = []
        n_writes = len(servos.goal_writes())
        for _ in range(N):
            obs = robot.get_observation()
            observed.append([obs[f"{m}.pos"] for m in MOTOR_NAMES])
            robot.send_action(teleop.get_action())
        obs = robot.get_observation()
        observed.append([obs[f"{m}.pos"] for m in MOTOR_NAMES])
        robot.disconnect()
        teleop.disconnect()

    goals = np.array(
        [[w[i + 1] for i in range(6)] for w in servos.goal_writes()[n_writes:]], dtype=np.float64
    )
    assert goals.shape == (N, 6)
    if use_degrees:
        arm = 2048 + actions[:, :5] * 4096 / 360
    else:
        arm = lo[:5] + (actions[:, :5] + 100.0) / 200.0 * (hi[:5] - lo[:5])
    gripper = lo[5] + actions[:, 5] / 100.0 * (hi[5] - lo[5])
    expected = np.c_[arm, gripper]
    assert np.abs(goals - expected).max() <= 1.5, np.abs(goals - expected).max(axis=0)  # LeRobot truncates
    # the present position read back through LeRobot's normalisation is the previous action (±1 tick)
    np.testing.assert_allclose(np.array(observed)[1:], actions, atol=0.2)
    assert all(servos.byte(i, ADDR["Torque_Enable"]) == 0 for i in range(1, 7))  # torque off at disconnect


@pytest.mark.slow
def test_lerobot_record_replays_through_the_real_bus(tmp_path: Path) -> None:
    """The real ``lerobot-record`` CLI, ``--robot.type=so101_follower``, only ``serial.Serial`` faked
    (``tests/launchers/record_fake_serial.py``): each recorded frame's goal ticks are the physical
    ticks of the teleoperator's programme (first action held through the lead-in, then the
    source, then the last held), and ``observation.state`` is what LeRobot read back."""
    fps, lead_in_s = 15, 0.2
    actions = _source_actions()[:15]
    make_source_dataset(tmp_path / "src", fps=fps, image_hw=None, actions=[actions])
    calibration = calibrated_bus(MotorNormMode.DEGREES).calibration
    (tmp_path / "cal").mkdir()
    (tmp_path / "cal" / "arm.json").write_text(
        json.dumps({m: dataclasses.asdict(c) for m, c in calibration.items()})
    )
    first_ticks = 2048 + actions[0] * 4096 / 360  # start where the first action is (no lead-in travel)
    servos = {
        i + 1: [
            calibration[m].range_min,
            calibration[m].range_max,
            round(float(first_ticks[i])) if i < 5 else 2048,
        ]
        for i, m in enumerate(MOTOR_NAMES)
    }
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(
        PYTHONPATH=str(REPO),
        HF_HUB_OFFLINE="1",
        HF_DATASETS_OFFLINE="1",
        HF_LEROBOT_HOME=str(tmp_path / "hf"),
        HANDSHADOW_SERVOS=json.dumps(servos),
        HANDSHADOW_SERVO_LOG=str(tmp_path / "servos.json"),
    )
    flags = [
        "--robot.type=so101_follower",
        "--robot.port=/dev/ttyACM_fake",
        "--robot.id=arm",
        "--robot.cameras={}",
        f"--robot.calibration_dir={tmp_path / 'cal'}",
        "--teleop.type=handshadow",
        "--teleop.repo_id=local/handshadow_source",
        f"--teleop.root={tmp_path / 'src'}",
        f"--teleop.lead_in_s={lead_in_s}",
        "--teleop.max_step=200",
        f"--teleop.fps={fps}",
        "--dataset.repo_id=local/replayed",
        f"--dataset.root={tmp_path / 'out'}",
        f"--dataset.fps={fps}",
        f"--dataset.episode_time_s={lead_in_s + len(actions) / fps + 0.3}",
        "--dataset.num_episodes=1",
        "--dataset.push_to_hub=false",
        "--dataset.single_task=replay",
        "--play_sounds=false",
    ]
    proc = subprocess.run(
        [sys.executable, str(REPO / "tests" / "launchers" / "record_fake_serial.py"), *flags],
        cwd=tmp_path,
        env=env,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    log = json.loads((tmp_path / "servos.json").read_text())
    goals = np.array([[g[str(i + 1)] for i in range(6)] for g in log["goals"]], dtype=np.float64)
    table = LeRobotDataset("local/replayed", root=tmp_path / "out").hf_dataset.with_format("numpy")
    recorded, state = (
        np.asarray(table["action"], np.float64),
        np.asarray(table["observation.state"], np.float64),
    )
    lead_in = round(lead_in_s * fps)
    assert len(goals) == len(recorded) >= lead_in + len(actions), (len(goals), len(recorded))
    programme = np.vstack(
        [
            np.repeat(actions[:1], lead_in, 0),
            actions,
            np.repeat(actions[-1:], len(goals) - lead_in - len(actions), 0),
        ]
    )
    lo = np.array([calibration[m].range_min for m in MOTOR_NAMES], dtype=np.float64)
    hi = np.array([calibration[m].range_max for m in MOTOR_NAMES], dtype=np.float64)
    expected = np.c_[2048 + programme[:, :5] * 4096 / 360, lo[5] + programme[:, 5] / 100.0 * (hi[5] - lo[5])]
    assert np.abs(goals - expected).max() <= 1.5, np.abs(goals - expected).max(axis=0)
    np.testing.assert_allclose(recorded, programme, atol=1e-4)
    np.testing.assert_allclose(state[1:], programme[:-1], atol=0.2)  # read back through LeRobot's bus
    for registers in log["registers"].values():
        assert (registers[P_COEFFICIENT], registers[I_COEFFICIENT], registers[D_COEFFICIENT]) == (16, 0, 32)
