"""When a board can no longer be trusted to follow: one rule for a leg's play and for a body.

`trouble` looks at one bridge's status and names, in one line, the first reason to stop:
a FAULT, a lost link, a board the bridge stopped itself (its applied pulses stopped following,
a reset, its own E-STOP, a re-arm nobody asked for), a refused CONFIG, watchdog trips counted
by the board since arming, silence for `SILENT_LIMIT_S`, or frames it could not take on
`miss_limit` ticks in a row. `antleg play --serial` stops on it; a `BoardGroup` stops every
board on it.

`Follow` is the rule for a board that reports the pulses it applies (native TELEM): every
report is compared, per channel, with the targets the board had acknowledged taking in the
last `FOLLOW_LAG_S` (the next PWM frame and the board's own slew, at most the bridge's, move
the output there); an output further than `FOLLOW_TOLERANCE_US` outside that band on
`FOLLOW_REPORTS` reports in a row spanning `FOLLOW_S` is not following: frozen, stuck or
far from what it was sent. The sender checks it on every TELEM and E-STOPs the board itself.

`estop_confirmed` says whether a stopped board has said its outputs are off, `wait_stopped` waits
for every board to say so (giving a vanished port `RETURN_S` to come back and take its E-STOP),
`stop_line` puts the outcome in a few words, and `checked_line` says what a successful run
checked on each protocol, and no more.

Example:
    >>> from app.hardware.bridge import Bridge
    >>> from app.kinematics import Leg
    >>> with Bridge(Leg()) as bridge:
    ...     trouble(bridge.status())
    'the board is DISCONNECTED'
"""

from __future__ import annotations

import collections
import time
from collections.abc import Callable, Sequence

from app.hardware.status import BridgeStatus

__all__ = [
    "FOLLOW_LAG_S",
    "FOLLOW_REPORTS",
    "FOLLOW_S",
    "FOLLOW_TOLERANCE_US",
    "RETURN_S",
    "SILENT_LIMIT_S",
    "STOPPED_S",
    "Follow",
    "checked_line",
    "estop_confirmed",
    "stop_line",
    "trouble",
    "wait_stopped",
]

SILENT_LIMIT_S = 1.0
"""A board that has not answered for this long while armed is not following."""
FOLLOW_TOLERANCE_US = 10.0
"""How far (µs) a reported applied pulse may lie outside the targets the board recently took."""
FOLLOW_LAG_S = 0.1
"""Targets the board took this recently still count: it applies a target at its next 20 ms PWM
frame, reports every 20 ms, and slews no faster than the bridge already does."""
FOLLOW_S = 0.3
"""An output outside the band this long (and on `FOLLOW_REPORTS` reports in a row) is a fault."""
FOLLOW_REPORTS = 5
STOPPED_S = 0.1
"""A stopped board counts as confirmed once it has said its outputs are off for this long (a board
that turns them on again meanwhile is E-STOPped again by its sender)."""
RETURN_S = 2.0
"""After a stop, how long the command line waits for a board whose port vanished to come back
and take its E-STOP before it says the board was left to its own watchdog."""


class Follow:
    """Whether a board's reported applied pulses follow the targets it took; see the module docstring.

    Pulses are quarter-µs in app channel order. `start` once the board has confirmed ARM (with
    the pulses it resumed at), `report` on every TELEM while it is ACTIVE, `stop` when not armed.
    """

    def __init__(
        self,
        *,
        tolerance_us: float = FOLLOW_TOLERANCE_US,
        lag_s: float = FOLLOW_LAG_S,
        limit_s: float = FOLLOW_S,
        reports: int = FOLLOW_REPORTS,
    ) -> None:
        self.tolerance_q = tolerance_us * 4.0
        self.lag_s = lag_s
        self.limit_s = limit_s
        self.reports = reports
        self._taken: collections.deque[tuple[float, tuple[int, ...]]] = collections.deque()
        self._behind: list[tuple[float, int] | None] = []
        self.active = False
        self.checked = 0
        """Reports compared since `start`."""
        self.worst_q = 0.0
        """The furthest a reported pulse lay outside the band since `start` (quarter-µs)."""

    def start(self, now: float, pulses_q: tuple[int, ...]) -> None:
        """The board is armed and applies `pulses_q` (where its outputs resumed)."""
        self._taken.clear()
        self._taken.append((now, tuple(pulses_q)))
        self._behind = [None] * len(pulses_q)
        self.active = True
        self.checked = 0
        self.worst_q = 0.0

    def stop(self) -> None:
        """Not armed: nothing to follow."""
        self.active = False
        self._taken.clear()

    def report(self, now: float, taken_q: tuple[int, ...] | None, applied_q: tuple[int, ...]) -> str | None:
        """One TELEM: the board's newest target (None: none taken yet) and its applied pulses.

        Returns why the board is not following (one line, naming the channel), or None.
        """
        if not self.active:
            return None
        taken = self._taken
        if taken_q is not None and taken_q != taken[-1][1]:
            taken.append((now, tuple(taken_q)))
        # Keep the newest target older than the lag (still in force then) and every newer one.
        while len(taken) > 1 and taken[1][0] <= now - self.lag_s:
            taken.popleft()
        self.checked += 1
        for ch, a in enumerate(applied_q):
            values = [q[ch] for _, q in taken]
            lo, hi = min(values), max(values)
            off = max(lo - a, a - hi, 0)
            self.worst_q = max(self.worst_q, off)
            if off <= self.tolerance_q:
                self._behind[ch] = None
                continue
            since, count = self._behind[ch] or (now, 0)
            self._behind[ch] = (since, count + 1)
            if count + 1 >= self.reports and now - since >= self.limit_s:
                sent = f"{lo / 4:.1f} µs" if lo == hi else f"{lo / 4:.1f}..{hi / 4:.1f} µs"
                return (
                    f"stopped following: its applied pulse on channel {ch + 1} reads {a / 4:.1f} µs, "
                    f"{off / 4:.1f} µs from the {sent} it took, for {now - since:.2f} s (tolerance "
                    f"{self.tolerance_q / 4:g} µs)"
                )
        return None


def estop_confirmed(s: BridgeStatus) -> bool | None:
    """True: the board answered its E-STOP with its outputs off; False: not yet; None: link down."""
    if s.state in ("RECONNECTING", "HANDSHAKE"):
        return None
    if s.state == "FAULT":
        return not s.outputs_on
    if s.state == "DISCONNECTED":
        return True
    return s.off_confirmed and not s.outputs_on


def wait_stopped(
    statuses: Callable[[], Sequence[BridgeStatus]],
    *,
    confirm_s: float,
    return_s: float = 0.0,
    sleep: Callable[[float], object] = time.sleep,
) -> list[int]:
    """Wait until every board has confirmed its outputs off; the indices of those that did not.

    Confirmed is `estop_confirmed` for `STOPPED_S` on end. Boards that answer get `confirm_s`
    (from when their link was, or came back, up); a board whose link is down gets up to
    `return_s` to come back and take its E-STOP (the sender sends it first).
    """
    start = time.monotonic()
    up_since: dict[int, float] | None = None
    off_since: dict[int, float] = {}
    while True:
        now = time.monotonic()
        verdicts = [estop_confirmed(s) for s in statuses()]
        if up_since is None:
            up_since = {k: start for k, v in enumerate(verdicts) if v is not None}
        for k, v in enumerate(verdicts):
            if v is None:
                up_since.pop(k, None)
            else:
                up_since.setdefault(k, now)
            if v is True:
                off_since.setdefault(k, now)
            else:
                off_since.pop(k, None)
        left = [k for k in range(len(verdicts)) if not (k in off_since and now - off_since[k] >= STOPPED_S)]
        given_up = [
            now - start >= return_s if verdicts[k] is None else now - up_since[k] >= confirm_s + STOPPED_S
            for k in left
        ]
        if all(given_up):
            return [k for k in left if verdicts[k] is not True]
        sleep(0.005)


def stop_line(names: Sequence[str], left: Sequence[int], *, return_s: float) -> str:
    """What the E-STOP achieved, in a few words for the end of an error line."""
    if not left:
        return "every board confirmed its E-STOP" if len(names) > 1 else "the board confirmed its E-STOP"
    who = ", ".join(names[k] for k in left)
    return (
        f"E-STOP NOT confirmed by {who} (no answer, or its port did not come back within "
        f"{return_s:g} s: only its own watchdog stops it)"
    )


def checked_line(statuses: Sequence[BridgeStatus]) -> str:
    """What a successful run checked, and no more: it depends on what each protocol reports."""
    tele = [s for s in statuses if s.telemetry]
    parts = []
    if tele:
        reports = sum(s.follow_checked for s in tele)
        worst = max(s.follow_worst_us for s in tele)
        who = "every board" if len(statuses) > 1 else "the board"
        parts.append(
            f"{who} reported applying the last pose, and its applied pulses followed the targets it "
            f"took within {FOLLOW_TOLERANCE_US:g} µs ({reports} reports, furthest {worst:.1f} µs outside)"
        )
    others = sorted({s.protocol for s in statuses if not s.telemetry and s.protocol})
    for name in others:
        if name == "maestro":
            parts.append(
                "the maestro answered every frame (Get Errors) and reported outputting the last pose "
                "(Get Position); it reports nothing while moving, so following was not checked"
            )
        else:
            parts.append(
                f"the {name} answered the last pose's Q (it reports no applied pulses, so they were "
                "not checked)"
            )
    return "; ".join(parts) or "nothing was reported"


def trouble(
    s: BridgeStatus,
    *,
    watchdog_trips: int | None = None,
    miss_limit: int | None = None,
    silent_limit_s: float = SILENT_LIMIT_S,
) -> str | None:
    """Why an armed board cannot be trusted to follow (one line), or None while it is fine.

    Args:
        s: the bridge's status.
        watchdog_trips: the board's count when it was armed (None: not checked).
        miss_limit: ticks in a row without a frame taken that make a fault (None: not checked).
        silent_limit_s: longest silence.
    """
    if s.state == "FAULT":
        return f"bridge FAULT: {s.fault}"
    if s.state == "RECONNECTING":
        return f"link lost: {s.error}"
    if s.stopped is not None:
        return f"the board {s.stopped}; E-STOPped: arm again to resume"
    if s.config.startswith("refused"):
        return f"the board {s.config.replace('refused', 'refused CONFIG')}: its own limits are not ours"
    if watchdog_trips is not None and s.watchdog_trips > watchdog_trips:
        return (
            f"the board's watchdog tripped {s.watchdog_trips - watchdog_trips} time(s) "
            "(it went without frames and held or let go of the pose)"
        )
    if s.silent_s is not None and s.silent_s > silent_limit_s and s.state != "HANDSHAKE":
        return f"no answer from the board for {s.silent_s:.1f} s"
    if miss_limit is not None and s.missed_ticks_in_a_row >= miss_limit:
        return f"the board took no frame for {s.missed_ticks_in_a_row} ticks in a row (it is not reading)"
    if not s.armed:
        return next((w for w in s.warnings if "on its own" in w), f"the board is {s.state}")
    return None
