"""What the bridge reports: one frozen snapshot for the GUI and the CLI, and its one-line summary.

States (`BridgeStatus.state`):

| state | meaning |
|---|---|
| DISCONNECTED | no port open |
| HANDSHAKE | port open, waiting for the board to answer the protocol's query; no ARM yet |
| RECONNECTING | the link was lost; the bridge reopens the port and handshakes again |
| DISARMED | the board answered; outputs off until ARM |
| ARMING | ARM sent, the native board has not confirmed yet |
| ACTIVE, HOLD, RELAXED | armed (HOLD and RELAXED: the native board's watchdog) |
| ESTOP | E-STOP latched until ARM |
| FAULT | the sender failed: outputs switched off, nothing more sent until a reconnect; see `fault` |
"""

from __future__ import annotations

import collections
import dataclasses
import statistics
import threading
import time
from typing import TYPE_CHECKING

from app.hardware import maestro
from app.hardware.drivers import PROTOCOLS, Driver
from app.hardware.native import BoardState, Telemetry, seq_after

if TYPE_CHECKING:
    from app.hardware.pulses import Calibration

__all__ = ["OUTPUTS_ON", "BridgeStatus", "Shared", "state_name", "status_line"]

NO_REPLY_WARN_S = 1.0
_RTT_SAMPLES = 16
OUTPUTS_ON = (BoardState.ACTIVE, BoardState.HOLD, BoardState.RELAXED)
"""Native board states that drive the servos."""


@dataclasses.dataclass(frozen=True)
class BridgeStatus:
    """A snapshot of the bridge for the GUI and the CLI."""

    connected: bool
    port: str | None
    protocol: str | None
    state: str
    """See the module docstring."""
    armed: bool
    applied_pulses_us: tuple[float, ...] | None
    """What the board reports it applies (native), else what was last sent; 0 = output off."""
    commanded_pulses_us: tuple[float, ...] | None
    """The newest command after clamping (before slew limiting)."""
    frames_sent: int
    frames_dropped: int
    """Ticks whose frame was held back: the board had not taken the previous frames yet."""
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
    """The board's own words: native INFO's firmware text, the SSC-32's answer to VER."""
    error: str | None = None
    """The last link error (while reconnecting) or why the handshake failed."""
    fault: str | None = None
    """Why the bridge entered FAULT, in one line (None otherwise)."""
    board_errors: int | None = None
    """The Maestro's Get Errors bits seen since connecting, OR-ed (None for other boards)."""
    outputs_on: bool = False
    """The board may be driving servos now (as far as the bridge knows)."""
    unacked_frames: int = 0
    """Target frames written that the board has not confirmed yet (latest-wins keeps this small)."""
    silent_s: float | None = None
    """Seconds since the board last answered (None while not connected)."""
    config: str = "pending"
    """Whether the board took its configuration (CONFIG): `pending`, `ok` or `refused (...)`."""
    missed_ticks_in_a_row: int = 0
    """Ticks in a row whose frame the board could not take (it is not reading)."""
    stopped: str | None = None
    """Why the bridge E-STOPped the board itself (it stopped following, reset, stopped or re-armed
    on its own, came back on a port that had vanished); None otherwise. Cleared by ARM."""
    telemetry: bool = False
    """The protocol reports the pulses the board applies (native TELEM)."""
    follow_checked: int = 0
    """Reports of applied pulses compared with the targets taken since ARM (`health.Follow`)."""
    follow_worst_us: float = 0.0
    """The furthest (µs) a reported applied pulse lay outside the targets taken, since ARM."""
    off_confirmed: bool = False
    """The board answered the newest outputs-off frame (or a later one) with its outputs off:
    native, a TELEM after it; Maestro and SSC-32, the reply to its query (they report no state)."""


def status_line(s: BridgeStatus) -> str:
    """One line for people: where, which state, and whatever needs attention."""
    if s.state == "DISCONNECTED":
        return "disconnected"
    where = f"{s.protocol} on {s.port}"
    if s.state == "FAULT":
        off = "outputs off" if not s.outputs_on else "outputs NOT confirmed off"
        return f"{where}: FAULT ({s.fault}); {off}; disconnect and connect again"
    if s.state == "RECONNECTING":
        return f"{where}: link lost, reconnecting ({s.error})"
    if s.state == "HANDSHAKE":
        return f"{where}: waiting for the board to answer"
    parts = [where, s.state]
    if s.board_state is not None and s.board_state != s.state:
        parts.append(f"board {s.board_state}")
    if s.firmware:
        parts.append(f"firmware {s.firmware!r}")
    parts.append(f"rtt {s.rtt_ms:.1f} ms" if s.rtt_ms is not None else "no reply yet")
    parts.append(f"{s.rate_hz:g} Hz, sent {s.frames_sent}, dropped {s.frames_dropped}")
    if s.board_errors:
        names = ", ".join(maestro.error_names(s.board_errors)) or "unknown"
        parts.append(f"maestro errors {s.board_errors:#06x} ({names})")
    if s.crc_errors:
        parts.append(f"crc errors {s.crc_errors}")
    if s.clamp_hits:
        parts.append(f"clamped {s.clamp_hits}")
    if s.reconnects:
        parts.append(f"reconnects {s.reconnects}")
    if s.warnings:
        parts.append(f"{len(s.warnings)} warning{'s' if len(s.warnings) > 1 else ''}")
    return " · ".join(parts)


def state_name(state: int) -> str:
    """A native board state's name (`UNKNOWN(n)` for a value the protocol does not define)."""
    try:
        return BoardState(state).name
    except ValueError:
        return f"UNKNOWN({state})"


class Shared:
    """The bridge's mutable state, shared by the callers' threads and the sender thread.

    Every attribute is read and written with `lock` held. The façade writes the user's intent
    (target, arm, e-stop); the sender writes what happened on the link; `snapshot()` turns both
    into a `BridgeStatus`.
    """

    def __init__(self, *, rate_hz: float, cal: Calibration | None, cal_error: str | None) -> None:
        self.lock = threading.Lock()
        self.rate_hz = rate_hz
        self.cal = cal
        """The calibration in force (None: the leg file's limits no board takes, see cal_error)."""
        self.cal_error = cal_error
        self.reconfigure = False
        self.driver: Driver | None = None
        self.port: str | None = None
        self.protocol: str | None = None
        self.baud = 115200
        self.target_us: tuple[float, ...] | None = None
        self.armed = self.estop = self.arm_pending = self.off_pending = False
        self.gated = False
        """Armed, but no target leaves yet (a body waits until every board is armed)."""
        self.arm_token: int | None = None
        self.config = "pending"
        """Whether the board took its configuration: `pending`, `ok` or `refused (...)`."""
        self.connected = self.link_up = self.ready = False
        self.fault: str | None = None
        self.fault_off = True
        self.error: str | None = None
        self.sticky: list[str] = []
        self.stopped: str | None = None
        """Why the sender E-STOPped the board itself (see `BridgeStatus.stopped`)."""
        self.follow_checked = 0
        self.follow_worst_q = 0.0
        self.off_token: int | None = None
        """The newest outputs-off frame sent on this link (its token)."""
        self.off_confirmed = False
        """The board answered that frame, or a later one, with its outputs off."""
        self.positions_pending = False
        """A Maestro's Get Position is to be sent (see `Bridge.settled`)."""
        self.positions_asked: tuple[int, ...] | None = None
        """The pulses sent when the last Get Position was asked."""
        self.positions_q: tuple[int, ...] | None = None
        """The Maestro's answer to it: the pulses it outputs (app order, quarter-µs)."""
        self.reset_counters()

    def reset_counters(self) -> None:
        """Counters and what the board said, as after a fresh connect."""
        self.sent = self.dropped = self.clamp_hits = self.rejected = self.reconnects = 0
        self.missed_run = 0
        """Ticks in a row whose frame the board could not take."""
        self.old_decode_errors = 0
        self.unacked = 0
        self.telem: Telemetry | None = None
        self.firmware: str | None = None
        self.board_errors: int | None = None
        self.sent_q: tuple[int, ...] | None = None
        self.settled_q: tuple[int, ...] | None = None
        self.q_by_token: dict[int, tuple[int, ...]] = {}
        self.rtts: collections.deque[float] = collections.deque(maxlen=_RTT_SAMPLES)
        self.last_rx: float | None = None
        self.last_drop: float | None = None
        self.since = time.monotonic()

    def outputs_may_be_on(self) -> bool:
        """Armed, or the last frame sent or the board's last TELEM had outputs on."""
        on = self.armed or self.sent_q not in (None, (0, 0, 0, 0))
        return on or (self.telem is not None and self.telem.state in OUTPUTS_ON)

    def state(self) -> str:
        """The state name (see the module docstring)."""
        if self.fault is not None:
            return "FAULT"
        if not self.connected:
            return "DISCONNECTED"
        if not self.link_up:
            return "RECONNECTING"
        if not self.ready:
            return "HANDSHAKE"
        if self.estop:
            return "ESTOP"
        if not self.armed:
            return "DISARMED"
        driver, telem = self.driver, self.telem
        if driver is not None and driver.has_telemetry:
            armed_seen = (
                telem is not None
                and self.arm_token is not None
                and seq_after(telem.acked_seq, self.arm_token)
                and not self.arm_pending
            )
            board = None if telem is None else state_name(telem.state)
            return board if armed_seen and board else "ARMING"
        return "ACTIVE"

    def snapshot(self) -> BridgeStatus:
        """A consistent `BridgeStatus`; takes the lock."""
        now = time.monotonic()
        with self.lock:
            driver, telem = self.driver, self.telem
            board_state = None if telem is None else state_name(telem.state)
            state = self.state()
            connected = self.connected and state not in ("RECONNECTING", "FAULT", "HANDSHAKE")
            if driver is not None and driver.has_telemetry and telem is not None:
                applied: tuple[float, ...] | None = tuple(q / 4.0 for q in telem.applied_q)
                outputs_on = telem.state in OUTPUTS_ON
            elif self.sent_q is not None:
                applied = tuple(q / 4.0 for q in self.sent_q)
                outputs_on = any(self.sent_q)
            else:
                applied, outputs_on = None, False
            if state == "FAULT":
                outputs_on = not self.fault_off
            crc = (driver.decode_errors if driver is not None else 0) + self.old_decode_errors
            crc += 0 if telem is None else telem.crc_errors
            protocol = self.protocol
            warnings = list(PROTOCOLS[protocol].warnings) if protocol is not None and self.connected else []
            if state == "RECONNECTING":
                warnings.append(f"link lost ({self.error}); reconnecting, then arm again")
            warnings += self.sticky
            silent = now - (self.last_rx if self.last_rx is not None else self.since) if connected else None
            if silent is not None:
                if silent > NO_REPLY_WARN_S:
                    warnings.append(
                        f"no reply from the board for {silent:.1f} s (check the protocol, baud and cable)"
                    )
                if self.last_drop is not None and now - self.last_drop < 2.0:
                    warnings.append(f"the board is not reading: {self.dropped} frames dropped")
            status = BridgeStatus(
                connected=connected,
                port=self.port,
                protocol=protocol,
                state=state,
                armed=self.armed,
                applied_pulses_us=applied,
                commanded_pulses_us=self.target_us,
                frames_sent=self.sent,
                frames_dropped=self.dropped,
                crc_errors=crc,
                clamp_hits=self.clamp_hits,
                reconnects=self.reconnects,
                rtt_ms=statistics.median(self.rtts) * 1e3 if self.rtts else None,
                warnings=tuple(warnings),
                line="",
                rate_hz=self.rate_hz,
                board_state=board_state,
                rejected_commands=self.rejected,
                board_clamp_hits=0 if telem is None else telem.clamp_hits,
                watchdog_trips=0 if telem is None else telem.watchdog_trips,
                firmware=self.firmware,
                error=self.error,
                fault=self.fault,
                board_errors=self.board_errors,
                outputs_on=outputs_on,
                unacked_frames=self.unacked,
                silent_s=silent,
                config=self.config,
                missed_ticks_in_a_row=self.missed_run,
                stopped=self.stopped,
                telemetry=driver is not None and driver.has_telemetry,
                follow_checked=self.follow_checked,
                follow_worst_us=self.follow_worst_q / 4.0,
                off_confirmed=self.off_confirmed,
            )
        return dataclasses.replace(status, line=status_line(status))
