"""An STS3215 servo chain behind a real pseudo-terminal: the lowest transport layer under LeRobot.

The servos answer Feetech protocol 0 packets (``FF FF id len instr params… checksum``): PING, READ,
WRITE, SYNC_READ and SYNC_WRITE on a 256-byte register table each; an ideal servo, its
``Present_Position`` becomes each ``Goal_Position`` written. Every write is logged. A thread serves
them on the master side of ``os.openpty()``; the slave's path is the robot's port, so whatever
opens it is the real thing: pyserial under LeRobot 0.6's ``FeetechMotorsBus`` / ``scservo_sdk``,
or rustypot's Rust ``serialport`` under LeRobot 0.7's ``SerialMotorsBus``. Nothing is patched.

    servos = ServoChain({1: (range_min, range_max, start_tick), ...})
    with servos.on_pty() as port:
        SOFollower(SOFollowerRobotConfig(port=port, ...)).connect()
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import tty
from collections.abc import Iterator

MODEL_STS3215 = 777
FIRMWARE = (3, 10)
REGISTERS = {  # name: (address, size), the STS3215 control table (rustypot's Sts3215PyController.registers())
    "Firmware_Major_Version": (0, 1),
    "Firmware_Minor_Version": (1, 1),
    "Model_Number": (3, 2),
    "ID": (5, 1),
    "Return_Delay_Time": (7, 1),
    "Min_Position_Limit": (9, 2),
    "Max_Position_Limit": (11, 2),
    "Max_Torque_Limit": (16, 2),
    "P_Coefficient": (21, 1),
    "D_Coefficient": (22, 1),
    "I_Coefficient": (23, 1),
    "Protection_Current": (28, 2),
    "Homing_Offset": (31, 2),
    "Operating_Mode": (33, 1),
    "Overload_Torque": (36, 1),
    "Torque_Enable": (40, 1),
    "Acceleration": (41, 1),
    "Goal_Position": (42, 2),
    "Lock": (55, 1),
    "Present_Position": (56, 2),
    "Maximum_Acceleration": (85, 1),
}
FACTORY = {"Return_Delay_Time": 250, "P_Coefficient": 32, "D_Coefficient": 32, "Max_Torque_Limit": 1000}
"""Registers a new STS3215 holds that LeRobot's ``configure()`` changes (the others start at 0)."""
PING, READ, WRITE, SYNC_READ, SYNC_WRITE = 0x01, 0x02, 0x03, 0x82, 0x83
BROADCAST = 0xFE


def _checksum(body: bytes) -> int:
    return (~sum(body)) & 0xFF


def _status(servo_id: int, params: bytes = b"") -> bytes:
    body = bytes([servo_id, len(params) + 2, 0]) + params
    return b"\xff\xff" + body + bytes([_checksum(body)])


class ServoChain:
    """Servos by id: register tables, and the log of ``(id, address, bytes)`` writes."""

    def __init__(self, servos: dict[int, tuple[int, int, int]]) -> None:
        self.memory: dict[int, bytearray] = {}
        self.writes: list[tuple[int, int, bytes]] = []
        for servo_id, (range_min, range_max, start) in servos.items():
            self.memory[servo_id] = bytearray(256)
            values = {
                **FACTORY,
                "Firmware_Major_Version": FIRMWARE[0],
                "Firmware_Minor_Version": FIRMWARE[1],
                "Model_Number": MODEL_STS3215,
                "ID": servo_id,
                "Min_Position_Limit": range_min,
                "Max_Position_Limit": range_max,
                "Present_Position": start,
                "Goal_Position": start,
            }
            for name, value in values.items():
                address, size = REGISTERS[name]
                self.memory[servo_id][address : address + size] = int(value).to_bytes(size, "little")

    def value(self, servo_id: int, name: str) -> int:
        """A register's value (little endian, as the STS3215 stores it)."""
        address, size = REGISTERS[name]
        return int.from_bytes(self.memory[servo_id][address : address + size], "little")

    def last_write(self, servo_id: int, name: str) -> int | None:
        """The value last written to register ``name`` of ``servo_id``; ``None`` if it never was."""
        address, size = REGISTERS[name]
        for written_id, start, data in reversed(self.writes):
            if written_id == servo_id and start <= address and address + size <= start + len(data):
                return int.from_bytes(data[address - start : address - start + size], "little")
        return None

    def goal_writes(self) -> list[dict[int, int]]:
        """Goal_Position ticks per SYNC_WRITE / WRITE, in order."""
        out: list[dict[int, int]] = []
        goal = REGISTERS["Goal_Position"][0]
        for servo_id, address, data in self.writes:
            if address == goal and len(data) >= 2:
                if not out or servo_id in out[-1]:
                    out.append({})
                out[-1][servo_id] = int.from_bytes(data[:2], "little")
        return out

    def _write(self, servo_id: int, address: int, data: bytes) -> None:
        mem = self.memory[servo_id]
        mem[address : address + len(data)] = data
        self.writes.append((servo_id, address, bytes(data)))
        goal, present = REGISTERS["Goal_Position"][0], REGISTERS["Present_Position"][0]
        if address <= goal < address + len(data) - 1:  # ideal servo: it is where it was sent
            mem[present : present + 2] = mem[goal : goal + 2]

    def handle(self, packet: bytes) -> bytes:
        """One instruction packet → the status bytes the servos send back."""
        if packet[:2] != b"\xff\xff" or _checksum(packet[2:-1]) != packet[-1]:
            raise ValueError(f"malformed Feetech packet {packet.hex()}")
        servo_id, instruction, params = packet[2], packet[4], packet[5:-1]
        if instruction == SYNC_WRITE:
            address, length = params[0], params[1]
            for k in range(2, len(params), length + 1):
                self._write(params[k], address, params[k + 1 : k + 1 + length])
            return b""
        if instruction == SYNC_READ:
            address, length = params[0], params[1]
            return b"".join(
                _status(i, bytes(self.memory[i][address : address + length]))
                for i in params[2:]
                if i in self.memory
            )
        if servo_id == BROADCAST:
            return b"".join(_status(i) for i in sorted(self.memory)) if instruction == PING else b""
        if servo_id not in self.memory:
            return b""  # no servo answers: the caller times out
        if instruction == PING:
            return _status(servo_id)
        if instruction == READ:
            address, length = params[0], params[1]
            return _status(servo_id, bytes(self.memory[servo_id][address : address + length]))
        if instruction == WRITE:
            self._write(servo_id, params[0], bytes(params[1:]))
            return _status(servo_id)
        raise NotImplementedError(f"Feetech instruction 0x{instruction:02x}")

    def _serve(self, master: int, stop: threading.Event, errors: list[Exception]) -> None:
        """Answer every complete packet arriving on ``master`` until ``stop`` is set."""
        pending = bytearray()
        while not stop.is_set():
            if not select.select([master], [], [], 0.02)[0]:
                continue
            pending += os.read(master, 4096)
            while (start := pending.find(b"\xff\xff")) >= 0 and len(pending) >= start + 4:
                end = start + 4 + pending[start + 3]  # the length byte counts instruction, params, checksum
                if len(pending) < end:
                    break
                packet = bytes(pending[start:end])
                del pending[:end]
                try:
                    if reply := self.handle(packet):
                        os.write(master, reply)
                except (ValueError, NotImplementedError) as e:
                    errors.append(e)

    @contextlib.contextmanager
    def on_pty(self) -> Iterator[str]:
        """Serve these servos on a new pseudo-terminal; yields its path (e.g. ``/dev/pts/3``).

        The slave stays open here too, so the master never sees a hangup between the bus's
        connections. A packet the servos cannot parse fails the block at exit.
        """
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo or line discipline before the bus sets its own modes
        stop, errors = threading.Event(), []
        server = threading.Thread(target=self._serve, args=(master, stop, errors), daemon=True)
        server.start()
        try:
            yield os.ttyname(slave)
        finally:
            stop.set()
            server.join()
            os.close(master)
            os.close(slave)
        if errors:
            raise AssertionError(f"the fake servos got packets they cannot answer: {errors}")
