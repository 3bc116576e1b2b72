"""Protocol drivers behind one interface: they turn bridge intents into bytes and replies into events.

A driver does no I/O and keeps no clock: the bridge writes what `targets()`, `off()`, `ping()`
... return and feeds whatever it reads to `feed()`. Every request that the board answers carries
a `token`; the reply with the same token gives the round-trip time.

Example (a Maestro gets Set Target per channel unless the leg file names a Mini Maestro):
    >>> limits = ChannelLimits.uniform(controller=(0, 1, 2, 3))
    >>> make_driver("maestro", limits, rate_hz=50.0).targets((6000, 6000, 6000, 6000)).data.hex(" ")
    '84 00 70 2e 84 01 70 2e 84 02 70 2e 84 03 70 2e a1'
    >>> mini = dataclasses.replace(limits, maestro_model="mini12")
    >>> make_driver("maestro", mini, rate_hz=50.0).targets((6000, 6000, 6000, 6000)).data.hex(" ")
    '9f 04 00 70 2e 70 2e 70 2e 70 2e a1'
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import ClassVar

from app.hardware import maestro, native, ssc32

__all__ = [
    "PROTOCOLS",
    "ChannelLimits",
    "Driver",
    "MaestroDriver",
    "NativeDriver",
    "Outgoing",
    "Reply",
    "Ssc32Driver",
    "make_driver",
]

Quad = tuple[int, int, int, int]


@dataclasses.dataclass(frozen=True)
class ChannelLimits:
    """What the drivers need of the calibration, per app channel 1..4, in quarter-µs."""

    controller: Quad
    """Controller channel number of app channels 1..4."""
    min_q: Quad
    max_q: Quad
    home_q: Quad
    slew_q: int = 0
    """Largest change per 20 ms, quarter-µs; 0 = unlimited."""
    hold_ms: int = 250
    relax_ms: int = 2000
    failsafe: native.Failsafe = native.Failsafe.OFF
    maestro_model: str | None = None
    """The leg file's `[hardware] maestro_model` (None: only commands every Maestro has)."""

    @classmethod
    def uniform(
        cls, *, controller: Quad = (0, 1, 2, 3), min_q: int = 4400, max_q: int = 7600
    ) -> ChannelLimits:
        """Equal limits on all four channels, home in the middle (for examples and tests)."""
        home = (min_q + max_q) // 2
        return cls(controller, (min_q,) * 4, (max_q,) * 4, (home,) * 4)  # type: ignore[arg-type]


@dataclasses.dataclass(frozen=True)
class Outgoing:
    """Bytes to write; `token` (if any) names the reply that answers them."""

    data: bytes
    token: int | None = None


@dataclasses.dataclass(frozen=True)
class Reply:
    """Something the board said; `token` matches the `Outgoing` it answers, if any."""

    token: int | None = None
    telemetry: native.Telemetry | None = None
    ack: native.Ack | None = None
    info: native.Info | None = None
    error_bits: int | None = None
    """Maestro's Get Errors bits."""
    moving: bool | None = None
    """SSC-32's answer to `Q`."""
    text: str | None = None
    """SSC-32's answer to `VER`."""
    positions_q: tuple[int, ...] | None = None
    """Maestro's answer to Get Position on app channels 1..4 (quarter-µs): the pulses it outputs."""
    seq: int | None = None
    """The native board's own sequence number of the frame (kept in the flight log)."""


class Driver(abc.ABC):
    """One protocol. Subclasses say what the protocol can guarantee and warn about the rest."""

    name: ClassVar[str]
    has_checksum: ClassVar[bool]
    has_watchdog: ClassVar[bool]
    has_telemetry: ClassVar[bool]
    """True when the board reports the pulses it applies and its state."""
    warnings: ClassVar[tuple[str, ...]] = ()
    pulse_range_us: ClassVar[tuple[float, float]]
    """The pulses (µs) this wire can carry; a leg file whose limits exceed it is refused."""

    def __init__(self, limits: ChannelLimits, *, rate_hz: float) -> None:
        self.check_range(limits)
        self.limits = limits
        self.rate_hz = rate_hz

    @classmethod
    def check_range(cls, limits: ChannelLimits) -> None:
        """ValueError (one line) when a channel's limits exceed what the wire can carry."""
        lo, hi = cls.pulse_range_us
        for i, (a, b) in enumerate(zip(limits.min_q, limits.max_q, strict=True), start=1):
            if a / 4 < lo or b / 4 > hi:
                raise ValueError(
                    f"{cls.name} carries pulses of {lo:g}..{hi:g} µs; the leg file's channel {i} "
                    f"allows {a / 4:g}..{b / 4:g} µs"
                )

    @abc.abstractmethod
    def probe(self) -> Outgoing:
        """The handshake query: harmless to a board of any other protocol (it moves nothing)."""

    @abc.abstractmethod
    def hello(self) -> list[Outgoing]:
        """What to send once the handshake has passed (configuration)."""

    @abc.abstractmethod
    def targets(self, pulses_q: Quad) -> Outgoing:
        """New targets, app channels 1..4 in quarter-µs (already clamped by the bridge)."""

    @abc.abstractmethod
    def off(self) -> Outgoing:
        """All outputs off: e-stop and disarm."""

    @abc.abstractmethod
    def stop_first(self) -> Outgoing:
        """Outputs off, asking for no reply the handshake could mistake for its answer.

        The first bytes a board gets when its port comes back (see `sender`).
        """

    @abc.abstractmethod
    def arm(self) -> Outgoing | None:
        """Leave ESTOP/DISARMED, where the board has such a state; None when it has not."""

    @abc.abstractmethod
    def ping(self) -> Outgoing:
        """Ask for a reply without moving anything (liveness and round-trip time)."""

    @abc.abstractmethod
    def feed(self, data: bytes) -> list[Reply]:
        """Parse bytes read from the board."""

    @property
    @abc.abstractmethod
    def decode_errors(self) -> int:
        """Replies the host could not decode (bad CRC, garbage)."""


class NativeDriver(Driver):
    """The native protocol of PROTOCOL.md: CRC-checked COBS frames, watchdog, latching e-stop."""

    name = "native"
    has_checksum = True
    has_watchdog = True
    has_telemetry = True
    pulse_range_us = (0.25, 0xFFFF / 4)  # u16 quarter-µs; 0 means off

    def __init__(self, limits: ChannelLimits, *, rate_hz: float) -> None:
        super().__init__(limits, rate_hz=rate_hz)
        bad = [c for c in limits.controller if not 0 <= c <= 3]
        if bad:
            raise ValueError(f"the native board has channels 0..3, the leg file maps to {bad}")
        self._seq = 0
        self._decoder = native.FrameDecoder()

    def _frame(self, type_: native.MsgType, body: bytes = b"") -> Outgoing:
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFF
        return Outgoing(native.encode_frame(type_, seq, body), token=seq)

    def _board_order(self, values: Quad) -> Quad:
        slots = [0, 0, 0, 0]
        for app_index, board_slot in enumerate(self.limits.controller):
            slots[board_slot] = values[app_index]
        return (slots[0], slots[1], slots[2], slots[3])

    def app_order(self, values: Quad) -> Quad:
        """Board channels 1..4 back to app channels 1..4."""
        c = self.limits.controller
        return (values[c[0]], values[c[1]], values[c[2]], values[c[3]])

    def config(self) -> native.BoardConfig:
        """The CONFIG the bridge sends on connect."""
        lim = self.limits
        return native.BoardConfig(
            self._board_order(lim.min_q),
            self._board_order(lim.max_q),
            self._board_order(lim.home_q),
            lim.slew_q,
            lim.hold_ms,
            lim.relax_ms,
            lim.failsafe,
        )

    def probe(self) -> Outgoing:
        # A GET_INFO whose bytes are all below 0x80 (a Maestro reads none as a command) and hold
        # no CR or `#` (an SSC-32 reads no line): the sequence number is chosen for that.
        while True:
            out = self._frame(native.MsgType.GET_INFO)
            if max(out.data) < 0x80 and not set(out.data) & set(b"\r#"):
                return out

    def hello(self) -> list[Outgoing]:
        return [self._frame(native.MsgType.CONFIG, self.config().encode()), self.ping()]

    def targets(self, pulses_q: Quad) -> Outgoing:
        return self._frame(native.MsgType.SET_TARGETS, native.targets_body(self._board_order(pulses_q)))

    def off(self) -> Outgoing:
        return self._frame(native.MsgType.ESTOP)

    def stop_first(self) -> Outgoing:
        return self.off()  # answered by an ACK, which no handshake takes for INFO or TELEM

    def arm(self) -> Outgoing:
        return self._frame(native.MsgType.ARM, native.ARM_MAGIC.to_bytes(2, "little"))

    def ping(self) -> Outgoing:
        return self._frame(native.MsgType.PING)

    def feed(self, data: bytes) -> list[Reply]:
        out: list[Reply] = []
        for frame in self._decoder.feed(data):
            try:
                if frame.type == native.MsgType.TELEM:
                    t = native.Telemetry.decode(frame.body)
                    t = dataclasses.replace(t, applied_q=self.app_order(t.applied_q))
                    out.append(Reply(t.acked_seq, telemetry=t, seq=frame.seq))
                elif frame.type == native.MsgType.ACK:
                    a = native.Ack.decode(frame.body)
                    out.append(Reply(a.acked_seq, ack=a, seq=frame.seq))
                elif frame.type == native.MsgType.INFO:
                    out.append(Reply(None, info=native.Info.decode(frame.body), seq=frame.seq))
                else:
                    self._decoder.errors += 1
            except ValueError:
                self._decoder.errors += 1
        return out

    @property
    def decode_errors(self) -> int:
        return self._decoder.errors


class _FifoRepliesDriver(Driver):
    """Protocols whose replies carry no sequence number: the k-th reply answers the k-th query."""

    def __init__(self, limits: ChannelLimits, *, rate_hz: float) -> None:
        super().__init__(limits, rate_hz=rate_hz)
        self._queries = 0
        self._replies = 0
        self._errors = 0
        self._kinds: dict[int, str] = {}
        """What an unanswered query other than the usual one asked (`positions`), by token."""

    def _query(self, data: bytes, kind: str = "") -> Outgoing:
        token = self._queries & 0xFFFF
        self._queries += 1
        if kind:
            self._kinds[token] = kind
        else:
            self._kinds.pop(token, None)  # (a copy that measured a frame may have used the token)
        return Outgoing(data, token=token)

    def _next_kind(self) -> str:
        return self._kinds.get(self._replies & 0xFFFF, "")

    def _next_token(self) -> int | None:
        if self._replies >= self._queries:
            self._errors += 1  # an answer nobody asked for: noise
            return None
        token = self._replies & 0xFFFF
        self._replies += 1
        self._kinds.pop(token, None)
        return token

    def forget_replies(self) -> int:
        """Give up on every unanswered query (their replies were lost); returns how many."""
        lost = self._queries - self._replies
        self._replies = self._queries
        self._errors += lost
        self._kinds.clear()
        return lost

    @property
    def decode_errors(self) -> int:
        return self._errors


class MaestroDriver(_FifoRepliesDriver):
    """Pololu Maestro, compact protocol. Each frame ends with Get Errors, whose reply times the link."""

    name = "maestro"
    has_checksum = False
    has_watchdog = False
    has_telemetry = False
    pulse_range_us = (0.25, 0x3FFF / 4)  # 14-bit quarter-µs; 0 means off
    warnings = (
        "maestro: no checksum and no watchdog on this link; the pulse limits and the serial "
        "timeout live in the Maestro's own settings (Maestro Control Center) and the app cannot "
        "set them",
    )

    def __init__(self, limits: ChannelLimits, *, rate_hz: float) -> None:
        super().__init__(limits, rate_hz=rate_hz)
        model = limits.maestro_model
        top = maestro.MAX_CHANNEL if model is None else maestro.MODEL_CHANNELS[model] - 1
        for c in limits.controller:
            if not 0 <= c <= top:
                where = f"the {model} has channels 0..{top}" if model else f"Maestro channels are 0..{top}"
                raise ValueError(f"{where}, the leg file maps to {c}")
        self._buf = bytearray()
        c = limits.controller
        consecutive = list(c) == list(range(c[0], c[0] + 4))
        # Set Multiple Targets exists only on the Mini Maestros; the Micro Maestro ignores it.
        multi = model in maestro.MULTIPLE_TARGETS_MODELS
        self._first = c[0] if consecutive and multi else None

    def _set(self, pulses_q: Quad) -> bytes:
        if self._first is not None:
            return maestro.set_multiple_targets(self._first, pulses_q)
        return b"".join(
            maestro.set_target(ch, q) for ch, q in zip(self.limits.controller, pulses_q, strict=True)
        )

    def hello(self) -> list[Outgoing]:
        # Maestro speed is in (0.25 µs)/(10 ms): half of our per-20-ms slew.
        slew = self.limits.slew_q
        speed = 0 if slew <= 0 else max(1, slew // 2)
        speeds = b"".join(maestro.set_speed(ch, min(speed, 0x3FFF)) for ch in self.limits.controller)
        return [self._query(speeds + maestro.get_errors())]

    def probe(self) -> Outgoing:
        return self.ping()

    def targets(self, pulses_q: Quad) -> Outgoing:
        return self._query(self._set(pulses_q) + maestro.get_errors())

    def off(self) -> Outgoing:
        return self._query(self._set((0, 0, 0, 0)) + maestro.get_errors())

    def stop_first(self) -> Outgoing:
        return Outgoing(self._set((0, 0, 0, 0)))  # no Get Errors: its reply would pass for the probe's

    def arm(self) -> None:
        return None

    def ping(self) -> Outgoing:
        return self._query(maestro.get_errors())

    def positions(self) -> Outgoing:
        """Get Position on the leg's four channels: the pulses the Maestro outputs now (8 bytes back)."""
        return self._query(b"".join(maestro.get_position(ch) for ch in self.limits.controller), "positions")

    def feed(self, data: bytes) -> list[Reply]:
        self._buf += data
        out = []
        while len(self._buf) >= 2:
            if self._next_kind() == "positions":
                if len(self._buf) < 8:
                    break
                values = [self._buf[i] | (self._buf[i + 1] << 8) for i in range(0, 8, 2)]
                del self._buf[:8]
                out.append(Reply(self._next_token(), positions_q=tuple(values)))
                continue
            bits = self._buf[0] | (self._buf[1] << 8)
            del self._buf[:2]
            token = self._next_token()
            if bits >> len(maestro.ERROR_BITS):
                # No Maestro sets these bits: line noise, not an answer. The query stays
                # unconfirmed (its token is used up), so a garbled link fills the flow window
                # and stops, instead of passing for a board that follows.
                self._errors += 1
                token = None
            out.append(Reply(token, error_bits=bits))
        return out


class Ssc32Driver(_FifoRepliesDriver):
    """Lynxmotion SSC-32 ASCII. Each frame ends with `Q`, whose one-byte reply times the link."""

    name = "ssc32"
    has_checksum = False
    has_watchdog = False
    has_telemetry = False
    pulse_range_us = (500.0, 2500.0)
    warnings = (
        "ssc32: no checksum and no watchdog on the board: a corrupted byte can move a servo and a "
        "lost link leaves the servos at their last pulse",
    )

    def __init__(self, limits: ChannelLimits, *, rate_hz: float) -> None:
        super().__init__(limits, rate_hz=rate_hz)
        for c in limits.controller:
            ssc32._channel(c)
        self._time_ms = max(1, round(1000.0 / rate_hz))
        self._version: int | None = None
        """Token of the `VER` query whose text reply is being read, if any."""
        self._text = bytearray()

    def _us(self, i: int, q: int) -> int:
        # Whole microseconds on this wire: round, then stay inside the calibrated range.
        lo = math.ceil(self.limits.min_q[i] / 4)
        hi = math.floor(self.limits.max_q[i] / 4)
        return min(max(round(q / 4), lo), hi)

    def probe(self) -> Outgoing:
        out = self._query(ssc32.get_version())
        self._version = out.token
        self._text.clear()
        return out

    def hello(self) -> list[Outgoing]:
        return []

    def targets(self, pulses_q: Quad) -> Outgoing:
        move = {
            ch: self._us(i, q) for i, (ch, q) in enumerate(zip(self.limits.controller, pulses_q, strict=True))
        }
        return self._query(ssc32.group_move(move, time_ms=self._time_ms) + ssc32.query_movement())

    def off(self) -> Outgoing:
        return self._query(ssc32.outputs_off(self.limits.controller) + ssc32.query_movement())

    def stop_first(self) -> Outgoing:
        return Outgoing(ssc32.outputs_off(self.limits.controller))  # no Q: nothing to answer

    def arm(self) -> None:
        return None

    def ping(self) -> Outgoing:
        return self._query(ssc32.query_movement())

    def feed(self, data: bytes) -> list[Reply]:
        out = []
        for byte in data:
            if self._version is not None and self._replies & 0xFFFF == self._version:
                # The text answer to VER, up to its CR.
                if byte == 0x0D:
                    text = self._text.decode("ascii", errors="replace")
                    self._version = None
                    self._text.clear()
                    out.append(Reply(self._next_token(), text=text))
                elif len(self._text) < ssc32.MAX_LINE_BYTES:
                    self._text.append(byte)
            elif byte in b".+":
                out.append(Reply(self._next_token(), moving=byte == ord("+")))
            elif byte not in b"\n":
                self._errors += 1
        return out


PROTOCOLS: dict[str, type[Driver]] = {"native": NativeDriver, "maestro": MaestroDriver, "ssc32": Ssc32Driver}
"""Protocol name (as `--protocol` takes it) → driver class."""


def make_driver(protocol: str, limits: ChannelLimits, *, rate_hz: float) -> Driver:
    """The driver for `protocol`.

    Raises:
        ValueError: one line: an unknown protocol, or limits or channels its wire cannot carry.
    """
    try:
        cls = PROTOCOLS[protocol]
    except KeyError:
        raise ValueError(f"unknown protocol {protocol!r} (choose from {', '.join(PROTOCOLS)})") from None
    return cls(limits, rate_hz=rate_hz)
