"""The ``so101_sim`` robot: follower-compatible keys and units, timing, safety, rendered cameras."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lerobot.robots.so_follower import SO101Follower, SO101FollowerConfig
from lerobot.robots.utils import make_robot_from_config
from lerobot.utils.errors import DeviceNotConnectedError

from lerobot_handshadow.robot.config_so101_sim import SO101SimConfig
from lerobot_handshadow.robot.sim_config import SimCameraConfig
from lerobot_handshadow.robot.so101 import ACTION_NAMES, JointLimits, action_limits
from lerobot_handshadow.robot.so101_sim import SO101Sim


def _robot(tmp_path: Path, **overrides: object) -> SO101Sim:
    settings = {"cameras": {"front": SimCameraConfig(width=80, height=60)}, **overrides}
    config = SO101SimConfig(calibration_dir=tmp_path, **settings)
    robot = make_robot_from_config(config)  # LeRobot's own factory finds the class
    assert isinstance(robot, SO101Sim)
    return robot


@pytest.fixture
def robot(tmp_path: Path) -> SO101Sim:
    robot = _robot(tmp_path)
    robot.connect()
    yield robot
    robot.disconnect()


def test_same_keys_as_the_real_follower(tmp_path: Path) -> None:
    follower = SO101Follower(
        SO101FollowerConfig(port="/dev/null", calibration_dir=tmp_path)
    )  # bus stays closed
    sim = _robot(tmp_path)
    assert sim.action_features == follower.action_features
    assert list(sim.action_features) == list(ACTION_NAMES)
    assert sim.observation_features == {**follower.observation_features, "front": (60, 80, 3)}


def test_observation_starts_at_initial_action_and_renders(tmp_path: Path) -> None:
    start = [10.0, -20.0, 30.0, 15.0, -5.0, 40.0]
    robot = _robot(tmp_path, initial_action=start)
    robot.connect()
    obs = robot.get_observation()
    np.testing.assert_allclose([obs[k] for k in ACTION_NAMES], start, atol=0.05)
    assert obs["front"].shape == (60, 80, 3) and obs["front"].dtype == np.uint8
    robot.disconnect()
    with pytest.raises(DeviceNotConnectedError):
        robot.get_observation()


def test_each_send_action_simulates_one_frame_and_tracks(robot: SO101Sim) -> None:
    goal = dict(zip(ACTION_NAMES, [20.0, -15.0, 25.0, 10.0, -30.0, 60.0], strict=True))
    image_before = robot.get_observation()["front"]
    for k in range(1, 31):
        robot.send_action(goal)
        assert robot.scene.time_s == pytest.approx(k / 30)
    obs = robot.get_observation()
    np.testing.assert_allclose([obs[k] for k in ACTION_NAMES], list(goal.values()), atol=0.5)
    assert np.abs(obs["front"].astype(int) - image_before).sum() > 1000  # the camera sees the arm move


def test_limits_nan_and_unknown_keys(robot: SO101Sim) -> None:
    low, high = action_limits()
    sent = robot.send_action({"shoulder_pan.pos": 500.0, "gripper.pos": -40.0})
    assert sent["shoulder_pan.pos"] == pytest.approx(high[0]) and sent["gripper.pos"] == pytest.approx(low[5])
    with pytest.raises(ValueError, match="non-finite"):
        robot.send_action({"elbow_flex.pos": float("nan")})
    with pytest.raises(KeyError, match="no motors"):
        robot.send_action({"elbow.pos": 1.0})


def test_max_relative_target_caps_against_the_measured_position(tmp_path: Path) -> None:
    robot = _robot(tmp_path, max_relative_target=5.0, cameras={})
    robot.connect()
    goal = dict(zip(ACTION_NAMES, [60.0, -40.0, 50.0, 30.0, -70.0, 90.0], strict=True))
    present = np.array([robot.get_observation()[k] for k in ACTION_NAMES])
    for _ in range(40):
        sent_action = robot.send_action(goal)
        sent = np.array([sent_action[k] for k in ACTION_NAMES])
        assert np.abs(sent - present).max() <= 5.0 + 1e-9
        present = np.array([robot.get_observation()[k] for k in ACTION_NAMES])
    np.testing.assert_allclose(present, list(goal.values()), atol=1.0)  # still arrives, in ≥ 18 frames
    robot.disconnect()


def test_range_units_map_the_joint_range_to_plus_minus_100(tmp_path: Path) -> None:
    robot = _robot(tmp_path, use_degrees=False, cameras={})
    robot.connect()
    for _ in range(60):
        robot.send_action(dict(zip(ACTION_NAMES, [100.0, 0.0, -100.0, 0.0, 0.0, 100.0], strict=True)))
    q_rad, gripper_rad = robot.scene.joint_positions()
    limits = JointLimits()
    assert q_rad[0] == pytest.approx(limits.arm_upper_rad[0], abs=0.02)
    assert q_rad[2] == pytest.approx(limits.arm_lower_rad[2], abs=0.02)
    assert gripper_rad == pytest.approx(limits.gripper_upper_rad, abs=0.02)
    robot.disconnect()


def test_configuration_errors() -> None:
    with pytest.raises(ValueError, match="initial_action needs 6 values"):
        SO101SimConfig(initial_action=[0.0])
    with pytest.raises(ValueError, match=r"--robot\.fps must be > 0"):
        SO101SimConfig(fps=0)
    with pytest.raises(ValueError, match="width and height"):
        SO101SimConfig(cameras={"top": SimCameraConfig(width=0)})
