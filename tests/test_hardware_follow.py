"""Confirmed means observed: `antleg play --serial --arm` against boards that lie, vanish or re-arm.

Each board kind (tests/boards.py: the Python simboard and the firmware's host build) sits behind a
`FaultRelay` that freezes or sticks the applied pulses its TELEM reports, shifts them away from
what it was sent, reports the wrong channel count, vanishes and comes back, or E-STOPs itself
and re-arms. Every case must end with exit status 2 and one line that says why (naming the
channel where one is to blame), never a "played" line, and the board E-STOPped.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from boards import Board

from app.boards.simboard import SimBoard
from app.cli import main
from app.hardware import native
from app.hardware.bridge import Bridge
from app.hardware.health import FOLLOW_TOLERANCE_US, Follow
from app.kinematics import Leg
from app.legfile import default_leg_path
from tests.relay import FaultRelay, after_targets

PLAY = ["play", "circle-xz", "--duration", "3", "--rate", "50"]


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def _board_state(path: str) -> str:
    """The board's own state (its TELEM), through a fresh bridge that neither arms nor stops it."""
    with Bridge(Leg(), rate_hz=50.0) as probe:
        probe.connect(path)
        deadline = time.monotonic() + 10.0
        while (s := probe.status()).board_state is None:
            assert time.monotonic() < deadline
            time.sleep(0.005)
        probe.disconnect(hold=True)
        assert s.board_state is not None
        return s.board_state


@pytest.mark.parametrize("lie", ["freeze", "stick", "offset"])
def test_a_board_whose_outputs_stop_following_is_estopped(
    native_board: Board, lie: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with FaultRelay(native_board.path, stick_channel=2) as relay:
        injector = after_targets(relay, lambda: relay.fault(lie))
        code = main([*PLAY, "--serial", relay.path, "--arm"])
        injector.join()
        out, err = capsys.readouterr()
        assert code == 2, (out, err)
        assert "played" not in out
        line = _one_line(err)
        assert "the board stopped following: its applied pulse on channel" in line, line
        if lie == "stick":
            assert "channel 3 reads" in line, line  # the stuck one, in the leg's numbering
        assert "the board confirmed its E-STOP" in line, line
        # The last frame the host sent was the E-STOP (keep-alives aside), and the board took it.
        sent = [t for _, t in relay.host_types() if t != native.MsgType.PING]
        assert sent[-1] == native.MsgType.ESTOP, sent[-5:]
        relay.heal()
        assert _board_state(relay.path) == "ESTOP"


@pytest.mark.parametrize("channels", [0, 2, 3, 5, 8, 255])
def test_a_board_with_the_wrong_channel_count_is_refused_at_connect(
    native_board: Board, channels: int, capsys: pytest.CaptureFixture[str]
) -> None:
    with FaultRelay(native_board.path, channels=channels) as relay:
        relay.fault("channels")
        code = main([*PLAY, "--serial", relay.path, "--arm"])
        out, err = capsys.readouterr()
        assert code == 2, (out, err)
        line = _one_line(err)
        assert f"the board reports {channels} channels" in line and "cannot carry this leg" in line, line
        sent = {t for _, t in relay.host_types()}
        assert sent <= {native.MsgType.GET_INFO, native.MsgType.PING}, sent  # no CONFIG, no ARM, no target


def test_a_port_that_comes_back_is_estopped_before_anything_else(
    native_board: Board, capsys: pytest.CaptureFixture[str]
) -> None:
    with FaultRelay(native_board.path, away_s=0.4) as relay:
        injector = after_targets(relay, lambda: relay.fault("vanish"))
        code = main([*PLAY, "--serial", relay.path, "--arm"])
        injector.join()
        out, err = capsys.readouterr()
        assert code == 2, (out, err)
        line = _one_line(err)
        assert "link lost" in line and "the board confirmed its E-STOP" in line, line
        assert relay.returned_at is not None
        after = [t for when, t in relay.host_types() if when >= relay.returned_at]
        assert after and after[0] == native.MsgType.ESTOP, after[:5]
        assert native.MsgType.SET_TARGETS not in after and native.MsgType.ARM not in after
        assert _board_state(relay.path) == "ESTOP"


def test_a_board_that_rearms_itself_is_stopped_again(
    native_board: Board, capsys: pytest.CaptureFixture[str]
) -> None:
    with FaultRelay(native_board.path) as relay:
        injector = after_targets(relay, lambda: relay.fault("rearm"))
        code = main([*PLAY, "--serial", relay.path, "--arm"])
        injector.join()
        out, err = capsys.readouterr()
        assert code == 2, (out, err)
        line = _one_line(err)
        assert "stopped on its own" in line and "the board confirmed its E-STOP" in line, line
        # It did re-arm itself (an ACTIVE report after the host's first E-STOP), and was stopped again.
        telem = [
            (t, native.Telemetry.decode(f.body).state)
            for t, f in relay.board_frames
            if f.type == native.MsgType.TELEM
        ]
        estops = [t for t, ty in relay.host_types() if ty == native.MsgType.ESTOP]
        active_after = [t for t, state in telem if state == native.BoardState.ACTIVE and t > estops[0]]
        assert active_after, "the board never re-armed itself: the test proves nothing"
        assert any(t > active_after[0] for t in estops), "no E-STOP after the board re-armed itself"
        assert _board_state(relay.path) == "ESTOP"


def test_the_success_line_says_what_was_checked(
    native_board: Board, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["play", "circle-xz", "--duration", "0.6", "--serial", native_board.path, "--arm"])
    out, err = capsys.readouterr()
    assert code == 0, (out, err)
    assert (
        "the board reported applying the last pose, and its applied pulses followed the targets it "
        f"took within {FOLLOW_TOLERANCE_US:g} µs" in out
    ), out


def test_the_rule_lets_a_lagging_board_through_and_names_a_stuck_channel() -> None:
    follow = Follow(tolerance_us=10.0, lag_s=0.1, limit_s=0.3, reports=5)
    follow.start(0.0, (6000, 6000, 6000, 6000))
    t, q = 0.0, 6000
    # A board one PWM frame behind a ramp of 80 µs per 20 ms follows.
    for _ in range(100):
        t += 0.02
        applied = (q,) * 4
        q += 320
        assert follow.report(t, (q,) * 4, applied) is None
    # Channel 2 stops while the others go on: a fault, once it lasted 0.3 s over 5 reports.
    stuck = q
    verdicts = []
    for _ in range(30):
        t += 0.02
        applied = (q, stuck, q, q)
        q += 40
        verdicts.append(follow.report(t, (q,) * 4, applied))
    first = next(k for k, v in enumerate(verdicts) if v is not None)
    assert "channel 2 reads" in (verdicts[first] or "")
    assert first >= 5


def test_a_board_armed_again_at_the_pose_it_held_follows(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Armed while it still holds an earlier run's last pose (about 240 µs from home): no false alarm.

    At 200 µs/s the board would lag the bridge's targets for about 0.6 s were the bridge to start
    from home: the bridge starts where the board reports its outputs resumed, so nothing lags.
    """
    leg = tmp_path / "slow.toml"
    leg.write_text(default_leg_path().read_text().replace("slew_us_per_s = 4000.0", "slew_us_per_s = 200.0"))
    with SimBoard("native") as board:
        first = ["play", "--leg", str(leg), "circle-xz", "--duration", "0.5", "--serial", board.path]
        assert main([*first, "--arm", "--failsafe", "hold"]) == 0
        held = board.snapshot()
        assert held.state in ("ACTIVE", "HOLD") and all(held.applied_us)
        again = ["play", "--leg", str(leg), "line-z", "--duration", "0.5", "--serial", board.path, "--arm"]
        code = main(again)
        out, err = capsys.readouterr()
        assert code == 0, (out, err)
        assert "its applied pulses followed the targets it took within 10 µs" in out, out
