"""Expected follower actions from LeRobot's own normalisation (the follower's bus ``_normalize``).

Joint angles become STS3215 ticks (4096 per turn, LeRobot's resolution − 1 per 2π; tick 2048 at
the URDF zero), and a real bus of the class ``so101_follower`` uses (LeRobot 0.7's
``SerialMotorsBus``, 0.6's ``FeetechMotorsBus``; no port opened) calibrated over the URDF joint
ranges normalises them: ``MotorNormMode.DEGREES`` or ``RANGE_M100_100`` for the arm,
``RANGE_0_100`` for the gripper, as ``so101_follower`` configures them. Nothing here calls
``robot.so101``'s conversion; only the URDF limits (``../shared`` URDF facts, REFERENCE §3) are
typed in.
"""

from __future__ import annotations

import numpy as np
from lerobot.motors import Motor, MotorCalibration, MotorNormMode
from lerobot.robots.so_follower import so_follower as so_follower_module

MOTOR_NAMES = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper")
URDF_LOWER_RAD = np.array([-1.91986, -1.74533, -1.69, -1.65806, -2.74385, -0.174533])
URDF_UPPER_RAD = np.array([1.91986, 1.74533, 1.69, 1.65806, 2.84121, 1.74533])
TICKS_PER_RAD = 4095 / (2 * np.pi)
MID_TICK = 2048


def follower_bus_class() -> type:
    """The bus class ``SOFollower`` builds: the generic ``SerialMotorsBus`` of LeRobot >= 0.7, or
    ``FeetechMotorsBus`` in 0.6 (in 0.7 a deprecated alias)."""
    return getattr(so_follower_module, "SerialMotorsBus", None) or so_follower_module.FeetechMotorsBus


def calibrated_bus(arm_mode: MotorNormMode):
    """A follower bus calibrated over the URDF ranges. Degree mode puts zero at the middle of the
    calibrated range, so there the arm ranges are made symmetric about the URDF zero (the wider
    side mirrored); ``RANGE_M100_100`` maps the URDF range itself onto [−100, 100]."""
    if arm_mode is MotorNormMode.DEGREES:
        half = np.maximum(-URDF_LOWER_RAD, URDF_UPPER_RAD)
        lower, upper = np.r_[-half[:5], URDF_LOWER_RAD[5]], np.r_[half[:5], URDF_UPPER_RAD[5]]
    else:
        lower, upper = URDF_LOWER_RAD, URDF_UPPER_RAD
    lo, hi = np.rint(MID_TICK + lower * TICKS_PER_RAD), np.rint(MID_TICK + upper * TICKS_PER_RAD)
    motors = {
        name: Motor(i + 1, "sts3215", arm_mode if i < 5 else MotorNormMode.RANGE_0_100)
        for i, name in enumerate(MOTOR_NAMES)
    }
    calibration = {
        name: MotorCalibration(
            id=i + 1, drive_mode=0, homing_offset=0, range_min=int(lo[i]), range_max=int(hi[i])
        )
        for i, name in enumerate(MOTOR_NAMES)
    }
    return follower_bus_class()(port="/dev/null", motors=motors, calibration=calibration)


def lerobot_actions(
    q_rad: np.ndarray, gripper_rad: np.ndarray, arm_mode: MotorNormMode = MotorNormMode.DEGREES
) -> np.ndarray:
    """(T, 6) actions LeRobot reads from servos standing at arm ``q_rad`` (T, 5) and gripper
    ``gripper_rad`` (T,): ticks rounded to whole steps (±0.044°), then ``_normalize``."""
    bus = calibrated_bus(arm_mode)
    q6 = np.concatenate([np.asarray(q_rad, np.float64), np.asarray(gripper_rad, np.float64)[:, None]], axis=1)
    ticks = np.rint(MID_TICK + q6 * TICKS_PER_RAD).astype(int)
    out = np.empty(q6.shape)
    for k, row in enumerate(ticks):
        normalised = bus._normalize({i + 1: int(t) for i, t in enumerate(row)})
        out[k] = [normalised[i + 1] for i in range(6)]
    return out
