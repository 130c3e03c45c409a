"""Configuration of the ``so101_sim`` LeRobot robot (``--robot.type=so101_sim``). No PyBullet import here.

Timing contract: every ``send_action`` advances simulated time by exactly ``1 / fps`` seconds
(``round(physics_hz / fps)`` physics steps, 8 at 30 fps and 240 Hz), so with
``--robot.fps`` equal to ``--dataset.fps`` one recorded frame is one frame of simulated time,
whatever the wall-clock speed of the machine.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

from lerobot_handshadow.robot.sim_config import SimCameraConfig, SimPhysicsConfig
from lerobot_handshadow.robot.so101 import MOTORS


def _default_cameras() -> dict[str, SimCameraConfig]:
    return {"front": SimCameraConfig()}


@RobotConfig.register_subclass("so101_sim")
@dataclass
class SO101SimConfig(RobotConfig):
    """A simulated SO-101 follower with the same action/observation keys and units as ``so101_follower``."""

    fps: int = 30
    """Control rate (Hz) = ``--dataset.fps``: each ``send_action`` simulates ``1 / fps`` s."""
    urdf_path: str | None = None
    """SO-101 URDF (e.g. the official ``so101_new_calib.urdf`` with meshes); ``None`` = built-in model."""
    use_degrees: bool = True
    """Like ``so101_follower``: arm in degrees (0 = mid-range); ``False`` = ``[-100, 100]`` over the joint
    range. The gripper is always 0–100 (100 = open)."""
    max_relative_target: float | dict[str, float] | None = None
    """Like ``so101_follower``: cap of ``|goal − present|`` per ``send_action`` (action units), one value or
    one per motor name."""
    initial_action: list[float] = field(default_factory=lambda: [0.0] * len(MOTORS))
    """Joint positions at connect, in action units, order ``shoulder_pan … gripper``."""
    cameras: dict[str, SimCameraConfig] = field(default_factory=_default_cameras)
    """Rendered cameras → ``observation.images.<name>`` (H, W, 3); ``{}`` for none."""
    physics: SimPhysicsConfig = field(default_factory=SimPhysicsConfig)

    def __post_init__(self) -> None:
        # RobotConfig.__post_init__ checks real cameras' width/height/fps; rendered cameras have no fps.
        if self.fps <= 0:
            raise ValueError(f"--robot.fps must be > 0 (set it to --dataset.fps), got {self.fps}")
        if len(self.initial_action) != len(MOTORS):
            raise ValueError(
                f"--robot.initial_action needs {len(MOTORS)} values ({', '.join(MOTORS)}), "
                f"got {self.initial_action}"
            )
        bad = [name for name, cam in self.cameras.items() if cam.width <= 0 or cam.height <= 0]
        if bad:
            raise ValueError(f"--robot.cameras {bad}: width and height must be positive pixels")
