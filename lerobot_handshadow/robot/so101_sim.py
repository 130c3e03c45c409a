"""``so101_sim``: a LeRobot ``Robot`` that is an SO-101 follower simulated in PyBullet.

Same action and observation keys as ``so101_follower`` (``shoulder_pan.pos … gripper.pos``) in the
follower's units (arm degrees, 0 = mid-range, by default; gripper 0–100, 100 = open), plus rendered
cameras ``observation.images.<name>``. ``send_action`` clamps to the joint limits, applies
``max_relative_target`` against the measured position exactly like the follower, sets the
position-control targets and steps the physics by ``1 / fps`` s (see ``config_so101_sim``).
"""

from __future__ import annotations

import logging
from functools import cached_property

import numpy as np
from lerobot.lerobot_types import RobotAction, RobotObservation
from lerobot.robots.robot import Robot
from lerobot.robots.utils import ensure_safe_goal_position
from lerobot.utils.decorators import check_if_already_connected, check_if_not_connected

from lerobot_handshadow.robot.config_so101_sim import SO101SimConfig
from lerobot_handshadow.robot.sim_config import SimSceneConfig
from lerobot_handshadow.robot.sim_scene import SimScene
from lerobot_handshadow.robot.so101 import (
    ACTION_NAMES,
    MOTORS,
    ActionUnits,
    action_limits,
    action_to_joints,
    joints_to_action,
)

logger = logging.getLogger(__name__)


class SO101Sim(Robot):
    """Simulated SO-101 follower (``--robot.type=so101_sim``)."""

    config_class = SO101SimConfig
    name = "so101_sim"

    def __init__(self, config: SO101SimConfig) -> None:
        super().__init__(config)
        self.config = config
        self.units = ActionUnits.DEGREES if config.use_degrees else ActionUnits.RANGE_M100_100
        self.cameras = dict(config.cameras)
        """Rendered camera configs by name (LeRobot's recorder sizes its image writers from this)."""
        self._low, self._high = action_limits(self.units)
        self._scene: SimScene | None = None
        self._goal = np.clip(np.asarray(config.initial_action, dtype=np.float64), self._low, self._high)

    @cached_property
    def observation_features(self) -> dict[str, type | tuple]:
        cams = {name: (cam.height, cam.width, 3) for name, cam in self.cameras.items()}
        return {**dict.fromkeys(ACTION_NAMES, float), **cams}

    @cached_property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(ACTION_NAMES, float)

    @property
    def is_connected(self) -> bool:
        return self._scene is not None

    @property
    def is_calibrated(self) -> bool:
        return True

    @property
    def scene(self) -> SimScene:
        """The PyBullet scene (connected robots only)."""
        if self._scene is None:
            raise ConnectionError("SO101Sim is not connected. Run `.connect()` first.")
        return self._scene

    @check_if_already_connected
    def connect(self, calibrate: bool = True) -> None:
        """Build the scene with the arm at rest at ``initial_action``."""
        self._scene = SimScene(SimSceneConfig(urdf_path=self.config.urdf_path, physics=self.config.physics))
        q_rad, gripper_rad = action_to_joints(self._goal, self.units)
        self._scene.reset(q_rad, float(gripper_rad))
        steps = round(self.config.physics.physics_hz / self.config.fps)
        logger.info("%s connected (%d physics steps per action)", self, steps)

    def calibrate(self) -> None:
        """Nothing to calibrate: the simulated joints are exact."""

    def configure(self) -> None:
        """Nothing to configure: gains and forces come from ``SO101SimConfig.physics``."""

    def present_action(self) -> np.ndarray:
        """(6,) measured joint positions in action units."""
        q_rad, gripper_rad = self.scene.joint_positions()
        return joints_to_action(q_rad, gripper_rad, self.units)

    @check_if_not_connected
    def get_observation(self) -> RobotObservation:
        obs: RobotObservation = dict(zip(ACTION_NAMES, self.present_action().tolist(), strict=True))
        for name, cam in self.cameras.items():
            obs[name] = self.scene.render(cam)
        return obs

    @check_if_not_connected
    def send_action(self, action: RobotAction) -> RobotAction:
        """Move towards ``action`` (any subset of the ``*.pos`` keys) for ``1 / fps`` s; returns the goal."""
        unknown = [key for key in action if key.endswith(".pos") and key not in ACTION_NAMES]
        if unknown:
            raise KeyError(f"so101_sim has no motors {unknown}; action keys are {list(ACTION_NAMES)}")
        goal = self._goal.copy()
        for i, key in enumerate(ACTION_NAMES):
            if key in action:
                goal[i] = float(action[key])
        if not np.all(np.isfinite(goal)):
            raise ValueError(f"so101_sim refuses a non-finite action: {action}")
        goal = np.clip(goal, self._low, self._high)
        if self.config.max_relative_target is not None:
            present = self.present_action()
            cap = self.config.max_relative_target  # keyed by motor name, like so101_follower's
            capped = ensure_safe_goal_position(
                {motor: (goal[i], present[i]) for i, motor in enumerate(MOTORS)},
                cap if isinstance(cap, dict) else float(cap),
            )
            goal = np.array([capped[motor] for motor in MOTORS])
        self._goal = goal
        q_rad, gripper_rad = action_to_joints(goal, self.units)
        self.scene.set_targets(q_rad, float(gripper_rad))
        self.scene.step(1.0 / self.config.fps)
        return dict(zip(ACTION_NAMES, goal.tolist(), strict=True))

    @check_if_not_connected
    def disconnect(self) -> None:
        self.scene.close()
        self._scene = None
        logger.info("%s disconnected", self)
