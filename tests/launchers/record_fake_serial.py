"""Run ``lerobot-record`` exactly as typed with only ``serial.Serial`` faked (an STS3215 chain).

LeRobot's ``FeetechMotorsBus``, ``scservo_sdk`` and the whole record loop run unchanged; the servos
of ``tests/fake_feetech_serial.py`` answer the packets. ``$HANDSHADOW_SERVOS`` (JSON
``{id: [range_min, range_max, start_tick]}``) sets them up; at exit their Goal_Position writes and
register tables go to ``$HANDSHADOW_SERVO_LOG`` (JSON).

    python tests/launchers/record_fake_serial.py <lerobot-record flags>
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fake_feetech_serial import ServoChain


def main() -> None:
    spec = json.loads(os.environ["HANDSHADOW_SERVOS"])
    chain = ServoChain({int(k): (int(v[0]), int(v[1]), int(v[2])) for k, v in spec.items()})
    try:
        with chain.as_serial_port():
            from lerobot.scripts.lerobot_record import main as record_main

            sys.argv = ["lerobot-record", *sys.argv[1:]]
            record_main()
    finally:
        log = {"goals": chain.goal_writes(), "registers": {i: list(m) for i, m in chain.memory.items()}}
        Path(os.environ["HANDSHADOW_SERVO_LOG"]).write_text(json.dumps(log))


if __name__ == "__main__":
    main()
