"""A link that stalls, mutes or goes deaf under an armed single leg (the leg app's bridge).

Each board kind (tests/boards.py) sits behind a `FaultRelay`; the bridge slews a far move at
500 µs/s (10 µs a tick at 50 Hz) when the fault starts. What every case must show:

- a stall (nothing relayed either way, then everything at once): the queued frames the board
  finds are each at most one slew step from the last target it confirmed, never several (it
  applies the newest of a burst);
- mute (the board's answers lost): the bridge E-STOPs the board within `SILENT_LIMIT_S` of its
  last answer, before its watchdog's failsafe (HOLD + relax) can act;
- deaf (the host's bytes lost): the board's failsafe acts (RELAXED) and the bridge, told so by
  its TELEM, E-STOPs it: once the link heals the outputs stay off, never driven again.
"""

from __future__ import annotations

import time

import numpy as np
from boards import Board

from app.hardware import native
from app.hardware.bridge import Bridge, BridgeStatus
from app.hardware.health import SILENT_LIMIT_S
from app.kinematics import Leg
from tests.relay import FaultRelay

SLEW_US_PER_S = 500.0
RATE_HZ = 50.0
STEP_Q = round(SLEW_US_PER_S / RATE_HZ * 4)
"""One tick's slew step in quarter-µs."""
FAR = np.radians([25.0, 0.0, 0.0, 0.0])
"""About 280 µs from neutral on channel 1: half a second of slewing."""


def _wait(predicate, what: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, what
        time.sleep(0.01)


def _slewing(relay: FaultRelay) -> Bridge:
    """A bridge through `relay`, armed at neutral and slewing toward `FAR` (the caller closes it)."""
    bridge = Bridge(Leg(), rate_hz=RATE_HZ, slew_us_per_s=SLEW_US_PER_S)
    bridge.connect(relay.path)
    _wait(lambda: bridge.status().state == "DISARMED", "the handshake")
    bridge.arm()
    bridge.command(np.zeros(4))
    _wait(lambda: bridge.status().state == "ACTIVE" and bridge.settled(), "armed at neutral")
    bridge.command(FAR)
    time.sleep(0.2)  # a few steps into the move
    return bridge


def _telems(relay: FaultRelay, since: float = 0.0) -> list[tuple[float, native.Telemetry]]:
    return [
        (t, native.Telemetry.decode(f.body))
        for t, f in list(relay.board_frames)
        if f.type == native.MsgType.TELEM and t >= since
    ]


def test_a_stalled_link_never_holds_more_than_one_step_beyond_what_the_board_confirmed(
    native_board: Board,
) -> None:
    with FaultRelay(native_board.path) as relay:
        bridge = _slewing(relay)
        try:
            relay.fault("stall")
            time.sleep(0.6)  # past the board's 250 ms hold: it holds the pose meanwhile
            relay.heal()
            _wait(lambda: bridge.settled() and bridge.status().state == "ACTIVE", "the move to finish")
        finally:
            bridge.close()
        targets = {
            f.seq: native.decode_targets(f.body)
            for _, f in relay.host_frames
            if f.type == native.MsgType.SET_TARGETS
        }
        confirmed: tuple[int, ...] | None = None
        answers = iter(_telems(relay))
        pending = next(answers, None)
        worst = 0
        for t, f in relay.host_frames:
            # The newest target the board had confirmed by the time this frame reached the relay.
            while pending is not None and pending[0] <= t:
                acked = pending[1].acked_seq
                confirmed = targets.get(acked, confirmed)
                pending = next(answers, None)
            if f.type == native.MsgType.SET_TARGETS and confirmed is not None:
                sent = native.decode_targets(f.body)
                worst = max(worst, max(abs(a - b) for a, b in zip(sent, confirmed, strict=True)))
        beyond = f"a frame {worst / 4:g} µs beyond the confirmed target (one step: {STEP_Q / 4:g})"
        assert worst <= STEP_Q + 1, beyond


def test_an_armed_board_that_goes_silent_is_estopped_before_its_failsafe(native_board: Board) -> None:
    with FaultRelay(native_board.path) as relay:
        bridge = _slewing(relay)
        try:
            muted = time.monotonic()
            relay.fault("mute")
            _wait(
                lambda: any(m.state == native.BoardState.ESTOP for _, m in _telems(relay, muted)),
                "the board to take an E-STOP while its answers are lost",
                timeout=SILENT_LIMIT_S + 1.0,
            )
            relay.heal()
            _wait(lambda: bridge.status().board_state == "ESTOP", "the bridge to hear the board again")
            status = bridge.status()
        finally:
            bridge.close()
        assert "no answer from the board" in (status.stopped or ""), status
        assert not any(m.state == native.BoardState.RELAXED for _, m in _telems(relay, muted))


def _stopped_through(
    relay: FaultRelay, mode: str, *, heal_after_s: float = 0.0
) -> tuple[BridgeStatus, float]:
    """Slewing, then `mode` until the bridge has stopped the board (and `heal_after_s` since the
    fault began), then healed until the board reports its E-STOP: the bridge's status and when
    the fault began."""
    bridge = _slewing(relay)
    try:
        began = time.monotonic()
        relay.fault(mode)
        _wait(lambda: bridge.status().state == "ESTOP", f"the bridge to stop the board ({mode})", 5.0)
        time.sleep(max(0.0, heal_after_s - (time.monotonic() - began)))
        relay.heal()
        _wait(lambda: bridge.status().board_state == "ESTOP", "the board to take the E-STOP")
        time.sleep(0.3)
        return bridge.status(), began
    finally:
        bridge.close()


def _never_driven_once_off(relay: FaultRelay, since: float) -> None:
    """From the first report with every output off (the failsafe's) on, no output is on again."""
    seen = [m for _, m in _telems(relay, since)]
    off = next(i for i, m in enumerate(seen) if not any(m.applied_q))
    driven = [(native.BoardState(m.state).name, m.applied_q) for m in seen[off:] if any(m.applied_q)]
    assert driven == [], driven[:5]


def test_a_board_whose_failsafe_acted_is_never_driven_again(native_board: Board) -> None:
    with FaultRelay(native_board.path) as relay:
        status, began = _stopped_through(relay, "deaf")
        assert "watchdog tripped" in (status.stopped or ""), status
        assert any(m.state == native.BoardState.RELAXED for _, m in _telems(relay, began))
        _never_driven_once_off(relay, began)


def test_a_long_stall_ends_in_estop_and_the_board_is_never_driven_again(native_board: Board) -> None:
    with FaultRelay(native_board.path) as relay:
        # Healed past HOLD + relax: the failsafe has acted, and the board's answers queued
        # meanwhile arrive with the new ones.
        status, began = _stopped_through(relay, "stall", heal_after_s=2.5)
        assert "no answer from the board" in (status.stopped or ""), status
        _never_driven_once_off(relay, began)
