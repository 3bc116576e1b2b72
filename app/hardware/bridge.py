"""The bridge: stream the leg's servo pulses to a board at a fixed rate, safely, without blocking.

- `command()` drops the newest input angles into a latest-wins mailbox and returns at once; a
  background sender wakes at a fixed rate (50 Hz by default, up to 200 Hz), so the board sees
  the newest targets and never a backlog.
- Every pulse is clamped to the calibrated [min_pulse_us, max_pulse_us] three times (when the
  command arrives, after slew limiting, when the frame is encoded) and slew-limited; NaN or
  infinite commands are refused and the last good target is held.
- ARM starts output; E-STOP (sent at once, ahead of the next tick) latches until ARM.
- A lost link (unplugged adapter, board reset) is survived: the bridge disarms, reopens the
  port until it comes back, and waits for the user to arm again.
- Writes never wait: when the board stops reading and the OS buffer is full, a tick's frame is
  dropped and counted instead of freezing the caller or the sender.

Example:
    >>> from app.kinematics import Leg
    >>> bridge = Bridge(Leg())
    >>> bridge.status().line
    'disconnected'
    >>> bridge.close()
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import math
import os
import select
import statistics
import threading
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
import serial

from app.hardware import HardwareError
from app.hardware.drivers import PROTOCOLS, ChannelLimits, Driver, Outgoing, Reply, make_driver
from app.hardware.native import BoardState, Failsafe, Telemetry, seq_after
from app.hardware.ports import open_port
from app.kinematics import Leg

__all__ = ["MAX_RATE_HZ", "Bridge", "BridgeStatus"]

MAX_RATE_HZ = 200.0
"""Faster than this gains nothing: the servos' PWM frame is 20 ms."""
MIN_RATE_HZ = 5.0
"""Slower than this and the native board's 250 ms watchdog would trip between frames."""
NO_REPLY_WARN_S = 1.0
_RTT_SAMPLES = 16
_PENDING_TOKENS = 256
_OUTPUTS_ON = (BoardState.ACTIVE, BoardState.HOLD, BoardState.RELAXED)


@dataclasses.dataclass(frozen=True)
class BridgeStatus:
    """A snapshot of the bridge for the GUI and the CLI."""

    connected: bool
    port: str | None
    protocol: str | None
    state: str
    """DISCONNECTED, RECONNECTING, DISARMED, ESTOP, ARMING, or the board's ACTIVE/HOLD/RELAXED."""
    armed: bool
    applied_pulses_us: tuple[float, ...] | None
    """What the board reports it applies (native), else what was last sent; 0 = output off."""
    commanded_pulses_us: tuple[float, ...] | None
    """The newest command after clamping (before slew limiting)."""
    frames_sent: int
    frames_dropped: int
    crc_errors: int
    """Replies the host could not decode plus the board's own count of bad frames."""
    clamp_hits: int
    """Commands the bridge had to clamp to the calibrated limits."""
    reconnects: int
    rtt_ms: float | None
    warnings: tuple[str, ...]
    line: str
    """One human-readable line."""
    rate_hz: float = 50.0
    board_state: str | None = None
    rejected_commands: int = 0
    """Commands refused for NaN or infinite values."""
    board_clamp_hits: int = 0
    watchdog_trips: int = 0
    firmware: str | None = None
    error: str | None = None
    """The last link error, while reconnecting."""


@dataclasses.dataclass(frozen=True)
class _Calibration:
    """What the bridge enforces, derived once from a leg's calibration."""

    leg: Leg
    min_us: npt.NDArray[np.float64]
    max_us: npt.NDArray[np.float64]
    min_list: list[float]
    max_list: list[float]
    in_lo: list[float]
    """Input angles (rad) whose pulses reach the limits, low and high per channel."""
    in_hi: list[float]
    min_q: npt.NDArray[np.int64]
    """Quarter-µs limits rounded inward, so a rounded pulse can never leave [min, max]."""
    max_q: npt.NDArray[np.int64]
    home_us: npt.NDArray[np.float64]
    limits: ChannelLimits

    @classmethod
    def of(cls, leg: Leg, *, slew_q: int, hold_ms: int, relax_ms: int, failsafe: Failsafe) -> _Calibration:
        cal = leg.spec.channel.all()
        min_us = np.array([c.min_pulse_us for c in cal], dtype=float)
        max_us = np.array([c.max_pulse_us for c in cal], dtype=float)
        ends = np.stack([leg.inputs_from_pulses_us(min_us), leg.inputs_from_pulses_us(max_us)])
        min_q = np.ceil(min_us * 4.0).astype(np.int64)
        max_q = np.floor(max_us * 4.0).astype(np.int64)
        home_us = np.clip(leg.pulses_us(np.zeros(4)), min_us, max_us)
        home_q = _quad(np.clip(np.rint(home_us * 4.0).astype(np.int64), min_q, max_q))
        limits = ChannelLimits(
            controller=_quad(c.controller_channel for c in cal),
            min_q=_quad(min_q),
            max_q=_quad(max_q),
            home_q=home_q,
            slew_q=slew_q,
            hold_ms=hold_ms,
            relax_ms=relax_ms,
            failsafe=failsafe,
        )
        return cls(
            leg,
            min_us,
            max_us,
            min_us.tolist(),
            max_us.tolist(),
            ends.min(axis=0).tolist(),
            ends.max(axis=0).tolist(),
            min_q,
            max_q,
            home_us,
            limits,
        )

    def quarter(self, pulses_us: npt.NDArray[np.float64]) -> tuple[int, int, int, int]:
        """Pulses µs → quarter-µs, rounded and clamped to the limits."""
        return _quad(np.clip(np.rint(pulses_us * 4.0).astype(np.int64), self.min_q, self.max_q))


class Bridge:
    """Streams servo pulses for `leg` to a board; see the module docstring.

    Args:
        leg: the leg whose calibration maps input angles to pulses and bounds them.
        rate_hz: frames per second, 5..200.
        slew_us_per_s: largest pulse change per second on any channel (0 = unlimited);
            None takes the leg file's `[limits] slew_us_per_s`.
        hold_ms, relax_ms, failsafe: the native board's watchdog (sent in CONFIG).
        reconnect_s: pause between attempts to reopen a lost port.
    """

    def __init__(
        self,
        leg: Leg,
        *,
        rate_hz: float = 50.0,
        slew_us_per_s: float | None = None,
        hold_ms: int = 250,
        relax_ms: int = 2000,
        failsafe: Failsafe = Failsafe.OFF,
        reconnect_s: float = 0.5,
    ) -> None:
        if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:
            raise ValueError(f"rate_hz must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}], got {rate_hz}")
        if slew_us_per_s is None:
            slew_us_per_s = leg.spec.limits.slew_us_per_s
        if not slew_us_per_s >= 0:
            raise ValueError(f"slew_us_per_s must be >= 0, got {slew_us_per_s}")
        self._rate_hz = float(rate_hz)
        self._period = 1.0 / self._rate_hz
        self._slew_step_us = slew_us_per_s / self._rate_hz if slew_us_per_s > 0 else math.inf
        self._reconnect_s = reconnect_s
        self._board = dict(
            slew_q=min(0xFFFF, round(slew_us_per_s * 0.020 * 4.0)),
            hold_ms=int(hold_ms),
            relax_ms=int(relax_ms),
            failsafe=Failsafe(failsafe),
        )
        # Everything derived from the calibration, swapped as one object (see set_leg).
        self._cal = _Calibration.of(leg, **self._board)
        self._reconfigure = False

        self._lock = threading.Lock()
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        # Owned by the sender thread once it runs.
        self._ser: serial.Serial | None = None
        self._driver: Driver | None = None
        self._pending = b""
        self._out_us: npt.NDArray[np.float64] | None = None
        self._tokens: dict[int, float] = {}
        self._hello_sent = False
        self._config_token: int | None = None
        # Shared, guarded by _lock.
        self._port: str | None = None
        self._protocol: str | None = None
        self._baud = 115200
        self._target_us: tuple[float, ...] | None = None
        self._armed = False
        self._estop = False
        self._arm_pending = False
        self._off_pending = False
        self._arm_token: int | None = None
        self._connected = False
        self._link_up = False
        self._error: str | None = None
        self._sticky: list[str] = []
        self._reset_counters()

    # ------------------------------------------------------------------ public API
    @property
    def rate_hz(self) -> float:
        """Frames per second of the sender."""
        return self._rate_hz

    @property
    def limits(self) -> ChannelLimits:
        """The calibrated limits the bridge enforces, in quarter-µs."""
        return self._cal.limits

    def set_leg(self, leg: Leg) -> None:
        """Use `leg`'s calibration from now on (after `save_calibration`), staying connected.

        The board gets a fresh CONFIG (new limits and home), and the pending target is clamped
        to the new limits at once.

        Raises:
            HardwareError: the connected protocol cannot address the new channel mapping.
        """
        cal = _Calibration.of(leg, **self._board)
        with self._lock:
            protocol = self._protocol if self._connected else None
        if protocol is not None:
            try:
                make_driver(protocol, cal.limits, rate_hz=self._rate_hz)
            except ValueError as exc:
                raise HardwareError(str(exc)) from None
        with self._lock:
            self._cal = cal
            if self._target_us is not None:
                self._target_us = tuple(
                    min(max(p, lo), hi)
                    for p, lo, hi in zip(self._target_us, cal.min_list, cal.max_list, strict=True)
                )
            self._reconfigure = True
        self._wake()

    def connect(self, port: str, *, protocol: str = "native", baud: int = 115200) -> None:
        """Open `port` (a path or pyserial URL) and start streaming, disarmed.

        Raises:
            HardwareError: unknown protocol, a channel the protocol cannot address, or a port
                that cannot be opened (missing, busy, no permission).
        """
        if protocol not in PROTOCOLS:
            raise HardwareError(f"unknown protocol {protocol!r} (choose from {', '.join(PROTOCOLS)})")
        try:
            driver = make_driver(protocol, self._cal.limits, rate_hz=self._rate_hz)
        except ValueError as exc:
            raise HardwareError(str(exc)) from None
        self.disconnect()
        ser = open_port(port, baud=baud)
        with self._lock:
            self._port, self._protocol, self._baud = port, protocol, baud
            self._armed = self._estop = self._arm_pending = self._off_pending = False
            self._arm_token = None
            self._error = None
            self._sticky = []
            self._reset_counters()
        self._attach(ser, driver)
        with self._lock:
            self._connected = True
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="antleg-bridge", daemon=True)
        self._thread.start()

    def disconnect(self) -> None:
        """Stop streaming (outputs off first, if armed) and close the port."""
        thread = self._thread
        if thread is not None:
            self._stop.set()
            self._wake()
            thread.join(timeout=5.0)
            self._thread = None
        with self._lock:
            self._link_up = False
        self._detach()
        with self._lock:
            self._connected = False
            self._armed = self._arm_pending = self._off_pending = False
            self._port = self._protocol = None
            self._error = None

    def close(self) -> None:
        """Disconnect and release everything; the bridge cannot be used afterwards."""
        self.disconnect()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._wake_r = self._wake_w = -1

    def __enter__(self) -> Bridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def arm(self) -> None:
        """Start output at the current targets; releases a latched E-STOP.

        Raises:
            HardwareError: not connected (or the link is down and reconnecting).
        """
        with self._lock:
            if not self._connected or not self._link_up:
                raise HardwareError("cannot arm: no board connected")
            self._armed = True
            self._estop = False
            self._arm_pending = True
            self._sticky = []
        self._wake()

    def disarm(self) -> None:
        """Outputs off (sent at once); arm again to resume."""
        with self._lock:
            self._armed = self._arm_pending = False
            self._off_pending = True
        self._wake()

    def estop(self) -> None:
        """Emergency stop: outputs off at once, latched until `arm()`. Never raises."""
        with self._lock:
            self._estop = True
            self._armed = self._arm_pending = False
            self._off_pending = True
        self._wake()

    def command(self, inputs_rad: Sequence[float] | npt.ArrayLike) -> bool:
        """Set the newest target from four input angles (rad); returns at once.

        The pulses come from the calibration (`Leg.pulses_us`) and are clamped to each channel's
        limits. Non-finite input is refused (returns False) and the last target is held.
        """
        q = _four_floats(inputs_rad, "command() takes 4 input angles")
        if q is None:
            with self._lock:
                self._rejected += 1
            return False
        # Inputs beyond the angles that map onto the pulse limits are clamped there first: the
        # pulses are the same (the map is monotonic) and huge inputs cannot overflow.
        cal = self._cal
        inside = [min(max(v, lo), hi) for v, lo, hi in zip(q, cal.in_lo, cal.in_hi, strict=True)]
        pulses = cal.leg.pulses_us(inside)
        return self._set_target(pulses.tolist(), inside != q)

    def command_pulses_us(self, pulses_us: Sequence[float] | npt.ArrayLike) -> bool:
        """Set the newest target directly in µs (channels 1..4), still clamped; returns at once."""
        p = _four_floats(pulses_us, "command_pulses_us() takes 4 pulses")
        if p is None:
            with self._lock:
                self._rejected += 1
            return False
        return self._set_target(p, False)

    def status(self) -> BridgeStatus:
        """A consistent snapshot (cheap: the GUI may call it at its refresh rate)."""
        now = time.monotonic()
        with self._lock:
            driver = self._driver
            reconnecting = self._connected and not self._link_up
            connected = self._connected and not reconnecting
            telem = self._telem
            board_state = None if telem is None else _state_name(telem.state)
            if not self._connected:
                state = "DISCONNECTED"
            elif reconnecting:
                state = "RECONNECTING"
            elif self._estop:
                state = "ESTOP"
            elif not self._armed:
                state = "DISARMED"
            elif driver is not None and driver.has_telemetry:
                armed_seen = (
                    telem is not None
                    and self._arm_token is not None
                    and seq_after(telem.acked_seq, self._arm_token)
                    and not self._arm_pending
                )
                state = board_state if armed_seen and board_state else "ARMING"
            else:
                state = "ACTIVE"
            if driver is not None and driver.has_telemetry and telem is not None:
                applied: tuple[float, ...] | None = tuple(q / 4.0 for q in telem.applied_q)
            elif self._sent_q is not None:
                applied = tuple(q / 4.0 for q in self._sent_q)
            else:
                applied = None
            commanded = self._target_us
            rtt = statistics.median(self._rtts) * 1e3 if self._rtts else None
            crc = (driver.decode_errors if driver is not None else 0) + self._old_decode_errors
            crc += 0 if telem is None else telem.crc_errors
            warnings = list(driver.warnings) if driver is not None and self._connected else []
            if reconnecting:
                warnings.append(f"link lost ({self._error}); reconnecting, then arm again")
            warnings += self._sticky
            if connected:
                silent = now - (self._last_rx if self._last_rx is not None else self._since)
                if silent > NO_REPLY_WARN_S:
                    warnings.append(
                        f"no reply from the board for {silent:.1f} s (check the protocol, baud and cable)"
                    )
                if self._last_drop is not None and now - self._last_drop < 2.0:
                    warnings.append(f"the board is not reading: {self._dropped} frames dropped")
            status = BridgeStatus(
                connected=connected,
                port=self._port,
                protocol=self._protocol,
                state=state,
                armed=self._armed,
                applied_pulses_us=applied,
                commanded_pulses_us=commanded,
                frames_sent=self._sent,
                frames_dropped=self._dropped,
                crc_errors=crc,
                clamp_hits=self._clamp_hits,
                reconnects=self._reconnects,
                rtt_ms=rtt,
                warnings=tuple(warnings),
                line="",
                rate_hz=self._rate_hz,
                board_state=board_state,
                rejected_commands=self._rejected,
                board_clamp_hits=0 if telem is None else telem.clamp_hits,
                watchdog_trips=0 if telem is None else telem.watchdog_trips,
                firmware=self._firmware,
                error=self._error,
            )
        return dataclasses.replace(status, line=_line(status))

    # ------------------------------------------------------------------ mailbox
    def _set_target(self, pulses_us: list[float], clamped: bool) -> bool:
        # Defence in depth: whatever the caller computed, the mailbox only holds legal pulses.
        # (Plain floats: four numbers are cheaper in Python than in numpy.)
        cal = self._cal
        safe = tuple(
            min(max(p, lo), hi) for p, lo, hi in zip(pulses_us, cal.min_list, cal.max_list, strict=True)
        )
        clamped = clamped or safe != tuple(pulses_us)
        with self._lock:
            self._target_us = safe
            self._clamp_hits += int(clamped)
        return True

    def _reset_counters(self) -> None:
        self._sent = self._dropped = self._clamp_hits = self._rejected = self._reconnects = 0
        self._old_decode_errors = 0
        self._telem: Telemetry | None = None
        self._firmware: str | None = None
        self._sent_q: tuple[int, ...] | None = None
        self._rtts: collections.deque[float] = collections.deque(maxlen=_RTT_SAMPLES)
        self._last_rx: float | None = None
        self._last_drop: float | None = None
        self._since = time.monotonic()

    def _wake(self) -> None:
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"!")

    # ------------------------------------------------------------------ sender thread
    def _attach(self, ser: serial.Serial, driver: Driver, *, reconnect: bool = False) -> None:
        self._ser, self._driver = ser, driver
        self._pending = b""
        self._out_us = None
        self._tokens.clear()
        self._hello_sent = False
        with self._lock:
            self._since = time.monotonic()
            self._telem = None
            self._last_rx = None
            self._rtts.clear()
            if reconnect:
                self._reconnects += 1
                self._error = None
                self._sticky = ["reconnected: arm again to resume"]
            self._link_up = True

    def _detach(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def _run(self) -> None:
        next_tick = time.monotonic()
        while not self._stop.is_set():
            ser = self._ser
            if ser is None:
                if self._reopen():
                    next_tick = time.monotonic()
                else:
                    self._sleep(self._reconnect_s)
                continue
            try:
                with self._lock:
                    reconfigure, self._reconfigure = self._reconfigure, False
                if reconfigure and self._driver is not None:
                    self._driver.limits = self._cal.limits
                    self._hello_sent = False
                if not self._hello_sent:
                    self._hello()
                readable = self._wait(ser, max(0.0, next_tick - time.monotonic()))
                if readable:
                    self._read(ser)
                now = time.monotonic()
                scheduled = now >= next_tick
                self._send(ser, now, scheduled=scheduled)
                if scheduled:
                    next_tick += self._period
                    if next_tick <= now:  # fell behind: skip, never burst to catch up
                        next_tick = now + self._period
            except (serial.SerialException, OSError) as exc:
                self._lost(exc)
        self._shutdown()

    def _sleep(self, seconds: float) -> None:
        with contextlib.suppress(OSError, ValueError):
            select.select([self._wake_r], [], [], seconds)
        self._drain_wake()

    def _drain_wake(self) -> None:
        with contextlib.suppress(OSError):
            while os.read(self._wake_r, 512):
                pass

    def _wait(self, ser: serial.Serial, timeout: float) -> bool:
        """Sleep until the next tick, a wake-up, data to read, or room to finish a write."""
        fd = _fileno(ser)
        if fd is None:
            # URL handlers without a file descriptor (loop://): poll.
            select.select([self._wake_r], [], [], min(timeout, 0.002))
            self._drain_wake()
            return True
        writers = [fd] if self._pending else []
        readable, writable, _ = select.select([fd, self._wake_r], writers, [], timeout)
        if self._wake_r in readable:
            self._drain_wake()
        if writable and self._pending:
            self._flush(ser)
        return fd in readable

    def _read(self, ser: serial.Serial) -> None:
        fd = _fileno(ser)
        if fd is None:
            data = ser.read(4096)
        else:
            try:
                data = os.read(fd, 4096)
            except BlockingIOError:
                return
            if not data:
                # select said readable and there is nothing: the other end has gone.
                raise serial.SerialException("the board's end of the link closed")
        if not data or self._driver is None:
            return
        now = time.monotonic()
        for reply in self._driver.feed(data):
            self._on_reply(reply, now)

    def _on_reply(self, reply: Reply, now: float) -> None:
        sent = self._tokens.pop(reply.token, None) if reply.token is not None else None
        with self._lock:
            self._last_rx = now
            if sent is not None:
                self._rtts.append(now - sent)
            if reply.info is not None:
                self._firmware = reply.info.firmware
                if reply.info.protocol != 1:
                    self._sticky.append(f"board speaks native protocol {reply.info.protocol}, not 1")
            telem = reply.telemetry
            if telem is not None:
                self._telem = telem
                if telem.state in (BoardState.DISARMED, BoardState.ESTOP):
                    self._board_dropped_out(telem.acked_seq, _state_name(telem.state))
            ack = reply.ack
            if ack is not None and ack.status == 3:
                self._board_dropped_out(ack.acked_seq, "not armed")
            elif ack is not None and ack.status != 0 and ack.acked_seq == self._config_token:
                self._sticky.append(f"the board refused CONFIG (status {ack.status})")

    def _board_dropped_out(self, acked_seq: int, why: str) -> None:
        # The board is off while we believe it armed: it reset or stopped on its own. Never
        # re-arm behind the user's back.
        if (
            self._armed
            and self._arm_token is not None
            and not self._arm_pending
            and seq_after(acked_seq, self._arm_token)
            and acked_seq != self._arm_token
        ):
            self._armed = False
            self._sticky.append(f"the board stopped on its own ({why}): arm again")

    def _hello(self) -> None:
        assert self._driver is not None and self._ser is not None
        self._hello_sent = True
        self._config_token = None
        for i, out in enumerate(self._driver.hello()):
            if i == 0:
                self._config_token = out.token
            if self._pending:
                self._flush(self._ser)
            if not self._pending:
                self._write(self._ser, out)

    def _send(self, ser: serial.Serial, now: float, *, scheduled: bool) -> None:
        driver = self._driver
        assert driver is not None
        if self._pending:
            self._flush(ser)
            if self._pending:
                if scheduled:
                    with self._lock:
                        self._dropped += 1
                        self._last_drop = now
                return
        # Urgent frames first (E-STOP, disarm, ARM), without waiting for the tick.
        with self._lock:
            off, self._off_pending = self._off_pending, False
            arm = self._arm_pending and not off
            if arm:
                self._arm_pending = False
            armed = self._armed
            target = self._target_us
            telem = self._telem
        if off:
            self._write(ser, driver.off(), sent_q=(0, 0, 0, 0))
            if self._pending:
                return
        if arm:
            self._out_us = None  # the slew restarts from where the outputs resume
            out = driver.arm()
            if out is not None:
                with self._lock:
                    self._arm_token = out.token
                self._write(ser, out)
                if self._pending:
                    return
        if not scheduled or off:
            return
        if armed:
            q = self._next_pulses(target)
            self._write(ser, driver.targets(q), sent_q=q)
        elif driver.has_telemetry:
            # Disarmed: keep the link alive, and switch off a board that still drives outputs.
            if telem is not None and telem.state in _OUTPUTS_ON:
                self._write(ser, driver.off(), sent_q=(0, 0, 0, 0))
            else:
                self._write(ser, driver.ping())
        else:
            self._write(ser, driver.off(), sent_q=(0, 0, 0, 0))

    def _next_pulses(self, target: tuple[float, ...] | None) -> tuple[int, int, int, int]:
        cal = self._cal
        if self._out_us is None:
            with self._lock:
                last = self._sent_q
            if last is not None and all(last):
                self._out_us = np.array(last, dtype=float) / 4.0
            else:
                self._out_us = cal.home_us.copy()
        goal = self._out_us if target is None else np.array(target, dtype=float)
        step = np.clip(goal - self._out_us, -self._slew_step_us, self._slew_step_us)
        self._out_us = np.clip(self._out_us + step, cal.min_us, cal.max_us)
        return cal.quarter(self._out_us)

    def _write(self, ser: serial.Serial, out: Outgoing, *, sent_q: tuple[int, ...] | None = None) -> None:
        n = _write_some(ser, out.data)
        self._pending = out.data[n:]
        now = time.monotonic()
        if out.token is not None:
            self._tokens[out.token] = now
            if len(self._tokens) > _PENDING_TOKENS:
                self._tokens.pop(next(iter(self._tokens)))
        with self._lock:
            self._sent += 1
            if sent_q is not None:
                self._sent_q = sent_q

    def _flush(self, ser: serial.Serial) -> None:
        n = _write_some(ser, self._pending)
        self._pending = self._pending[n:]

    def _lost(self, exc: BaseException) -> None:
        driver = self._driver
        with self._lock:
            # One step for status(): the link is down, disarmed, with the reason.
            self._link_up = False
            if driver is not None:
                self._old_decode_errors += driver.decode_errors
            self._driver = None
            self._armed = self._arm_pending = self._off_pending = False
            self._error = _one_line(exc)
            self._telem = None
            self._sent_q = None
            self._rtts.clear()
        self._detach()
        self._pending = b""

    def _reopen(self) -> bool:
        with self._lock:
            port, protocol, baud = self._port, self._protocol, self._baud
        if port is None or protocol is None:
            return False
        try:
            ser = open_port(port, baud=baud)
        except HardwareError as exc:
            with self._lock:
                self._error = str(exc)
            return False
        driver = make_driver(protocol, self._cal.limits, rate_hz=self._rate_hz)
        self._attach(ser, driver, reconnect=True)
        return True

    def _shutdown(self) -> None:
        ser, driver = self._ser, self._driver
        if ser is not None and driver is not None:
            with self._lock:
                was_on = self._armed or self._sent_q not in (None, (0, 0, 0, 0))
            if was_on:
                # Best effort, never waiting: a board that is not reading has its watchdog.
                with contextlib.suppress(Exception):
                    _write_some(ser, self._pending + driver.off().data)
        self._detach()
        with self._lock:
            self._driver = None


def _four_floats(values: Sequence[float] | npt.ArrayLike, what: str) -> list[float] | None:
    """Four floats, or None when any is NaN or infinite; ValueError for anything but four numbers."""
    try:
        out = [float(v) for v in values]  # type: ignore[union-attr]
    except TypeError:
        raise ValueError(f"{what}, got {values!r}") from None
    if len(out) != 4:
        raise ValueError(f"{what}, got {len(out)}")
    return out if all(map(math.isfinite, out)) else None


def _fileno(ser: serial.Serial) -> int | None:
    try:
        fd = ser.fileno()
    except (AttributeError, NotImplementedError, OSError, ValueError, serial.SerialException):
        return None
    return fd if isinstance(fd, int) and fd >= 0 else None


def _write_some(ser: serial.Serial, data: bytes) -> int:
    """Write what the OS takes now; never wait (pyserial's non-blocking write spins on EAGAIN)."""
    if not data:
        return 0
    fd = _fileno(ser)
    if fd is None:
        try:
            return int(ser.write(data) or 0)
        except serial.SerialTimeoutException:
            return 0
    try:
        return os.write(fd, data)
    except BlockingIOError:
        return 0


def _quad(values: object) -> tuple[int, int, int, int]:
    a, b, c, d = (int(v) for v in values)  # type: ignore[attr-defined]
    return (a, b, c, d)


def _state_name(state: int) -> str:
    try:
        return BoardState(state).name
    except ValueError:
        return f"UNKNOWN({state})"


def _one_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _line(s: BridgeStatus) -> str:
    if not s.connected and s.state == "DISCONNECTED":
        return "disconnected"
    if s.state == "RECONNECTING":
        return f"{s.protocol} on {s.port}: link lost, reconnecting ({s.error})"
    parts = [f"{s.protocol} on {s.port}", s.state]
    if s.board_state is not None and s.board_state != s.state:
        parts.append(f"board {s.board_state}")
    parts.append(f"rtt {s.rtt_ms:.1f} ms" if s.rtt_ms is not None else "no reply yet")
    parts.append(f"{s.rate_hz:g} Hz, sent {s.frames_sent}, dropped {s.frames_dropped}")
    if s.crc_errors:
        parts.append(f"crc errors {s.crc_errors}")
    if s.clamp_hits:
        parts.append(f"clamped {s.clamp_hits}")
    if s.reconnects:
        parts.append(f"reconnects {s.reconnects}")
    if s.warnings:
        parts.append(f"{len(s.warnings)} warning{'s' if len(s.warnings) > 1 else ''}")
    return " · ".join(parts)
