"""The native serial protocol (version 1): byte codec, no I/O.

A frame is `0x00`, the COBS encoding of `payload ‖ crc16`, then `0x00`; the payload is
`type:u8, seq:u16, body` little-endian and the CRC is CRC-16/CCITT-FALSE (see PROTOCOL.md).
Both ends use this module: the host driver and the simulated board.

Example:
    >>> f"{crc16(b'123456789'):#06x}"
    '0x29b1'
    >>> frame = encode_frame(MsgType.PING, 7)
    >>> FrameDecoder().feed(frame)
    [Frame(type=2, seq=7, body=b'')]
"""

from __future__ import annotations

import binascii
import dataclasses
import enum
import struct

from cobs import cobs

__all__ = [
    "ARM_MAGIC",
    "MAX_FRAME_BYTES",
    "PROTOCOL_CHANNELS",
    "PROTOCOL_VERSION",
    "SERVO_MAX_Q",
    "SERVO_MIN_Q",
    "Ack",
    "AckStatus",
    "BoardConfig",
    "BoardState",
    "Failsafe",
    "Frame",
    "FrameDecoder",
    "Info",
    "MsgType",
    "Telemetry",
    "crc16",
    "decode_targets",
    "encode_frame",
    "seq_after",
    "targets_body",
]

PROTOCOL_VERSION = 1
PROTOCOL_CHANNELS = 4
"""Channels every frame of protocol 1 carries (SET_TARGETS, CONFIG, TELEM): a board must have
exactly these (see `link.Handshake`)."""
ARM_MAGIC = 0xA55A
MAX_FRAME_BYTES = 128
"""Longest encoded frame either side accepts; longer runs are line noise and are dropped."""
SERVO_MIN_Q = 2000
SERVO_MAX_Q = 10000
"""The hobby-servo range in quarter-µs (500..2500 µs): no CONFIG may open a limit beyond it."""


class MsgType(enum.IntEnum):
    """Frame types; host → board below 0x80, board → host above."""

    SET_TARGETS = 0x01
    PING = 0x02
    CONFIG = 0x03
    ESTOP = 0x04
    GET_INFO = 0x05
    ARM = 0x06
    TELEM = 0x81
    INFO = 0x82
    ACK = 0x83


class BoardState(enum.IntEnum):
    """The board's state as TELEM reports it."""

    DISARMED = 0
    ACTIVE = 1
    HOLD = 2
    RELAXED = 3
    ESTOP = 4


class AckStatus(enum.IntEnum):
    """ACK status codes."""

    OK = 0
    BAD_LENGTH = 1
    BAD_VALUE = 2
    NOT_ARMED = 3


class Failsafe(enum.IntEnum):
    """What the board does once the watchdog has run out `relax_ms` after HOLD."""

    HOLD = 0
    OFF = 1
    HOME = 2


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no xor-out).

    >>> hex(crc16(b"123456789"))
    '0x29b1'
    """
    return binascii.crc_hqx(data, 0xFFFF)


def seq_after(a: int, b: int) -> bool:
    """True when sequence number `a` is `b` or later, modulo 65536 (half the circle ahead).

    >>> seq_after(3, 65535), seq_after(65535, 3)
    (True, False)
    """
    return ((a - b) & 0xFFFF) < 0x8000


def encode_frame(type_: int, seq: int, body: bytes = b"") -> bytes:
    """One delimited frame: `0x00 + COBS(type, seq, body, crc) + 0x00`.

    >>> encode_frame(MsgType.PING, 1).hex(" ")
    '00 03 02 01 03 cd 91 00'
    """
    payload = struct.pack("<BH", type_, seq & 0xFFFF) + body
    return b"\x00" + cobs.encode(payload + struct.pack("<H", crc16(payload))) + b"\x00"


@dataclasses.dataclass(frozen=True)
class Frame:
    """A decoded frame whose CRC checked out."""

    type: int
    seq: int
    body: bytes


class FrameDecoder:
    """Stream decoder: feed it bytes as they come, get whole frames back.

    A frame with a bad COBS code, bad CRC or too short is dropped and counted in `errors`; the
    decoder resynchronises at the next `0x00`, so line noise costs at most the frame it hit.
    """

    def __init__(self, *, max_frame_bytes: int = MAX_FRAME_BYTES) -> None:
        self._buf = bytearray()
        self._max = max_frame_bytes
        self._overflow = False
        self.errors = 0
        """Frames dropped for a bad CRC, bad COBS or a bad length."""

    def feed(self, data: bytes) -> list[Frame]:
        """Decode `data`, returning every frame it completes."""
        frames: list[Frame] = []
        start = 0
        while True:
            end = data.find(b"\x00", start)
            if end < 0:
                self._append(data[start:])
                return frames
            self._append(data[start:end])
            frame = self._finish()
            if frame is not None:
                frames.append(frame)
            start = end + 1

    def _append(self, chunk: bytes) -> None:
        if self._overflow or not chunk:
            return
        if len(self._buf) + len(chunk) > self._max:
            # Too long for any real frame: drop it now rather than buffer noise without bound.
            self._buf.clear()
            self._overflow = True
            self.errors += 1
            return
        self._buf += chunk

    def _finish(self) -> Frame | None:
        if self._overflow:
            self._overflow = False
            return None
        if not self._buf:
            return None  # the gap between two frames' delimiters
        raw = bytes(self._buf)
        self._buf.clear()
        try:
            decoded = cobs.decode(raw)
        except cobs.DecodeError:
            self.errors += 1
            return None
        if len(decoded) < 5:
            self.errors += 1
            return None
        payload, (crc,) = decoded[:-2], struct.unpack("<H", decoded[-2:])
        if crc16(payload) != crc:
            self.errors += 1
            return None
        type_, seq = struct.unpack("<BH", payload[:3])
        return Frame(type_, seq, payload[3:])


# ---------------------------------------------------------------------------------- bodies
_TARGETS = struct.Struct("<4H")
_CONFIG = struct.Struct("<12HHHHB")
_TELEM = struct.Struct("<H4HBHHH")
_ACK = struct.Struct("<HB")
_INFO = struct.Struct("<BB")


def targets_body(pulses_q: tuple[int, int, int, int]) -> bytes:
    """SET_TARGETS body: four u16 quarter-µs pulses, board channels 1..4 (0 = off)."""
    return _TARGETS.pack(*pulses_q)


def decode_targets(body: bytes) -> tuple[int, int, int, int]:
    """Inverse of `targets_body`; raises ValueError on a bad length."""
    if len(body) != _TARGETS.size:
        raise ValueError("bad length")
    a, b, c, d = _TARGETS.unpack(body)
    return (a, b, c, d)


@dataclasses.dataclass(frozen=True)
class BoardConfig:
    """CONFIG body: limits in quarter-µs per board channel 1..4, slew, watchdog, failsafe."""

    min_q: tuple[int, int, int, int] = (2000, 2000, 2000, 2000)
    max_q: tuple[int, int, int, int] = (10000, 10000, 10000, 10000)
    home_q: tuple[int, int, int, int] = (6000, 6000, 6000, 6000)
    slew_q: int = 0
    """Largest change per 20 ms PWM frame, quarter-µs; 0 = unlimited."""
    hold_ms: int = 250
    relax_ms: int = 2000
    failsafe: Failsafe = Failsafe.OFF

    def encode(self) -> bytes:
        """The CONFIG body bytes."""
        per_channel = [v for i in range(4) for v in (self.min_q[i], self.max_q[i], self.home_q[i])]
        return _CONFIG.pack(*per_channel, self.slew_q, self.hold_ms, self.relax_ms, int(self.failsafe))

    def problem(self) -> str | None:
        """Why a board refuses this CONFIG (ACK bad value), or None when it is valid.

        The board's one CONFIG rule, the same as the firmware's `config_decode`: on every channel
        500 µs ≤ min < max ≤ 2500 µs and min ≤ home ≤ max, and a known failsafe.
        """
        if self.failsafe not in tuple(Failsafe):
            return f"unknown failsafe {self.failsafe}"
        for ch, (lo, hi, home) in enumerate(zip(self.min_q, self.max_q, self.home_q, strict=True), 1):
            if not SERVO_MIN_Q <= lo < hi <= SERVO_MAX_Q:
                return (
                    f"channel {ch}: limits {lo}..{hi} q-µs, need {SERVO_MIN_Q} <= min < max <= {SERVO_MAX_Q}"
                )
            if not lo <= home <= hi:
                return f"channel {ch}: home {home} q-µs outside {lo}..{hi}"
        return None

    @classmethod
    def decode(cls, body: bytes) -> BoardConfig:
        """Parse a CONFIG body; ValueError on a bad length or on values `problem` refuses."""
        if len(body) != _CONFIG.size:
            raise ValueError("bad length")
        v = _CONFIG.unpack(body)
        mins, maxs, homes = (v[0], v[3], v[6], v[9]), (v[1], v[4], v[7], v[10]), (v[2], v[5], v[8], v[11])
        config = cls(mins, maxs, homes, *v[12:16])
        problem = config.problem()
        if problem is not None:
            raise ValueError(f"bad value: {problem}")
        return dataclasses.replace(config, failsafe=Failsafe(config.failsafe))


@dataclasses.dataclass(frozen=True)
class Telemetry:
    """TELEM body."""

    acked_seq: int
    applied_q: tuple[int, int, int, int]
    state: int
    crc_errors: int
    clamp_hits: int
    watchdog_trips: int

    def encode(self) -> bytes:
        """The TELEM body bytes (counters wrap at 65536)."""
        return _TELEM.pack(
            self.acked_seq & 0xFFFF,
            *self.applied_q,
            self.state,
            self.crc_errors & 0xFFFF,
            self.clamp_hits & 0xFFFF,
            self.watchdog_trips & 0xFFFF,
        )

    @classmethod
    def decode(cls, body: bytes) -> Telemetry:
        """Parse a TELEM body; ValueError on a bad length."""
        if len(body) != _TELEM.size:
            raise ValueError("bad length")
        v = _TELEM.unpack(body)
        return cls(v[0], (v[1], v[2], v[3], v[4]), v[5], v[6], v[7], v[8])


@dataclasses.dataclass(frozen=True)
class Ack:
    """ACK body."""

    acked_seq: int
    status: int

    def encode(self) -> bytes:
        """The ACK body bytes."""
        return _ACK.pack(self.acked_seq & 0xFFFF, self.status)

    @classmethod
    def decode(cls, body: bytes) -> Ack:
        """Parse an ACK body; ValueError on a bad length."""
        if len(body) != _ACK.size:
            raise ValueError("bad length")
        return cls(*_ACK.unpack(body))


@dataclasses.dataclass(frozen=True)
class Info:
    """INFO body."""

    protocol: int
    channels: int
    firmware: str

    def encode(self) -> bytes:
        """The INFO body bytes."""
        return _INFO.pack(self.protocol, self.channels) + self.firmware.encode()

    @classmethod
    def decode(cls, body: bytes) -> Info:
        """Parse an INFO body; ValueError on a bad length."""
        if len(body) < _INFO.size:
            raise ValueError("bad length")
        protocol, channels = _INFO.unpack(body[:2])
        return cls(protocol, channels, body[2:].decode("utf-8", errors="replace"))
