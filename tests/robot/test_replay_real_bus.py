"""Replay through LeRobot's real servo bus, with only the serial device faked (LeRobot 0.6 and 0.7).

The robot's port is a real pseudo-terminal served by ``tests/fake_feetech_serial.py`` (an STS3215
chain answering Feetech packets), so everything above the tty runs as on the arm: LeRobot 0.6.1's
``FeetechMotorsBus`` through ``scservo_sdk`` and pyserial, or 0.7's ``SerialMotorsBus`` through
rustypot, which opens the device from Rust. ``SOFollower`` connects (model and firmware checks),
finds its calibration file matching the servos' registers (no prompt), ``configure()`` writes the
servo registers, and every ``send_action`` is normalised back to ticks by the bus.

The expected ticks are physical, not LeRobot's formula: an STS3215 turns 4096 steps per revolution,
so in degree mode ``2048 + deg · 4096 / 360`` on a range centred at tick 2048; in ``[-100, 100]``
mode the paper's ``a_norm`` over the calibrated range (REFERENCE §1.8); the gripper
``range_min + g / 100 · (range_max − range_min)``. LeRobot truncates to whole ticks and scales
degrees by 4095 / 360: max |goal − expected| measured 1.08 ticks (degrees) and 0.99 ([-100, 100]),
the same on 0.6.1 and 0.7.1, hence ``TICK_TOLERANCE``. The source dataset records its units as a
converted one does (``meta/handshadow/config.yaml``), so a teleoperator that ignored
``use_degrees`` refuses it.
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
from fake_feetech_serial import ServoChain
from lerobot.motors import MotorCalibration, MotorNormMode
from lerobot.robots.so_follower import SOFollower, SOFollowerRobotConfig
from lerobot.teleoperators.utils import make_teleoperator_from_config
from lerobot_units import MOTOR_NAMES, calibrated_bus
from replay_helpers import dataset_columns, make_source_dataset

from lerobot_handshadow.robot.config_handshadow import HandshadowConfig
from lerobot_handshadow.robot.handshadow import CONVERTER_CONFIG

N = 20
TICK_TOLERANCE = 1.5
"""Ticks: LeRobot's ``int()`` truncation (< 1) plus its 4095-per-turn degree scale (≤ 0.17 at 60°);
measured max 1.08."""
STATE_TOLERANCE = 0.15
"""Action units: under a tick read back through LeRobot's normalisation, measured max 0.087
(degrees: 0.088 per tick) and 0.090 ([-100, 100] and the gripper: 0.055–0.093 per tick)."""


def _source_actions() -> np.ndarray:
    """(N, 6) follower actions: arm ±60 (degrees or [-100, 100]), gripper 10…90, as the dataset
    stores them (float32: a ``start_action`` 1e-6 off the first would add a one-frame ramp)."""
    t = np.arange(N) / 30.0
    arm = 60.0 * np.sin(2 * np.pi * 0.8 * t[:, None] + np.arange(5))
    return np.c_[arm, 50.0 + 40.0 * np.sin(2 * np.pi * 0.8 * t)].astype(np.float32).astype(np.float64)


def _write_source(root: Path, actions: np.ndarray, fps: int, use_degrees: bool) -> None:
    """A source dataset of ``actions`` recording its units as the converter does (``output.units``)."""
    make_source_dataset(root, fps=fps, image_hw=None, actions=[actions])
    (root / CONVERTER_CONFIG).parent.mkdir(parents=True, exist_ok=True)
    (root / CONVERTER_CONFIG).write_text(
        f"output:\n  units: {'degrees' if use_degrees else 'range_m100_100'}\n"
    )


def _write_calibration(directory: Path, use_degrees: bool) -> dict[str, MotorCalibration]:
    """The follower's calibration file ``arm.json`` over the URDF ranges (``calibrated_bus``)."""
    calibration = calibrated_bus(
        MotorNormMode.DEGREES if use_degrees else MotorNormMode.RANGE_M100_100
    ).calibration
    directory.mkdir()
    (directory / "arm.json").write_text(
        json.dumps({m: dataclasses.asdict(c) for m, c in calibration.items()})
    )
    return calibration


def _physical_ticks(
    actions: np.ndarray, calibration: dict[str, MotorCalibration], use_degrees: bool
) -> np.ndarray:
    """(n, 6) goal ticks an STS3215 (4096 steps per turn) needs for follower ``actions``."""
    lo = np.array([calibration[m].range_min for m in MOTOR_NAMES], dtype=np.float64)
    hi = np.array([calibration[m].range_max for m in MOTOR_NAMES], dtype=np.float64)
    if use_degrees:
        arm = 2048 + actions[:, :5] * 4096 / 360
    else:
        arm = lo[:5] + (actions[:, :5] + 100.0) / 200.0 * (hi[:5] - lo[:5])
    return np.c_[arm, lo[5] + actions[:, 5] / 100.0 * (hi[5] - lo[5])]


def _assert_configured(servos: ServoChain) -> None:
    """``SOFollower.configure()`` wrote LeRobot's servo settings to every servo. The P, I, D gains
    are ``SOFollowerConfig.position_{p,i,d}_coefficient`` in 0.6.1 and 0.7.1 alike (defaults 16, 0,
    32; the STS3215 leaves the factory with 32, 0, 32); the rest are literals of ``configure()`` and
    of the bus's ``configure_motors()``, the same in both versions."""
    config = SOFollowerRobotConfig(port="unused")
    expected = {
        "P_Coefficient": config.position_p_coefficient,
        "I_Coefficient": config.position_i_coefficient,
        "D_Coefficient": config.position_d_coefficient,
        "Operating_Mode": 0,  # position
        "Return_Delay_Time": 0,
        "Acceleration": 254,
        "Maximum_Acceleration": 254,
    }
    gripper = {"Max_Torque_Limit": 500, "Protection_Current": 250, "Overload_Torque": 25}
    for i in range(1, 7):
        for name, value in (expected | gripper if i == 6 else expected).items():
            assert servos.last_write(i, name) == value, (i, name, servos.last_write(i, name))


@pytest.mark.parametrize("use_degrees", [True, False], ids=["degrees", "range_m100_100"])
def test_replay_writes_the_expected_servo_ticks(tmp_path: Path, use_degrees: bool) -> None:
    actions = _source_actions()
    _write_source(tmp_path / "src", actions, fps=30, use_degrees=use_degrees)
    calibration = _write_calibration(tmp_path / "cal", use_degrees)
    servos = ServoChain(
        {i + 1: (calibration[m].range_min, calibration[m].range_max, 2048) for i, m in enumerate(MOTOR_NAMES)}
    )

    with servos.on_pty() as port:
        robot = SOFollower(
            SOFollowerRobotConfig(
                port=port, id="arm", cameras={}, calibration_dir=tmp_path / "cal", use_degrees=use_degrees
            )
        )
        robot.connect()  # a mismatching calibration would prompt (input) and fail here: stdin is closed
        _assert_configured(servos)
        assert all(servos.value(i, "Torque_Enable") == 1 for i in range(1, 7))
        teleop = make_teleoperator_from_config(
            HandshadowConfig(
                repo_id="local/handshadow_source",
                root=str(tmp_path / "src"),
                calibration_dir=tmp_path / "tcal",
                lead_in_s=0.0,
                use_degrees=use_degrees,
                max_step=200.0,
                start_action=actions[0].tolist(),  # no approach ramp: the programme is the source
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
    error = np.abs(goals - _physical_ticks(actions, calibration, use_degrees))
    assert error.max() <= TICK_TOLERANCE, error.max(axis=0)
    # the present position read back through LeRobot's normalisation is the previous action
    np.testing.assert_allclose(np.array(observed)[1:], actions, atol=STATE_TOLERANCE)
    assert all(servos.value(i, "Torque_Enable") == 0 for i in range(1, 7))  # torque off at disconnect


@pytest.mark.slow
def test_lerobot_record_replays_through_the_real_bus(tmp_path: Path) -> None:
    """The real ``lerobot-record`` CLI as typed, ``--robot.type=so101_follower``, its port the fake
    servos' pty (served from this process): each recorded frame's goal ticks are the physical
    ticks of the teleoperator's programme (first action held through the lead-in, then the
    source, then the last held), and ``observation.state`` is what LeRobot read back."""
    fps, lead_in_s = 15, 0.2
    actions = _source_actions()[:15]
    _write_source(tmp_path / "src", actions, fps=fps, use_degrees=True)
    calibration = _write_calibration(tmp_path / "cal", use_degrees=True)
    first_ticks = np.rint(_physical_ticks(actions[:1], calibration, use_degrees=True)[0])
    servos = ServoChain(  # standing at the first action: start_action is set there
        {
            i + 1: (calibration[m].range_min, calibration[m].range_max, int(first_ticks[i]))
            for i, m in enumerate(MOTOR_NAMES)
        }
    )
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(
        PYTHONPATH=str(Path(__file__).resolve().parents[2]),
        HF_HUB_OFFLINE="1",
        HF_DATASETS_OFFLINE="1",
        HF_LEROBOT_HOME=str(tmp_path / "hf"),
    )
    with servos.on_pty() as port:
        flags = [
            "--robot.type=so101_follower",
            f"--robot.port={port}",
            "--robot.id=arm",
            "--robot.cameras={}",
            f"--robot.calibration_dir={tmp_path / 'cal'}",
            "--teleop.type=handshadow",
            "--teleop.repo_id=local/handshadow_source",
            f"--teleop.root={tmp_path / 'src'}",
            f"--teleop.lead_in_s={lead_in_s}",
            "--teleop.max_step=200",
            f"--teleop.fps={fps}",
            f"--teleop.start_action={json.dumps(actions[0].tolist())}",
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
            [str(Path(sys.executable).with_name("lerobot-record")), *flags],
            cwd=tmp_path,
            env=env,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=600,
        )
    assert proc.returncode == 0, proc.stderr[-4000:]
    goals = np.array([[g[i + 1] for i in range(6)] for g in servos.goal_writes()], dtype=np.float64)
    _, recorded, state = dataset_columns(tmp_path / "out", "local/replayed")
    lead_in = round(lead_in_s * fps)
    assert len(goals) == len(recorded) >= lead_in + len(actions), (len(goals), len(recorded))
    programme = np.vstack(
        [
            np.repeat(actions[:1], lead_in, 0),
            actions,
            np.repeat(actions[-1:], len(goals) - lead_in - len(actions), 0),
        ]
    )
    error = np.abs(goals - _physical_ticks(programme, calibration, use_degrees=True))
    assert error.max() <= TICK_TOLERANCE, error.max(axis=0)
    np.testing.assert_allclose(recorded, programme, atol=1e-4)
    np.testing.assert_allclose(state[1:], programme[:-1], atol=STATE_TOLERANCE)  # read back by LeRobot
    _assert_configured(servos)
