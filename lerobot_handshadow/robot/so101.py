"""SO-101 constants and the one place that converts joint angles to follower action units.

Joint angles ``q_rad`` use the official ``so101_new_calib.urdf`` convention: zero at the middle
of each joint's range, which is also where LeRobot's degree mode puts zero after calibration.
Follower units (``so101_follower``, ``use_degrees=True``, LeRobot's default): arm joints in
degrees (``rad2deg(q_rad)``), gripper in ``RANGE_0_100`` (0 = closed, 100 = open), mapped
linearly from the gripper joint's range. The paper's ``[-100, 100]`` mode maps each arm joint's
``[lower, upper]`` range linearly onto ``[-100, 100]`` instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

import numpy as np

ARM_JOINTS: tuple[str, ...] = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll")
GRIPPER_JOINT = "gripper"
MOTORS: tuple[str, ...] = (*ARM_JOINTS, GRIPPER_JOINT)
ACTION_NAMES: tuple[str, ...] = tuple(f"{m}.pos" for m in MOTORS)
"""Action / state keys of LeRobot's ``so101_follower``, in order."""
TOOL_FRAME = "gripper_frame_link"
"""Fixed tool frame of the official URDF (z = approach direction, between the jaws)."""
BUILTIN_URDF = Path(__file__).with_name("assets") / "so101_builtin.urdf"
"""Kinematics-exact SO-101 with simple visuals (no meshes needed)."""


class ActionUnits(StrEnum):
    """How follower actions are expressed."""

    DEGREES = "degrees"
    """LeRobot default: arm in degrees (0 = mid-range), gripper 0–100 (100 = open)."""
    RANGE_M100_100 = "range_m100_100"
    """The paper's mode: arm ``(a_norm − 0.5)·200 ∈ [−100, 100]``, gripper ``a_norm·100``."""


@dataclass(frozen=True)
class JointLimits:
    """Lower/upper limits (rad) of the 5 arm joints and the gripper joint."""

    arm_lower_rad: tuple[float, ...] = (-1.91986, -1.74533, -1.69, -1.65806, -2.74385)
    arm_upper_rad: tuple[float, ...] = (1.91986, 1.74533, 1.69, 1.65806, 2.84121)
    gripper_lower_rad: float = -0.174533
    gripper_upper_rad: float = 1.74533
    """Defaults: the official ``so101_new_calib.urdf``."""

    @property
    def lower_rad(self) -> np.ndarray:
        """(6,) lower limits, arm then gripper."""
        return np.array([*self.arm_lower_rad, self.gripper_lower_rad])

    @property
    def upper_rad(self) -> np.ndarray:
        """(6,) upper limits, arm then gripper."""
        return np.array([*self.arm_upper_rad, self.gripper_upper_rad])


def joints_to_action(
    q_rad: np.ndarray, gripper_rad: np.ndarray, units: ActionUnits = ActionUnits.DEGREES,
    limits: JointLimits = JointLimits(),
) -> np.ndarray:
    """Arm angles ``(..., 5)`` rad and gripper angle ``(...)`` rad → follower action ``(..., 6)``."""
    q_rad = np.asarray(q_rad, dtype=np.float64)
    lower, upper = limits.lower_rad, limits.upper_rad
    g_norm = (np.asarray(gripper_rad, dtype=np.float64) - lower[5]) / (upper[5] - lower[5])
    if units == ActionUnits.DEGREES:
        arm = np.rad2deg(q_rad)
    else:
        arm = ((q_rad - lower[:5]) / (upper[:5] - lower[:5]) - 0.5) * 200.0
    return np.concatenate([arm, (g_norm * 100.0)[..., None]], axis=-1)


def action_to_joints(
    action: np.ndarray, units: ActionUnits = ActionUnits.DEGREES, limits: JointLimits = JointLimits()
) -> tuple[np.ndarray, np.ndarray]:
    """Follower action ``(..., 6)`` → arm angles ``(..., 5)`` rad and gripper angle ``(...)`` rad."""
    action = np.asarray(action, dtype=np.float64)
    lower, upper = limits.lower_rad, limits.upper_rad
    if units == ActionUnits.DEGREES:
        q_rad = np.deg2rad(action[..., :5])
    else:
        q_rad = lower[:5] + (action[..., :5] / 200.0 + 0.5) * (upper[:5] - lower[:5])
    gripper_rad = lower[5] + action[..., 5] / 100.0 * (upper[5] - lower[5])
    return q_rad, gripper_rad


def action_limits(units: ActionUnits = ActionUnits.DEGREES, limits: JointLimits = JointLimits()) -> tuple[
    np.ndarray, np.ndarray
]:
    """(6,) lowest and highest action values the joint limits allow, in ``units``."""
    low = joints_to_action(limits.lower_rad[:5], limits.lower_rad[5], units, limits)
    high = joints_to_action(limits.upper_rad[:5], limits.upper_rad[5], units, limits)
    return low, high
