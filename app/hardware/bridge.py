"""The bridge: stream the leg's servo pulses to a board at a fixed rate, safely, without blocking.

`Bridge` is the façade the GUI and the CLI use. Each safety rule lives in one module:

- `pulses`: every pulse is clamped to the calibrated limits at three points and slew-limited;
  non-finite commands are refused.
- `link`: the port never blocks; the handshake proves the board speaks the protocol before
  anything else is sent (no valid answer: `connect()` refuses in one line, nothing can ARM).
- `sender`: the bridge's member of a clock (`clock.TickClock`: a thread of its own, or one
  shared by a body's bridges), latest-wins to the wire (at most `sender.WINDOW` unconfirmed
  frames); E-STOP and disarm go out at once, ahead of the next tick; a lost link is survived
  (disarm, reopen, handshake again, wait for the user to arm); any other exception is a FAULT:
  outputs off where the protocol can, nothing more sent, the reason in `status()`.
- here: ARM only after the handshake and never in FAULT; E-STOP latches until ARM; FAULT
  latches until `disconnect()` (a fresh `connect()` starts clean): a bridge that failed once
  is not trusted to carry on by itself.
- `status`: the snapshot and its one line.

Example:
    >>> from app.kinematics import Leg
    >>> bridge = Bridge(Leg())
    >>> bridge.status().line
    'disconnected'
    >>> bridge.close()
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from app.hardware import HardwareError
from app.hardware.clock import TickClock
from app.hardware.drivers import PROTOCOLS, ChannelLimits, Driver, make_driver
from app.hardware.health import FOLLOW_TOLERANCE_US
from app.hardware.link import HANDSHAKE_S, Link, Wire
from app.hardware.native import BoardState, Failsafe
from app.hardware.observer import BoardObserver
from app.hardware.pulses import Calibration, four_floats
from app.hardware.sender import Sender
from app.hardware.status import BridgeStatus, Shared
from app.kinematics import Leg

__all__ = ["MAX_RATE_HZ", "MIN_RATE_HZ", "Bridge", "BridgeStatus"]

MAX_RATE_HZ = 200.0
"""Faster than this gains nothing: the servos' PWM frame is 20 ms."""
MIN_RATE_HZ = 5.0
"""Slower than this and the native board's 250 ms watchdog would trip between frames."""


class Bridge:
    """Streams servo pulses for `leg` to a board; see the module docstring.

    Args:
        leg: the leg whose calibration maps input angles to pulses and bounds them.
        rate_hz: frames per second, 5..200.
        slew_us_per_s: largest pulse change per second on any channel (0 = unlimited);
            None takes the leg file's `[limits] slew_us_per_s`.
        hold_ms, relax_ms, failsafe: the native board's watchdog (sent in CONFIG).
        reconnect_s: pause between attempts to reopen a lost port.
        handshake_s: how long the board may take to answer the handshake.
        clock: the clock to join (a body's bridges share one, at its rate); None: one of its own.
        observer: told of commands, clamps, frames, replies and events as they happen (a
            flight log, `app.hardware.observer`); None: nothing is told.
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
        handshake_s: float = HANDSHAKE_S,
        clock: TickClock | None = None,
        observer: BoardObserver | None = None,
    ) -> None:
        if clock is not None and clock.rate_hz != rate_hz:
            raise ValueError(f"the bridge runs at its clock's rate ({clock.rate_hz:g} Hz), not {rate_hz:g}")
        if not MIN_RATE_HZ <= rate_hz <= MAX_RATE_HZ:
            raise ValueError(f"rate_hz must be in [{MIN_RATE_HZ:g}, {MAX_RATE_HZ:g}], got {rate_hz}")
        if slew_us_per_s is None:
            slew_us_per_s = leg.spec.limits.slew_us_per_s
        if not 0 <= slew_us_per_s < math.inf:
            raise ValueError(f"slew_us_per_s must be finite and >= 0, got {slew_us_per_s}")
        self._rate_hz = float(rate_hz)
        # The bridge slews no faster than the board's own limit, which CONFIG rounds to whole
        # quarter-µs per 20 ms frame: a host ahead of the board would leave it ever further
        # behind, and the board would look as if it had stopped following (`health.Follow`).
        board_us_per_s = _board_slew_q(slew_us_per_s) / 4.0 / 0.020
        slew_us_per_s = min(slew_us_per_s, board_us_per_s)
        self.slew_us_per_s = float(slew_us_per_s)
        """The largest pulse change per second the bridge sends on any channel (0 = unlimited)."""
        self._slew_step_us = slew_us_per_s / self._rate_hz if slew_us_per_s > 0 else math.inf
        self._reconnect_s = reconnect_s
        self._handshake_s = handshake_s
        self._board = dict(
            slew_q=_board_slew_q(slew_us_per_s),
            hold_ms=int(hold_ms),
            relax_ms=int(relax_ms),
            failsafe=Failsafe(failsafe),
        )
        # A leg no board can take is kept, and refused at connect, so the app can still show it.
        cal, error = self._calibrate(leg)
        self._s = Shared(rate_hz=self._rate_hz, cal=cal, cal_error=error)
        self._own_clock = clock is None
        self.clock = TickClock(self._rate_hz, name="antleg-bridge") if clock is None else clock
        self._sender: Sender | None = None
        self._observer = observer

    # ------------------------------------------------------------------ public API
    @property
    def rate_hz(self) -> float:
        """Frames per second of the sender."""
        return self._rate_hz

    @property
    def limits(self) -> ChannelLimits:
        """The calibrated limits the bridge enforces, in quarter-µs."""
        cal = self._s.cal
        if cal is None:
            raise HardwareError(self._s.cal_error or "no calibration")
        return cal.limits

    def set_leg(self, leg: Leg) -> None:
        """Use `leg`'s calibration from now on (after `save_calibration`), staying connected.

        The board gets a fresh CONFIG (new limits and home), and the pending target is clamped
        to the new limits at once.

        Raises:
            HardwareError: limits no board takes, or that the connected protocol cannot carry.
        """
        cal, error = self._calibrate(leg)
        if cal is None:
            raise HardwareError(f"cannot use this leg: {error}")
        s = self._s
        with s.lock:
            protocol = s.protocol if s.connected else None
        if protocol is not None:
            self._driver_for(protocol, cal)
        with s.lock:
            s.cal, s.cal_error = cal, None
            if s.target_us is not None:
                s.target_us = cal.clamp_us(s.target_us)[0]
            s.reconfigure = True
        self._wake()

    def connect(
        self,
        port: str,
        *,
        protocol: str = "native",
        baud: int = 115200,
        opener: Callable[[], Wire] | None = None,
    ) -> BridgeStatus:
        """Open `port` (a device path or an allowed URL), handshake, and start streaming, disarmed.

        Returns once the board has answered the handshake. `opener` opens the wire instead (a
        leg's share of a big board's port, `SharedPort.opener`); `port` then only names it.

        Raises:
            HardwareError: one line: unknown protocol, limits or channels the protocol cannot
                carry, a port that cannot be opened (not allowed, missing, busy, no
                permission), or a board that does not answer like a `protocol` board.
        """
        s = self._s
        if protocol not in PROTOCOLS:
            raise HardwareError(f"unknown protocol {protocol!r} (choose from {', '.join(PROTOCOLS)})")
        if s.cal is None:
            raise HardwareError(f"cannot connect: {s.cal_error}")
        driver = self._driver_for(protocol, s.cal)
        self.disconnect()
        if opener is None:

            def opener() -> Wire:
                return Link(port, baud=baud)

        link = opener()
        with s.lock:
            s.port, s.protocol, s.baud = port, protocol, baud
            s.armed = s.estop = s.arm_pending = s.off_pending = s.gated = False
            s.arm_token = None
            s.error = s.fault = None
            s.sticky = []
            s.reset_counters()
            s.connected = True
        self._sender = Sender(
            s,
            link,
            driver,
            opener=opener,
            clock=self.clock,
            slew_step_us=self._slew_step_us,
            reconnect_s=self._reconnect_s,
            handshake_s=self._handshake_s,
            observer=self._observer,
        )
        result = self._sender.start(timeout_s=self._handshake_s + 5.0)
        if result is None or not result.ok:
            with s.lock:
                fault = s.fault
            self.disconnect()
            reason = fault or (result.reason if result is not None else "the bridge did not start")
            raise HardwareError(reason or "the board did not answer")
        self._await_config(driver)
        self._tell("INFO", f"connected to {port} ({protocol})")
        return self.status()

    def _await_config(self, driver: Driver) -> None:
        """Until the board has taken its CONFIG; a board that refuses it cannot carry this leg."""
        s = self._s
        wait_s = self._handshake_s + 1.0  # one round trip after the handshake's, with room for a slow board
        deadline = time.monotonic() + wait_s
        while True:
            with s.lock:
                config, fault = s.config, s.fault
            if config == "ok":
                return
            if fault is not None or config != "pending" or time.monotonic() > deadline:
                self.disconnect()
                if fault is not None:
                    raise HardwareError(fault)
                lim = driver.limits
                span = ", ".join(f"{a / 4:g}..{b / 4:g}" for a, b in zip(lim.min_q, lim.max_q, strict=True))
                why = config if config != "pending" else f"no answer within {wait_s:g} s"
                raise HardwareError(
                    f"the board did not take its CONFIG ({why}): it cannot carry this leg's limits "
                    f"({span} µs on channels 1..4)"
                )
            time.sleep(0.002)

    def disconnect(self, *, hold: bool = False) -> None:
        """Stop streaming and close the port; clears a FAULT.

        Outputs are switched off first if they may be on, unless `hold`: then the board keeps
        the last pulses until its own watchdog's failsafe acts (native), or indefinitely
        (Maestro, SSC-32).
        """
        sender, self._sender = self._sender, None
        if sender is not None:
            sender.stop(hold=hold)
            self._tell("INFO", "disconnected" + (" (holding the last pulses)" if hold else ""))
        s = self._s
        with s.lock:
            s.connected = s.link_up = s.ready = False
            s.armed = s.arm_pending = s.off_pending = False
            s.port = s.protocol = None
            s.error = s.fault = None
            s.driver = None

    def close(self, *, hold: bool = False) -> None:
        """Disconnect (see `disconnect`) and release everything; the bridge cannot be used afterwards."""
        self.disconnect(hold=hold)
        if self._own_clock:
            self.clock.close()

    def __enter__(self) -> Bridge:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def arm(self, *, gated: bool = False) -> None:
        """Start output at the current targets; releases a latched E-STOP.

        `gated`: the board is armed, but no target leaves until `open_gate()` (a body arms
        every board first, then moves them together).

        Raises:
            HardwareError: not connected, the board has not answered the handshake, the link is
                down, or the bridge is in FAULT.
        """
        s = self._s
        with s.lock:
            if s.fault is not None:
                raise HardwareError(f"cannot arm: bridge FAULT ({s.fault}); disconnect and connect again")
            if not s.connected or not s.link_up:
                raise HardwareError("cannot arm: no board connected")
            if not s.ready:
                raise HardwareError("cannot arm: the board has not answered the handshake")
            s.armed = True
            s.estop = False
            s.arm_pending = True
            s.gated = gated
            s.sticky = []
            s.stopped = None
            s.follow_checked, s.follow_worst_q = 0, 0.0
        self._wake()
        self._tell("INFO", "armed")

    def open_gate(self) -> None:
        """Targets may leave from the next tick (see `arm(gated=True)`)."""
        with self._s.lock:
            self._s.gated = False

    def disarm(self) -> None:
        """Outputs off (sent at once); arm again to resume."""
        s = self._s
        with s.lock:
            s.armed = s.arm_pending = False
            s.off_pending = True
        self._wake()
        self._tell("INFO", "disarmed")

    def estop(self, *, by: str = "the app") -> None:
        """Emergency stop: outputs off at once, latched until `arm()`. Never raises.

        `by` says who asked (kept in a flight log).
        """
        s = self._s
        with s.lock:
            s.estop = True
            s.armed = s.arm_pending = False
            s.off_pending = True
        self._wake()
        self._tell("WARN", f"E-STOP asked by {by}")

    def command(self, inputs_rad: Sequence[float] | npt.ArrayLike) -> bool:
        """Set the newest target from four input angles (rad); returns at once.

        The pulses come from the calibration (`Leg.pulses_us`) and are clamped to each channel's
        limits. Non-finite input is refused (returns False) and the last target is held.
        """
        q = four_floats(inputs_rad, "command() takes 4 input angles")
        cal = self._s.cal
        if q is None or cal is None:
            return self._reject()
        pulses, clamped = cal.pulses_of(q)
        return self._set_target(cal, pulses, clamped, inputs_rad=q)

    def pulses_of(self, inputs_rad: Sequence[float] | npt.ArrayLike) -> tuple[float, ...] | None:
        """The pulses `command(inputs_rad)` would target, clamped; None where it would refuse them."""
        q = four_floats(inputs_rad, "pulses_of() takes 4 input angles")
        cal = self._s.cal
        if q is None or cal is None:
            return None
        return cal.clamp_us(cal.pulses_of(q)[0])[0]

    def command_pulses_us(self, pulses_us: Sequence[float] | npt.ArrayLike) -> bool:
        """Set the newest target directly in µs (channels 1..4), still clamped; returns at once."""
        p = four_floats(pulses_us, "command_pulses_us() takes 4 pulses")
        cal = self._s.cal
        if p is None or cal is None:
            return self._reject()
        return self._set_target(cal, p, False)

    def settled(self) -> bool:
        """The board has confirmed a frame carrying the newest target (after slew).

        A board that reports its applied pulses (native) must also report them at that target,
        within `health.FOLLOW_TOLERANCE_US`: done is what the board says it did.
        """
        s = self._s
        with s.lock:
            cal, target, sent_q, settled_q = s.cal, s.target_us, s.sent_q, s.settled_q
            driver, telem = s.driver, s.telem
        if cal is None or target is None or sent_q is None:
            return False
        want = cal.quarter(np.array(target, dtype=float))
        if not (sent_q == want and settled_q == want):
            return False
        tol = FOLLOW_TOLERANCE_US * 4.0
        if driver is not None and hasattr(driver, "positions"):
            # A Maestro says what it outputs when asked (Get Position): ask once the last target
            # is confirmed, and again while its own speed limit is still on the way there.
            with s.lock:
                asked, got = s.positions_asked, s.positions_q
                if (
                    got is not None
                    and asked == want
                    and all(abs(a - w) <= tol for a, w in zip(got, want, strict=True))
                ):
                    return True
                if not s.positions_pending and (got is not None or asked != want):
                    s.positions_pending = True
            self._wake()
            return False
        if driver is None or not driver.has_telemetry:
            return True
        return (
            telem is not None
            and telem.state == BoardState.ACTIVE
            and all(abs(a - w) <= tol for a, w in zip(telem.applied_q, want, strict=True))
        )

    def unsettled(self) -> str | None:
        """Why the last pose is not confirmed as applied, in a few words (None: it is, or unknown)."""
        s = self._s
        with s.lock:
            cal, target, telem, got = s.cal, s.target_us, s.telem, s.positions_q
            driver = s.driver
        if cal is None or target is None or driver is None:
            return None
        want = cal.quarter(np.array(target, dtype=float))
        seen = got if hasattr(driver, "positions") else (telem.applied_q if telem is not None else None)
        if seen is None:
            return None
        how = "Get Position" if hasattr(driver, "positions") else "TELEM"
        for ch, (a, w) in enumerate(zip(seen, want, strict=True), start=1):
            if abs(a - w) > FOLLOW_TOLERANCE_US * 4.0:
                return f"channel {ch} outputs {a / 4:.1f} µs ({how}), not the {w / 4:.1f} µs sent"
        return None

    def status(self) -> BridgeStatus:
        """A consistent snapshot (cheap: the GUI may call it at its refresh rate)."""
        return self._s.snapshot()

    # ------------------------------------------------------------------ helpers
    def _calibrate(self, leg: Leg) -> tuple[Calibration | None, str | None]:
        try:
            return Calibration.of(leg, **self._board), None  # type: ignore[arg-type]
        except HardwareError as exc:
            return None, str(exc)

    def _driver_for(self, protocol: str, cal: Calibration) -> Driver:
        try:
            return make_driver(protocol, cal.limits, rate_hz=self._rate_hz)
        except ValueError as exc:
            raise HardwareError(str(exc)) from None

    def _set_target(
        self,
        cal: Calibration,
        pulses_us: list[float],
        clamped: bool,
        *,
        inputs_rad: list[float] | None = None,
    ) -> bool:
        # Defence in depth: whatever the caller computed, the mailbox only holds legal pulses.
        safe, moved = cal.clamp_us(pulses_us)
        with self._s.lock:
            self._s.target_us = safe
            self._s.clamp_hits += int(clamped or moved)
        observer = self._observer
        if observer is not None:
            observer.on_command(inputs_rad, safe)
            if clamped and inputs_rad is not None:
                with np.errstate(all="ignore"):  # what the unclamped inputs asked for, however far out
                    pulses_us = cal.leg.pulses_us(inputs_rad).tolist()
            if clamped or moved:
                observer.on_clamp(pulses_us, safe)
        return True

    def _tell(self, level: str, text: str) -> None:
        if self._observer is not None:
            self._observer.on_event(level, text)

    def _reject(self) -> bool:
        with self._s.lock:
            self._s.rejected += 1
        return False

    def _wake(self) -> None:
        self.clock.wake()


def _board_slew_q(slew_us_per_s: float) -> int:
    """The board's slew, in quarter-µs per 20 ms frame, for CONFIG: 0 only when unlimited.

    On the wire 0 means "no limit", so a slow limit (below 6.25 µs/s, less than half a quarter-µs
    per frame) must not round down to it: it becomes the slowest limit the board can apply.

    Example:
        >>> [_board_slew_q(v) for v in (0.0, 1.0, 4000.0, 1e9)]
        [0, 1, 320, 65535]
    """
    if slew_us_per_s <= 0:
        return 0
    return min(0xFFFF, max(1, round(slew_us_per_s * 0.020 * 4.0)))
