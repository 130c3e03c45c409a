"""The paper's STS3215 servo profile, as an explicit opt-in (never applied by the teleoperator itself).

The paper drives the follower with P = 12, I = 0, D = 24 and an acceleration limit of 50/254 on the
arm and 100/254 on the gripper (LeRobot 0.6.1 writes P = 16, I = 0, D = 32 and acceleration 254).
``SOFollower.configure()`` rewrites these registers at every ``connect``, so the profile must be
written *after* it: in Python call ``apply_paper_servo_profile(robot)`` after ``robot.connect()``; on
the command line prefix LeRobot's command with this module, which applies the profile right after
the follower's own configuration (all further flags are ``lerobot-record``'s)::

    python -m lerobot_handshadow.robot.servo_profile record --robot.type=so101_follower ...

``record``, ``teleoperate`` and ``replay`` run ``lerobot-record``, ``lerobot-teleoperate`` and
``lerobot-replay``. The registers are written with torque briefly disabled, exactly as LeRobot's
own ``configure()`` does, i.e. at connect time with the arm at rest.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from dataclasses import asdict, dataclass

from lerobot.motors.motors_bus import SerialMotorsBus
from lerobot.robots.so_follower.so_follower import SOFollower

from lerobot_handshadow.robot.so101 import GRIPPER_JOINT

logger = logging.getLogger(__name__)

COMMANDS = {"record": "lerobot_record", "teleoperate": "lerobot_teleoperate", "replay": "lerobot_replay"}
"""Sub-command → LeRobot script module (``lerobot.scripts.<module>.main``)."""


@dataclass(frozen=True)
class ServoProfile:
    """Feetech STS3215 position-loop registers (raw register units)."""

    p_coefficient: int = 12
    i_coefficient: int = 0
    d_coefficient: int = 24
    arm_acceleration: int = 50
    """``Acceleration`` register of the 5 arm servos (0–254, 0 = unlimited)."""
    gripper_acceleration: int = 100
    """``Acceleration`` register of the gripper servo."""


PAPER_SERVO_PROFILE = ServoProfile()
"""Defaults above: the values of the paper (REFERENCE §1 step 8)."""


def apply_servo_profile(
    bus: SerialMotorsBus, profile: ServoProfile = PAPER_SERVO_PROFILE
) -> dict[str, dict[str, int]]:
    """Write ``profile`` to every motor of a connected bus; returns ``{motor: {register: value}}`` written."""
    written: dict[str, dict[str, int]] = {}
    with bus.torque_disabled():
        for motor in bus.motors:
            is_gripper = motor == GRIPPER_JOINT
            registers = {
                "P_Coefficient": profile.p_coefficient,
                "I_Coefficient": profile.i_coefficient,
                "D_Coefficient": profile.d_coefficient,
                "Acceleration": profile.gripper_acceleration if is_gripper else profile.arm_acceleration,
            }
            for register, value in registers.items():
                bus.write(register, motor, value)
            written[motor] = registers
    logger.warning("servo profile applied to %s: %s", list(bus.motors), asdict(profile))
    return written


def apply_paper_servo_profile(robot: SOFollower, profile: ServoProfile = PAPER_SERVO_PROFILE) -> None:
    """Opt-in: write the paper's profile to a *connected* SO-100/SO-101 follower (after ``connect``)."""
    if not robot.is_connected:
        raise ConnectionError(f"{robot} is not connected: call robot.connect() before applying the profile")
    apply_servo_profile(robot.bus, profile)


def apply_after_configure(profile: ServoProfile = PAPER_SERVO_PROFILE) -> None:
    """Make every ``SOFollower`` of this process apply ``profile`` right after its own ``configure()``."""
    configure = SOFollower.configure

    def configure_then_profile(robot: SOFollower) -> None:
        configure(robot)
        apply_servo_profile(robot.bus, profile)

    SOFollower.configure = configure_then_profile


def main(argv: list[str] | None = None) -> None:
    """``python -m lerobot_handshadow.robot.servo_profile {record,teleoperate,replay} <LeRobot flags>``."""
    parser = argparse.ArgumentParser(
        prog="python -m lerobot_handshadow.robot.servo_profile",
        description="Run a LeRobot command with the paper's servo profile (P=12 I=0 D=24, acceleration "
        "50 arm / 100 gripper) written to the SO follower right after it connects.",
    )
    parser.add_argument("command", choices=sorted(COMMANDS), help="LeRobot command to run")
    parser.add_argument(
        "lerobot_args", nargs=argparse.REMAINDER, help="its flags, exactly as for lerobot-<command>"
    )
    args = parser.parse_args(argv)
    apply_after_configure(PAPER_SERVO_PROFILE)
    script = importlib.import_module(f"lerobot.scripts.{COMMANDS[args.command]}")
    sys.argv = [f"lerobot-{args.command}", *args.lerobot_args]
    script.main()


if __name__ == "__main__":
    main()
