"""A body of legs as one: one clock for every board, arming in two phases, and one stops all.

A hexapod's 24 servos sit on six 4-channel boards (one bridge each), or on one big board that
six bridges share in process (`app.hardware.sharedport`). Every bridge keeps its own safety
rules (the clamp per channel from its leg file, slew, ARM, latching E-STOP). The group adds the
rules of a body:

- **One clock.** Every bridge is a member of the group's `TickClock`: one thread writes every
  board its frame of a tick in one pass (on a big board, one command), and `play` sets every
  leg's target at the start of the tick (`TickClock.set_source`), so one tick reaches the whole
  body at one time.
- **All or nothing.** `connect` opens every port or none (a port that fails closes the others
  and names the leg).
- **Arming in two phases.** Every board must have taken its CONFIG; then ARM goes to every
  board in one pass, gated: no target leaves until every board reports armed (within
  `arm_timeout_s`), else every board is E-STOPped and `arm` raises, naming the leg.
- **One stops all.** A monitor thread (50 Hz) checks every board while the group is armed with
  the single-leg rules (`app.hardware.health.trouble`: FAULT, lost link, a board its bridge
  stopped itself — applied pulses that stopped following, a reset, its own stop or re-arm, a
  port that came back —, refused CONFIG, watchdog trips, 1 s of silence) and one more: a board
  that takes no frame on `miss_limit` ticks in a row. The first trouble E-STOPs every board at
  once and the group latches FAULT, naming the leg, until the user arms again.
- **E-STOP** goes to every bridge in one pass and never raises; `unconfirmed` says which boards
  have not confirmed it (`health.wait_stopped`), giving a vanished port time to come back.

Example:
    >>> from app.kinematics import Leg
    >>> group = BoardGroup([Leg(), Leg()], names=("left", "right"))
    >>> group.status().line
    'DISCONNECTED'
    >>> group.close()
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from app.hardware import HardwareError
from app.hardware.bridge import Bridge, BridgeStatus
from app.hardware.clock import TickClock
from app.hardware.health import estop_confirmed, trouble, wait_stopped
from app.hardware.observer import BoardObserver
from app.hardware.sharedport import SharedPort
from app.kinematics import Leg

__all__ = ["ARMED_STATES", "ARM_TIMEOUT_S", "BoardGroup", "GroupStatus"]

ARMED_STATES = frozenset({"ARMING", "ACTIVE", "HOLD", "RELAXED"})
"""Bridge states in which a board is armed (or arming) and healthy."""
ARM_TIMEOUT_S = 0.25
"""How long every board may take to report armed before the group gives up and E-STOPs all."""
MISS_S = 0.25
"""A board that takes no frame for this long (in ticks in a row) is not following."""


@dataclasses.dataclass(frozen=True)
class GroupStatus:
    """A snapshot of the group for the GUI and the CLI."""

    state: str
    """DISCONNECTED, DISARMED, ARMED, ESTOP or FAULT."""
    fault: str | None
    """Why the group stopped itself (FAULT), naming the leg."""
    boards: tuple[BridgeStatus, ...]
    names: tuple[str, ...]
    line: str
    ticks: int = 0
    """Ticks the body's clock has run."""


class BoardGroup:
    """The bridges of a body, on one clock; see the module docstring.

    Args:
        legs: one leg per board (or per leg on a shared board, channels already offset), in order.
        names: a name per leg for messages (`front right`, ...).
        rate_hz: ticks per second of the body's clock (the bridges' rate).
        monitor_hz: how often the monitor checks the boards while armed.
        arm_timeout_s: how long `arm` waits for every board to report armed.
        bridge_options: passed to each `Bridge` (slew, watchdog settings, ...).
    """

    def __init__(
        self,
        legs: Sequence[Leg],
        *,
        names: Sequence[str],
        rate_hz: float = 50.0,
        monitor_hz: float = 50.0,
        arm_timeout_s: float = ARM_TIMEOUT_S,
        observers: Sequence[BoardObserver | None] | None = None,
        **bridge_options: object,
    ) -> None:
        if len(legs) != len(names) or not legs:
            raise ValueError(f"need one name per leg, got {len(legs)} legs and {len(names)} names")
        if not monitor_hz > 0:
            raise ValueError(f"monitor_hz must be > 0, got {monitor_hz}")
        self.clock = TickClock(rate_hz, name="antleg-body")
        self.bridges = tuple(
            Bridge(leg, rate_hz=rate_hz, clock=self.clock, observer=o, **bridge_options)  # type: ignore[arg-type]
            for leg, o in zip(legs, observers or [None] * len(legs), strict=True)
        )
        self.names = tuple(names)
        self.rate_hz = float(rate_hz)
        self.miss_limit = max(3, math.ceil(MISS_S * rate_hz))
        self._period = 1.0 / monitor_hz
        self._arm_timeout = arm_timeout_s
        self._shared: SharedPort | None = None
        self._lock = threading.Lock()
        self._armed = False
        self._estop = False
        self._fault: str | None = None
        self._trips: list[int] = [0] * len(legs)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._monitor, name="antleg-body-monitor", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ links
    def connect(self, ports: Sequence[str], *, protocol: str = "native", baud: int = 115200) -> None:
        """Open one port per board, disarmed; if any fails, none stays open.

        Raises:
            HardwareError: the first port that failed, with its leg's name.
        """
        if len(ports) != len(self.bridges):
            raise HardwareError(f"need {len(self.bridges)} ports (one per board), got {len(ports)}")
        self.disconnect()
        self._connect_each(lambda k, b: b.connect(ports[k], protocol=protocol, baud=baud))

    def connect_shared(
        self, port: str, *, protocol: str, baud: int = 115200, multiple_targets: bool = False
    ) -> None:
        """Open one Maestro or SSC-32 for every leg (each at its channels), disarmed; all or none.

        Raises:
            HardwareError: the port cannot be opened, or a leg's handshake failed (named).
        """
        shared = SharedPort(port, protocol=protocol, baud=baud, multiple_targets=multiple_targets)
        self.disconnect()
        self._shared = shared
        self._connect_each(
            lambda k, b: b.connect(port, protocol=protocol, baud=baud, opener=shared.opener(k))
        )

    def _connect_each(self, connect) -> None:  # type: ignore[no-untyped-def]
        for k, (name, bridge) in enumerate(zip(self.names, self.bridges, strict=True)):
            try:
                connect(k, bridge)
            except HardwareError as exc:
                self.disconnect()
                raise HardwareError(f"{name}: {exc}") from None
        with self._lock:
            self._fault = None
            self._estop = False

    def disconnect(self) -> None:
        """Outputs off and every port closed."""
        with self._lock:
            self._armed = False
        self.clock.set_source(None)
        for bridge in self.bridges:
            bridge.disconnect()
        shared, self._shared = self._shared, None
        if shared is not None:
            shared.close()

    def close(self) -> None:
        """Disconnect, stop the monitor and the clock, and release the bridges."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.disconnect()
        for bridge in self.bridges:
            bridge.close()
        self.clock.close()

    def __enter__(self) -> BoardGroup:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ safety
    def arm(self, inputs_rad: npt.ArrayLike | None = None) -> None:
        """Arm every board, or none; see the module docstring.

        Args:
            inputs_rad: (N, 4) input angles to start from (set before ARM; None: keep each
                bridge's target, or its board's pose).

        Raises:
            HardwareError: which leg could not arm, and why (every board is then E-STOPped).
        """
        states = [b.status() for b in self.bridges]
        # A board known to be unable to arm stops the ARM before any board gets it.
        for name, s in zip(self.names, states, strict=True):
            if s.state not in ("DISARMED", "ESTOP", *ARMED_STATES):
                raise HardwareError(f"{name}: cannot arm ({s.fault or s.error or s.state.lower()})")
        try:
            self._wait(
                lambda s: s.config == "ok", "did not take its CONFIG", bad=lambda s: s.config != "pending"
            )
            if inputs_rad is not None:
                q = self._rows(inputs_rad)
                for bridge, row in zip(self.bridges, q, strict=True):
                    bridge.command(row)
            with self.clock.held():  # every ARM leaves in the same pass
                for bridge in self.bridges:
                    bridge.arm(gated=True)
            self._wait(
                lambda s: s.state in ARMED_STATES - {"ARMING"},
                f"did not report armed within {self._arm_timeout * 1e3:.0f} ms",
                bad=lambda s: s.state not in ARMED_STATES,
            )
            trips = [b.status().watchdog_trips for b in self.bridges]
            with self.clock.held():  # and every first target in the same tick
                for bridge in self.bridges:
                    bridge.open_gate()
        except HardwareError:
            self._stop_all()
            raise
        with self._lock:
            self._trips = trips
            self._armed = True
            self._estop = False
            self._fault = None

    def _wait(self, ok, failure: str, *, bad) -> None:  # type: ignore[no-untyped-def]
        """Until every board's status is `ok`; HardwareError naming the first `bad` or late one."""
        deadline = time.monotonic() + self._arm_timeout
        while True:
            states = [b.status() for b in self.bridges]
            if all(ok(s) for s in states):
                return
            named = list(zip(self.names, states, strict=True))
            worst = next(((n, s) for n, s in named if bad(s) and not ok(s)), None)
            if worst is None and time.monotonic() >= deadline:
                worst = next((n, s) for n, s in named if not ok(s))
            if worst is not None:
                name, s = worst
                why = s.fault or s.error or (s.config if s.config != "ok" else s.state.lower())
                raise HardwareError(f"{name}: {failure} ({why})")
            self._stop.wait(0.002)

    def disarm(self) -> None:
        """Outputs off on every board (one pass); arm again to resume."""
        with self._lock:
            self._armed = False
        self.clock.set_source(None)
        with self.clock.held():
            for bridge in self.bridges:
                bridge.disarm()

    def estop(self, *, confirm_s: float = 0.0) -> bool:
        """Emergency stop on every board at once, latched until `arm()`. Never raises.

        Waits up to `confirm_s` for every connected board to report its outputs off; returns
        whether they all did.
        """
        with self._lock:
            self._armed = False
            self._estop = True
        self._stop_all()
        if confirm_s <= 0:  # never wait: the E-STOP button's callback returns at once
            return all(estop_confirmed(b.status()) is True for b in self.bridges)
        return not self.unconfirmed(confirm_s=confirm_s)

    def unconfirmed(self, *, confirm_s: float, return_s: float = 0.0) -> tuple[str, ...]:
        """The boards that have not confirmed their outputs off within `confirm_s`, by name.

        A board whose port has vanished gets up to `return_s` to come back and take its E-STOP.
        """
        left = wait_stopped(
            lambda: [b.status() for b in self.bridges],
            confirm_s=confirm_s,
            return_s=return_s,
            sleep=self._stop.wait,
        )
        return tuple(self.names[k] for k in left)

    def _stop_all(self) -> None:
        with contextlib.suppress(Exception):
            self.clock.set_source(None)
        # Not inside clock.held(): an E-STOP must never wait for a pass, and each bridge's
        # estop() only sets a flag and wakes the clock, so they all leave in the next pass.
        by = f"the group ({self._fault})" if self._fault else "the group"
        for bridge in self.bridges:
            with contextlib.suppress(Exception):
                bridge.estop(by=by)

    def _rows(self, inputs_rad: npt.ArrayLike) -> npt.NDArray[np.float64]:
        q = np.asarray(inputs_rad, dtype=float)
        if q.shape != (len(self.bridges), 4):
            raise ValueError(f"command() takes ({len(self.bridges)}, 4) input angles, got shape {q.shape}")
        return q

    def command(self, inputs_rad: npt.ArrayLike) -> bool:
        """Send each bridge its leg's four input angles (rows of an (N, 4) array); returns at once.

        Nothing is sent unless the group is armed and no board has faulted; each bridge clamps
        its own pulses, and every leg's target changes in the same tick. Returns whether the
        command went out.
        """
        q = self._rows(inputs_rad)
        with self._lock:
            if not self._armed:
                return False
        if not np.all(np.isfinite(q)):
            return False  # one leg's bad row must not move the other legs either
        with self.clock.held():
            self._set_rows(q)
        return True

    def _set_rows(self, q: npt.NDArray[np.float64]) -> None:
        for bridge, row in zip(self.bridges, q, strict=True):
            bridge.command(row)

    def play(self, frames: npt.ArrayLike, *, rate_hz: float, stop: threading.Event | None = None) -> int:
        """Play (T, N, 4) input angles, one (N, 4) frame per tick of the body's clock; returns the ticks.

        The clock sets every leg's target at the start of a tick (late ticks skip frames, never
        bunch them; the last frame is always played). Returns once the last frame has been
        confirmed by every board (after slew).

        Raises:
            HardwareError: the group is not armed, stopped during play (its fault, naming the
                leg), or a board did not confirm the last pose.
        """
        q = np.asarray(frames, dtype=float)
        if q.ndim != 3 or q.shape[1:] != (len(self.bridges), 4):
            raise ValueError(f"play() takes (T, {len(self.bridges)}, 4) input angles, got shape {q.shape}")
        if rate_hz != self.rate_hz:
            raise ValueError(f"the body's clock runs at {self.rate_hz:g} Hz, not {rate_hz:g}")
        if not np.all(np.isfinite(q)):
            raise ValueError("play() takes finite input angles only")
        with self._lock:
            armed = self._armed
        if not armed:  # (status() takes the lock itself)
            s = self.status()
            raise HardwareError(f"not armed ({s.fault or s.state.lower()})")
        played = [0]
        done = threading.Event()
        start = [math.nan]

        def source(now: float) -> None:
            with self._lock:
                if not self._armed:
                    return
            if math.isnan(start[0]):
                start[0] = now
            k = min(round((now - start[0]) * self.rate_hz), len(q) - 1)
            self._set_rows(q[k])
            played[0] += 1
            if k == len(q) - 1:
                done.set()

        self.clock.set_source(source)
        try:
            while not done.wait(0.01):
                self._raise_if_stopped(played[0], len(q))
                if stop is not None and stop.is_set():
                    return played[0]
        finally:
            self.clock.set_source(None)
        self._raise_if_stopped(played[0], len(q))
        if not self.settle():
            pairs = zip(self.names, self.bridges, strict=True)
            late = [(n, b.unsettled()) for n, b in pairs if not b.settled()]
            said = ", ".join(n if why is None else f"{n} ({why})" for n, why in late)
            self._fail(f"{said or 'a board'} did not confirm the last pose")
            self._raise_if_stopped(played[0], len(q))
        return played[0]

    def _raise_if_stopped(self, played: int, total: int) -> None:
        s = self.status()
        if s.state != "ARMED":
            raise HardwareError(f"stopped after {played} of {total} ticks: {s.fault or s.state.lower()}")

    def settle(self, *, timeout_s: float = 2.0) -> bool:
        """Wait until every armed board confirms its newest target (slew done); False on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.status().state != "ARMED":
                return False
            if all(b.settled() for b in self.bridges):
                return True
            self._stop.wait(0.01)
        return False

    # ------------------------------------------------------------------ status
    def status(self) -> GroupStatus:
        """A consistent snapshot of the group and each board."""
        boards = tuple(b.status() for b in self.bridges)
        with self._lock:
            armed, estop, fault = self._armed, self._estop, self._fault
        if fault is not None:
            state = "FAULT"
        elif estop:
            state = "ESTOP"
        elif not any(s.connected for s in boards):
            state = "DISCONNECTED"
        elif armed:
            state = "ARMED"
        else:
            state = "DISARMED"
        parts = [state if fault is None else f"FAULT: {fault}"]
        if state != "DISCONNECTED":
            parts += [f"{n}: {s.state}" for n, s in zip(self.names, boards, strict=True)]
        return GroupStatus(
            state=state,
            fault=fault,
            boards=boards,
            names=self.names,
            line=" · ".join(parts),
            ticks=self.clock.ticks,
        )

    def _fail(self, why: str) -> None:
        with self._lock:
            if not self._armed:  # E-STOP or disarm while we looked
                return
            self._armed = False
            self._fault = f"{why}; every board stopped"
        self._stop_all()

    def _monitor(self) -> None:
        while not self._stop.wait(self._period):
            with self._lock:
                armed, trips = self._armed, list(self._trips)
            if not armed:
                continue
            for k, (name, bridge) in enumerate(zip(self.names, self.bridges, strict=True)):
                why = trouble(bridge.status(), watchdog_trips=trips[k], miss_limit=self.miss_limit)
                if why is not None:
                    self._fail(f"{name}: {why}")
                    break
