"""Whatever stops one leg stops the body: `antleg hexapod play --arm` against faults on real ptys.

Six simulated native boards (and one shared Maestro, one shared SSC-32), each behind a
`FaultRelay` that kills, stalls, mutes or garbles its link, drops ARM, refuses CONFIG, or
resets the board mid-walk. Every case must end with exit status 2 and one line naming the
leg, never a "played" line; every board E-STOPped (within 50 ms of each other); no pulse at
any board outside its channel's limits; no target at any board before every board was armed.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from app.boards.simboard import SimBoard
from app.cli import main
from app.hardware import native
from app.hexapod.robot import Robot
from app.hexapod.robotfile import default_robot_path
from tests.relay import FaultRelay, after_targets

FAULTY = 2
"""The leg whose link misbehaves."""
ROBOT = Robot.default()
LEG = ROBOT.legs[0]


def _play(args: list[str], capsys) -> tuple[int, str, str]:
    code = main(["hexapod", "play", "--duration", "4", *args])
    out, err = capsys.readouterr()
    return code, out, err


@contextlib.contextmanager
def six_native() -> Iterator[tuple[list[SimBoard], list[FaultRelay]]]:
    boards = [SimBoard("native") for _ in range(6)]
    for b in boards:
        b.start()
    relays = [FaultRelay(b.path) for b in boards]
    try:
        yield boards, relays
    finally:
        for r in relays:
            r.close()
        for b in boards:
            b.stop()


def _assert_pulses_inside_limits(boards: list[SimBoard]) -> None:
    for b in boards:
        q = np.array(b.received_q, dtype=float).reshape(-1, 4) / 4.0
        if len(q):
            assert np.all((q >= LEG.pulse_min_us - 1e-9) & (q <= LEG.pulse_max_us + 1e-9))


def _assert_no_target_before_all_armed(relays: list[FaultRelay]) -> None:
    """At every board the first SET_TARGETS came after every board had answered its ARM."""
    armed_at = []
    for r in relays:
        arms = [t for t, ty in r.host_types() if ty == native.MsgType.ARM]
        if not arms:
            return  # no board armed: checked by the caller (no target may have left at all)
        answers = [t for t, _ in r.board_types() if t >= arms[0]]
        armed_at.append(answers[0] if answers else np.inf)
    firsts = [
        next((t for t, ty in r.host_types() if ty == native.MsgType.SET_TARGETS), np.inf) for r in relays
    ]
    assert min(firsts) >= max(armed_at)


def _estop_times(relays: list[FaultRelay], since: float) -> list[float]:
    deadline = time.monotonic() + 1.0  # the relays' own threads may not have read the last bytes yet
    while time.monotonic() < deadline and not all(
        any(ty == native.MsgType.ESTOP and t >= since for t, ty in r.host_types()) for r in relays
    ):
        time.sleep(0.01)
    return [
        next((t for t, ty in r.host_types() if ty == native.MsgType.ESTOP and t >= since), np.inf)
        for r in relays
    ]


@pytest.mark.parametrize("fault", ["kill", "stall", "mute", "garble", "reset"])
def test_a_fault_mid_walk_stops_every_native_board(fault: str, capsys) -> None:
    with six_native() as (boards, relays):
        faulted = [np.inf]

        def act() -> None:
            faulted[0] = time.monotonic()
            if fault == "reset":
                boards[FAULTY].boot()  # the board resets: DISARMED, outputs off
            else:
                relays[FAULTY].fault(fault)

        injector = after_targets(relays[FAULTY], act)
        ports = [a for r in relays for a in ("--serial", r.path)]
        code, out, err = _play([*ports, "--arm"], capsys)
        injector.join()
        assert code == 2, (out, err)
        assert "played" not in out
        assert err.count("\n") == 1 and ROBOT.names[FAULTY] in err, err
        healthy = [k for k in range(6) if k != FAULTY]
        stops = _estop_times([relays[k] for k in healthy], faulted[0])
        assert all(np.isfinite(stops)), f"a healthy board got no E-STOP: {stops}"
        assert max(stops) - min(stops) < 0.050
        for k in healthy:
            assert boards[k].snapshot().state == "ESTOP"
        if fault == "reset":  # the board that came back from its reset was stopped too
            assert boards[FAULTY].snapshot().state == "ESTOP"
            assert "every board confirmed its E-STOP" in err, err
        if fault == "kill":  # it never came back: said so, not claimed stopped
            assert f"E-STOP NOT confirmed by {ROBOT.names[FAULTY]}" in err, err
        if fault == "stall":
            relays[FAULTY].heal()  # what the host sent meanwhile reaches the board: its E-STOP too
            boards[FAULTY].wait_for(lambda s: s.state == "ESTOP", 5.0)
        elif fault in ("mute", "garble"):
            assert boards[FAULTY].snapshot().state == "ESTOP"
        _assert_pulses_inside_limits(boards)
        _assert_no_target_before_all_armed(relays)


WHY = {
    "freeze": "the board stopped following: its applied pulse on channel",
    "stick": "the board stopped following: its applied pulse on channel 2 reads",
    "offset": "the board stopped following: its applied pulse on channel",
    "rearm": "the board stopped on its own",
    "vanish": "link lost",
}


@pytest.mark.parametrize("fault", sorted(WHY))
def test_a_lying_returning_or_rearming_board_stops_the_body(fault: str, capsys) -> None:
    """Outputs that stop following, a port that vanishes and returns, a self re-arm: all stopped."""
    with six_native() as (boards, relays):
        relay = relays[FAULTY]
        relay.stick_channel, relay.away_s = 1, 0.4
        faulted = [np.inf]

        def act() -> None:
            faulted[0] = time.monotonic()
            relay.fault(fault)

        injector = after_targets(relay, act)
        ports = [a for r in relays for a in ("--serial", r.path)]
        code, out, err = _play([*ports, "--arm"], capsys)
        injector.join()
        assert code == 2, (out, err)
        assert "played" not in out
        assert err.count("\n") == 1 and f"{ROBOT.names[FAULTY]}: {WHY[fault]}" in err, err
        assert "every board confirmed its E-STOP" in err, err
        stops = _estop_times([r for k, r in enumerate(relays) if k != FAULTY], faulted[0])
        assert all(np.isfinite(stops)) and max(stops) - min(stops) < 0.050, stops
        for b in boards:  # the lying, returning or re-arming one too
            assert b.snapshot().state == "ESTOP", b.snapshot()
        if fault == "vanish":
            assert relay.returned_at is not None
            after = [t for when, t in relay.host_types() if when >= relay.returned_at]
            assert after and after[0] == native.MsgType.ESTOP, after[:5]
            assert native.MsgType.SET_TARGETS not in after and native.MsgType.ARM not in after
        if fault == "rearm":
            estops = [t for t, ty in relay.host_types() if ty == native.MsgType.ESTOP]
            active = [
                t
                for t, f in relay.board_frames
                if f.type == native.MsgType.TELEM
                and native.Telemetry.decode(f.body).state == native.BoardState.ACTIVE
                and t > estops[0]
            ]
            assert active, "the board never re-armed itself: the test proves nothing"
            assert any(t > active[0] for t in estops), "no E-STOP after the board re-armed itself"
        _assert_pulses_inside_limits(boards)
        _assert_no_target_before_all_armed(relays)


def test_a_board_with_the_wrong_channel_count_is_refused_before_anything_moves(capsys) -> None:
    with six_native() as (boards, relays):
        relays[FAULTY].fault("channels")
        ports = [a for r in relays for a in ("--serial", r.path)]
        for channels in (0, 2, 3, 5, 8, 255):
            relays[FAULTY].channels = channels
            code, out, err = _play([*ports, "--arm", "--duration", "0.2"], capsys)
            assert code == 2, (channels, out, err)
            assert err.count("\n") == 1 and ROBOT.names[FAULTY] in err, err
            assert f"the board reports {channels} channels" in err and "cannot carry this leg" in err, err
            for r in relays:  # no board was armed or sent a target
                sent = {ty for _, ty in r.host_types()}
                assert native.MsgType.ARM not in sent and native.MsgType.SET_TARGETS not in sent, sent
            for b in boards:
                assert b.snapshot().applied_us == (0.0,) * 4


@pytest.mark.parametrize("fault", ["drop_arm", "refuse_config"])
def test_a_board_that_is_not_armed_or_configured_moves_nothing(fault: str, capsys) -> None:
    with six_native() as (boards, relays):
        relays[FAULTY].fault(fault)
        ports = [a for r in relays for a in ("--serial", r.path)]
        code, out, err = _play([*ports, "--arm"], capsys)
        assert code == 2, (out, err)
        assert "played" not in out
        assert err.count("\n") == 1 and ROBOT.names[FAULTY] in err, err
        expected = "did not report armed" if fault == "drop_arm" else "did not take its CONFIG"
        assert expected in err, err
        for r in relays:  # no target ever left for any board
            assert native.MsgType.SET_TARGETS not in [ty for _, ty in r.host_types()]
        if fault == "refuse_config":  # nothing was armed at all
            assert all(native.MsgType.ARM not in [ty for _, ty in r.host_types()] for r in relays)
        for b in boards:
            assert b.snapshot().state in ("ESTOP", "DISARMED")
            assert b.snapshot().applied_us == (0.0,) * 4


def _shared_robot(tmp_path: Path, protocol: str, port: str) -> Path:
    text = default_robot_path().read_text()
    text = text.replace('protocol = "native"', f'protocol = "{protocol}"', 1)
    text = text.replace('port = ""', f'port = "{port}"', 1)
    legs = text.split("[[leg]]")
    text = legs[0] + "".join(f"[[leg]]\nchannel_offset = {4 * k}{body}" for k, body in enumerate(legs[1:]))
    path = tmp_path / f"{protocol}_robot.toml"
    path.write_text(text)
    return path


def _outputs(board: SimBoard) -> list[int]:
    with board._lock:
        return list(board.targets_q[:24])


@pytest.mark.parametrize("protocol", ["maestro", "ssc32"])
@pytest.mark.parametrize("fault", ["kill", "stall", "mute", "garble"])
def test_a_fault_on_one_shared_board_stops_the_body(
    tmp_path: Path, protocol: str, fault: str, capsys
) -> None:
    board = SimBoard(protocol)
    board.start()
    relay = FaultRelay(board.path, protocol)
    try:
        robot = _shared_robot(tmp_path, protocol, relay.path)

        def act() -> None:
            relay.fault(fault)

        seen: list[list[int]] = []

        def inject() -> None:
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and not any(_outputs(board)):
                time.sleep(0.005)
            walking = time.monotonic()
            while time.monotonic() < walking + 0.2:
                seen.append(_outputs(board))
                time.sleep(0.005)
            act()
            for _ in range(100):
                seen.append(_outputs(board))
                time.sleep(0.005)

        injector = threading.Thread(target=inject, daemon=True)
        injector.start()
        code, out, err = _play(["--robot", str(robot), "--arm"], capsys)
        injector.join()
        assert code == 2, (out, err)
        assert "played" not in out and err.count("\n") == 1, (out, err)
        if fault == "stall":
            relay.heal()
        if fault != "kill":  # the outputs-off command reached the board (queued while stalled)
            deadline = time.monotonic() + 5.0
            while any(_outputs(board)) and time.monotonic() < deadline:
                time.sleep(0.01)
            assert not any(_outputs(board)), _outputs(board)
        # Every one of the 24 channels inside its own leg's limits whenever it was on.
        lo, hi = np.tile(LEG.pulse_min_us, 6), np.tile(LEG.pulse_max_us, 6)
        us = np.array(seen, dtype=float) / 4.0
        assert len(us) > 20 and np.any(us > 0)
        on = us > 0
        step = 1.0 if protocol == "ssc32" else 0.25
        assert np.all(((us >= lo - step) & (us <= hi + step)) | ~on)
    finally:
        relay.close()
        board.stop()
