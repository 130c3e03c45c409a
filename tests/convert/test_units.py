"""so101 unit conversion against LeRobot's own servo normalisation (the real bus code, no port)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from lerobot.motors import Motor, MotorCalibration, MotorNormMode
from lerobot.motors.motors_bus import SerialMotorsBus
from lerobot.robots.so_follower import SOFollower, SOFollowerRobotConfig
from lerobot_units import follower_bus_class

from lerobot_handshadow.robot.so101 import (
    ACTION_NAMES,
    ARM_JOINTS,
    MOTORS,
    ActionUnits,
    JointLimits,
    action_limits,
    action_to_joints,
    joints_to_action,
)

TICKS_PER_RAD = 4095 / (2 * np.pi)  # STS3215: 4096 steps per turn, LeRobot uses resolution − 1
MID_TICK = 2048


def _calibrated_bus(arm_mode: MotorNormMode) -> tuple[SerialMotorsBus, JointLimits]:
    """A follower bus calibrated so that each joint's range is the URDF limits (in whole ticks, centred
    on tick 2048 for the arm so that degree-mode zero is the URDF zero), and those limits in rad."""
    nominal = JointLimits()
    half_arm = np.rint(np.maximum(-nominal.lower_rad[:5], nominal.upper_rad[:5]) * TICKS_PER_RAD)
    lo_ticks = np.r_[MID_TICK - half_arm, np.rint(MID_TICK + nominal.gripper_lower_rad * TICKS_PER_RAD)]
    hi_ticks = np.r_[MID_TICK + half_arm, np.rint(MID_TICK + nominal.gripper_upper_rad * TICKS_PER_RAD)]
    motors = {name: Motor(i + 1, "sts3215", arm_mode if i < 5 else MotorNormMode.RANGE_0_100)
              for i, name in enumerate(MOTORS)}
    calibration = {name: MotorCalibration(id=i + 1, drive_mode=0, homing_offset=0, range_min=int(lo_ticks[i]),
                                          range_max=int(hi_ticks[i])) for i, name in enumerate(MOTORS)}
    lower, upper = (lo_ticks - MID_TICK) / TICKS_PER_RAD, (hi_ticks - MID_TICK) / TICKS_PER_RAD
    limits = JointLimits(tuple(lower[:5]), tuple(upper[:5]), float(lower[5]), float(upper[5]))
    return follower_bus_class()(port="/dev/null", motors=motors, calibration=calibration), limits


@pytest.mark.parametrize(("arm_mode", "units"), [
    (MotorNormMode.DEGREES, ActionUnits.DEGREES), (MotorNormMode.RANGE_M100_100, ActionUnits.RANGE_M100_100),
])
def test_matches_lerobot_normalisation(arm_mode: MotorNormMode, units: ActionUnits) -> None:
    bus, limits = _calibrated_bus(arm_mode)
    rng = np.random.default_rng(0)
    for _ in range(50):
        ticks = np.array([rng.integers(c.range_min, c.range_max + 1) for c in bus.calibration.values()])
        normalised = bus._normalize({i + 1: int(t) for i, t in enumerate(ticks)})
        q = (ticks - MID_TICK) / TICKS_PER_RAD
        ours = joints_to_action(q[:5], q[5], units, limits)
        np.testing.assert_allclose(ours, [normalised[i + 1] for i in range(6)], atol=1e-9)
        back = bus._unnormalize({i + 1: float(v) for i, v in enumerate(ours)})
        np.testing.assert_allclose([back[i + 1] for i in range(6)], ticks, atol=1)  # LeRobot truncates to int


@pytest.mark.parametrize("units", list(ActionUnits))
def test_limits_and_mid_range(units: ActionUnits) -> None:
    limits = JointLimits()
    low, high = action_limits(units, limits)
    if units is ActionUnits.DEGREES:
        np.testing.assert_allclose(low[:5], np.rad2deg(limits.lower_rad[:5]))
        np.testing.assert_allclose(high[:5], np.rad2deg(limits.upper_rad[:5]))
        np.testing.assert_allclose(joints_to_action(np.zeros(5), 0.0, units)[:5], 0.0)  # zero = mid-range
    else:
        np.testing.assert_allclose(low[:5], -100.0)
        np.testing.assert_allclose(high[:5], 100.0)
        mid = 0.5 * (limits.lower_rad + limits.upper_rad)
        np.testing.assert_allclose(joints_to_action(mid[:5], mid[5], units)[:5], 0.0, atol=1e-12)
    assert (low[5], high[5]) == pytest.approx((0.0, 100.0))  # gripper: 0 closed … 100 open, every mode
    mid_gripper = 0.5 * (limits.gripper_lower_rad + limits.gripper_upper_rad)
    assert joints_to_action(np.zeros(5), mid_gripper, units)[5] == pytest.approx(50.0)


@pytest.mark.parametrize("units", list(ActionUnits))
def test_round_trip_batched(units: ActionUnits) -> None:
    limits = JointLimits()
    rng = np.random.default_rng(1)
    q = rng.uniform(limits.lower_rad[:5], limits.upper_rad[:5], size=(7, 3, 5))
    g = rng.uniform(limits.gripper_lower_rad, limits.gripper_upper_rad, size=(7, 3))
    action = joints_to_action(q, g, units)
    assert action.shape == (7, 3, 6)
    q_back, g_back = action_to_joints(action, units)
    np.testing.assert_allclose(q_back, q, atol=1e-12)
    np.testing.assert_allclose(g_back, g, atol=1e-12)


def test_action_names_match_the_real_follower(tmp_path: Path) -> None:
    robot = SOFollower(SOFollowerRobotConfig(port="/dev/null", cameras={}, calibration_dir=tmp_path))
    assert tuple(robot.action_features) == ACTION_NAMES
    assert MOTORS[:5] == ARM_JOINTS
    assert robot.bus.motors["gripper"].norm_mode is MotorNormMode.RANGE_0_100
    assert robot.bus.motors["shoulder_pan"].norm_mode is MotorNormMode.DEGREES  # use_degrees default
