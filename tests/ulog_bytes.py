"""Small ULog files written byte by byte, for tests.

The few message types a gyro log needs, laid out as pyulog parses them: the
16-byte file header (magic, version, start time in µs), then messages of
``uint16 size, uint8 type, payload``: ``B`` flag bits, ``F`` formats
(``name:type field;…``), ``I`` info (``uint8 key length, "type key", value``),
``A`` subscriptions (``uint8 multi_id, uint16 msg_id, name``), ``D`` data
(``uint16 msg_id`` and the fields packed little-endian without padding) and
``O`` dropouts (``uint16 duration in ms``).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from pathlib import Path

MAGIC = b"ULog\x01\x12\x35"
_CODES = {
    "uint64_t": "Q", "int64_t": "q", "uint32_t": "I", "uint16_t": "H", "int32_t": "i",
    "float": "f", "double": "d", "uint8_t": "B",
}  # fmt: skip


def message(kind: str, payload: bytes) -> bytes:
    """One ULog message: size, type letter, payload."""
    return struct.pack("<HB", len(payload), ord(kind)) + payload


class ULogBuilder:
    """A ULog file assembled message by message (definitions first, then data)."""

    def __init__(self, start_us: int = 0) -> None:
        self.head = MAGIC + b"\x01" + struct.pack("<Q", start_us)
        self.definitions = bytearray(message("B", bytes(16) + bytes(24)))
        self.data = bytearray()
        self.layouts: dict[int, str] = {}

    def format(self, name: str, fields: Sequence[tuple[str, str]]) -> None:
        """A format message: ``fields`` as ``(type, name)``, ``type`` like ``float`` or ``float[3]``."""
        text = name + ":" + "".join(f"{t} {n};" for t, n in fields)
        self.definitions += message("F", text.encode())

    def info(self, key: str, value: str) -> None:
        """A string info message (``ver_hw``, ``sys_name``, …)."""
        raw = value.encode()
        type_key = f"char[{len(raw)}] {key}".encode()
        self.definitions += message("I", bytes([len(type_key)]) + type_key + raw)

    def info_uint32(self, key: str, value: int) -> None:
        """A ``uint32_t`` info message (``ver_sw_release``)."""
        type_key = f"uint32_t {key}".encode()
        self.definitions += message("I", bytes([len(type_key)]) + type_key + struct.pack("<I", value))

    def subscribe(self, name: str, multi_id: int, msg_id: int, fields: Sequence[tuple[str, str]]) -> None:
        """An ``A`` message for topic ``name`` (whose format was given) under ``msg_id``."""
        code = "<"
        for t, _ in fields:
            base, _, size = t.partition("[")
            code += (size.rstrip("]") if size else "") + _CODES[base]
        self.layouts[msg_id] = code
        self.data += message("A", struct.pack("<BH", multi_id, msg_id) + name.encode())

    def sample(self, msg_id: int, *values: float) -> None:
        """A ``D`` message of ``msg_id`` with its fields' values in format order (arrays flattened)."""
        self.data += message("D", struct.pack("<H", msg_id) + struct.pack(self.layouts[msg_id], *values))

    def raw(self, kind: str, payload: bytes) -> None:
        """Any message, as given (for damaged files)."""
        self.data += message(kind, payload)

    def dropout(self, duration_ms: int) -> None:
        """An ``O`` message: the logger lost ``duration_ms`` of data here."""
        self.data += message("O", struct.pack("<H", duration_ms))

    def bytes(self) -> bytes:
        """The whole file."""
        return self.head + bytes(self.definitions) + bytes(self.data)

    def write(self, path: Path) -> Path:
        """Write the file to ``path`` and return it."""
        path.write_bytes(self.bytes())
        return path


SENSOR_GYRO = [
    ("uint64_t", "timestamp"),
    ("uint64_t", "timestamp_sample"),
    ("float", "x"),
    ("float", "y"),
    ("float", "z"),
]
SENSOR_COMBINED = [("uint64_t", "timestamp"), ("float[3]", "gyro_rad"), ("float", "gyro_integral_dt")]
VEHICLE_ATTITUDE = [("uint64_t", "timestamp"), ("float[4]", "q")]
VEHICLE_IMU = [
    ("uint64_t", "timestamp"),
    ("uint64_t", "timestamp_sample"),
    ("float[3]", "delta_angle"),
    ("float[3]", "delta_velocity"),
    ("uint16_t", "delta_angle_dt"),
    ("uint16_t", "delta_velocity_dt"),
]


def sensor_gyro_log(
    n: int, *, dropouts: Mapping[int, int] | None = None, short_after: Sequence[int] = ()
) -> ULogBuilder:
    """``n`` sensor_gyro samples at 250 Hz (``timestamp`` 1000 + 4000·i µs, sampled 100 µs earlier), ω = (0, 0, 0.1).

    After sample i: a dropout of ``dropouts[i]`` ms, and where i is in
    ``short_after`` a data message too short for its format.
    """
    b = ULogBuilder()
    b.format("sensor_gyro", SENSOR_GYRO)
    b.subscribe("sensor_gyro", 0, 0, SENSOR_GYRO)
    for i in range(n):
        b.sample(0, 1000 + 4000 * i, 900 + 4000 * i, 0.0, 0.0, 0.1)
        if dropouts and i in dropouts:
            b.dropout(dropouts[i])
        if i in short_after:
            b.raw("D", b"\x00\x00" + b"\xff" * 7)
    return b
