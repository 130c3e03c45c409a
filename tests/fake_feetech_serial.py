"""An in-memory STS3215 servo chain behind a fake ``serial.Serial``: the lowest layer under LeRobot.

Everything above the serial port is real: ``scservo_sdk``'s ``PortHandler`` / ``PacketHandler`` /
``GroupSyncRead`` / ``GroupSyncWrite`` build and parse the bytes, LeRobot's ``FeetechMotorsBus``
(0.6.1) checks models and firmware, reads the calibration registers, normalises and writes. The
servos answer Feetech protocol 0 packets (``FF FF id len instr params… checksum``): PING, READ,
WRITE, SYNC_READ and SYNC_WRITE on a 256-byte register table each; an ideal servo, its
``Present_Position`` becomes each ``Goal_Position`` written. Every write is logged.

    servos = ServoChain({1: (range_min, range_max, start_tick), ...})
    with servos.as_serial_port():
        robot.connect()
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from unittest.mock import patch

MODEL_STS3215 = 777
FIRMWARE = (3, 10)
ADDR = {
    "Firmware_Major_Version": 0,
    "Firmware_Minor_Version": 1,
    "Model_Number": 3,
    "ID": 5,
    "Min_Position_Limit": 9,
    "Max_Position_Limit": 11,
    "Homing_Offset": 31,
    "Torque_Enable": 40,
    "Goal_Position": 42,
    "Present_Position": 56,
}
PING, READ, WRITE, SYNC_READ, SYNC_WRITE = 0x01, 0x02, 0x03, 0x82, 0x83
BROADCAST = 0xFE


def _checksum(body: bytes | list[int]) -> int:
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
            mem = bytearray(256)
            mem[ADDR["Firmware_Major_Version"]], mem[ADDR["Firmware_Minor_Version"]] = FIRMWARE
            self._put(mem, "Model_Number", MODEL_STS3215)
            mem[ADDR["ID"]] = servo_id
            self._put(mem, "Min_Position_Limit", range_min)
            self._put(mem, "Max_Position_Limit", range_max)
            self._put(mem, "Present_Position", start)
            self._put(mem, "Goal_Position", start)
            self.memory[servo_id] = mem

    @staticmethod
    def _put(mem: bytearray, name: str, value: int) -> None:
        mem[ADDR[name] : ADDR[name] + 2] = int(value).to_bytes(2, "little")

    def word(self, servo_id: int, name: str) -> int:
        """A 2-byte register (little endian, as the STS3215 stores it)."""
        return int.from_bytes(self.memory[servo_id][ADDR[name] : ADDR[name] + 2], "little")

    def byte(self, servo_id: int, address: int) -> int:
        return self.memory[servo_id][address]

    def goal_writes(self) -> list[dict[int, int]]:
        """Goal_Position ticks per SYNC_WRITE / WRITE, in order."""
        out: list[dict[int, int]] = []
        for servo_id, address, data in self.writes:
            if address == ADDR["Goal_Position"] and len(data) >= 2:
                if not out or servo_id in out[-1]:
                    out.append({})
                out[-1][servo_id] = int.from_bytes(data[:2], "little")
        return out

    def _write(self, servo_id: int, address: int, data: bytes) -> None:
        mem = self.memory[servo_id]
        mem[address : address + len(data)] = data
        self.writes.append((servo_id, address, bytes(data)))
        goal = ADDR["Goal_Position"]
        if address <= goal < address + len(data) - 1:  # ideal servo: it is where it was sent
            mem[ADDR["Present_Position"] : ADDR["Present_Position"] + 2] = mem[goal : goal + 2]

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

    @contextlib.contextmanager
    def as_serial_port(self) -> Iterator[None]:
        """While active, every ``serial.Serial(...)`` opened by ``scservo_sdk`` talks to these servos."""
        chain = self

        class FakeSerial:
            def __init__(self, port: str, baudrate: int, **_: object) -> None:
                self.port, self.baudrate, self.is_open = port, baudrate, True
                self._rx = bytearray()

            @property
            def in_waiting(self) -> int:
                return len(self._rx)

            def reset_input_buffer(self) -> None:
                self._rx.clear()

            def flush(self) -> None:
                """Nothing buffered on the way out."""

            def close(self) -> None:
                self.is_open = False

            def write(self, data: bytes | list[int]) -> int:
                data = bytes(data)
                self._rx += chain.handle(data)
                return len(data)

            def read(self, size: int = 1) -> bytes:
                out = bytes(self._rx[:size])
                del self._rx[:size]
                return out

        with patch("scservo_sdk.port_handler.serial.Serial", FakeSerial):
            yield
