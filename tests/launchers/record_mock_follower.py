"""Run ``lerobot-record`` exactly as typed, with the ``so101_follower``'s servo bus replaced by a fake.

As LeRobot's own tests do, the bus class ``SOFollower`` builds is patched where ``so_follower`` looks
it up (:func:`bus_class_name`: ``SerialMotorsBus`` since LeRobot 0.7, ``FeetechMotorsBus`` in 0.6) with an
in-memory bus and ``SOFollower.configure`` with a no-op; everything else (plugin discovery,
argument parsing, the record loop, the dataset writer) is the real LeRobot. The fake bus is an
ideal servo: its present position becomes each goal written. Every ``sync_write`` / ``write`` is
appended as one JSON line to ``$HANDSHADOW_BUS_LOG``; the present position at connect is
``$HANDSHADOW_BUS_START`` (JSON list of the 6 motor values in action units).

    python tests/launchers/record_mock_follower.py [--servo-profile | --replay] <lerobot-record flags>

``--servo-profile`` runs ``python -m lerobot_handshadow.robot.servo_profile record`` instead, and
``--replay`` runs ``lerobot-replay`` (its flags then).
``--robot.cameras="{front: {type: handshadow_fake, width: 640, height: 480, fps: 15}}"`` gives the
follower a camera that is not there (:class:`FakeCamera`, a moving test image).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any
from unittest.mock import patch

import numpy as np
from lerobot.cameras import Camera, CameraConfig

SO_FOLLOWER_MODULE = "lerobot.robots.so_follower.so_follower"


def bus_class_name() -> str:
    """The servo bus class ``SOFollower`` builds in the installed LeRobot: the generic
    ``SerialMotorsBus`` (LeRobot >= 0.7) or ``FeetechMotorsBus`` (0.6)."""
    import importlib

    module = importlib.import_module(SO_FOLLOWER_MODULE)
    return "SerialMotorsBus" if hasattr(module, "SerialMotorsBus") else "FeetechMotorsBus"


class FakeFeetechBus:
    """The subset of the servo bus that ``SOFollower`` uses, logging every write."""

    def __init__(self, port: str, motors: dict, calibration: dict | None = None, **_: object) -> None:
        self.port, self.motors, self.calibration = port, motors, calibration
        self.is_connected = False
        self.is_calibrated = True
        start = json.loads(os.environ["HANDSHADOW_BUS_START"])
        self.present = dict(zip(motors, map(float, start), strict=True))
        self._log = open(os.environ["HANDSHADOW_BUS_LOG"], "a")  # noqa: SIM115 (closed at disconnect)

    def _record(self, **entry: object) -> None:
        self._log.write(json.dumps(entry) + "\n")
        self._log.flush()

    def connect(self, handshake: bool = True) -> None:
        self.is_connected = True

    def disconnect(self, disable_torque: bool = True) -> None:
        self.is_connected = False
        self._log.close()

    def sync_read(self, data_name: str, motors: object = None, **_: object) -> dict[str, float]:
        if data_name != "Present_Position":
            raise NotImplementedError(data_name)
        return dict(self.present)

    def sync_write(self, data_name: str, values: dict[str, float], **_: object) -> None:
        self._record(op="sync_write", data=data_name, values={k: float(v) for k, v in values.items()})
        if data_name == "Goal_Position":
            self.present.update(values)

    def write(self, data_name: str, motor: str, value: float, **_: object) -> None:
        self._record(op="write", data=data_name, motor=motor, value=value)

    @contextlib.contextmanager
    def torque_disabled(self, motors: object = None) -> Iterator[None]:
        self._record(op="torque", enabled=False)
        yield
        self._record(op="torque", enabled=True)


@CameraConfig.register_subclass("handshadow_fake")
@dataclass
class FakeCameraConfig(CameraConfig):
    """A camera that is not there (LeRobot finds :class:`FakeCamera` beside this config)."""


class FakeCamera(Camera):
    """``width`` × ``height`` RGB frames: a gradient that shifts by one pixel per frame read."""

    def __init__(self, config: FakeCameraConfig) -> None:
        super().__init__(config)
        self._connected = False
        self._frames = 0

    @property
    def is_connected(self) -> bool:
        return self._connected

    @staticmethod
    def find_cameras() -> list[dict[str, Any]]:
        return []

    def connect(self, warmup: bool = True) -> None:
        self._connected = True

    def read(self) -> np.ndarray:
        self._frames += 1
        u = (np.arange(self.width) + self._frames) % 256
        image = np.empty((self.height, self.width, 3), np.uint8)
        image[..., 0], image[..., 1], image[..., 2] = u[None, :], np.arange(self.height)[:, None] % 256, 128
        return image

    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        return self.read()

    def read_latest(self, max_age_ms: int = 500) -> np.ndarray:
        return self.read()

    def disconnect(self) -> None:
        self._connected = False


def main() -> None:
    from lerobot.robots.so_follower.so_follower import SOFollower

    args = sys.argv[1:]
    use_profile, replay = "--servo-profile" in args, "--replay" in args
    args = [a for a in args if a not in ("--servo-profile", "--replay")]
    with (
        patch(f"{SO_FOLLOWER_MODULE}.{bus_class_name()}", FakeFeetechBus),
        patch.object(SOFollower, "configure", lambda self: None),
    ):
        if use_profile:
            from lerobot_handshadow.robot.servo_profile import main as servo_profile_main

            servo_profile_main(["record", *args])
        elif replay:
            from lerobot.scripts.lerobot_replay import main as replay_main

            sys.argv = ["lerobot-replay", *args]
            replay_main()
        else:
            from lerobot.scripts.lerobot_record import main as record_main

            sys.argv = ["lerobot-record", *args]
            record_main()


if __name__ == "__main__":
    main()
