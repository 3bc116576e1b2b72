"""`antleg play --serial` against boards on real ptys: report, arm only on --arm, hold at the end.

The native board is checked on the wire (a fresh bridge reads its TELEM); each failure while
playing (no answer, lost link, bridge FAULT) is exit 2 with one line; Ctrl-C is E-STOP, exit 130.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from boards import Board

from app.boards.simboard import SimBoard
from app.cli import main
from app.hardware.bridge import Bridge, BridgeStatus
from app.hardware.drivers import NativeDriver
from app.kinematics import Leg

ANTLEG = str(Path(sys.executable).with_name("antleg"))
PLAY = ["play", "circle-xz", "--duration", "0.6", "--rate", "50"]


def board_says(path: str) -> BridgeStatus:
    """The native board's own report (TELEM), through a fresh bridge that does not arm."""
    with Bridge(Leg(), rate_hz=50.0) as probe:
        probe.connect(path)
        deadline = time.monotonic() + 10.0
        while (s := probe.status()).board_state is None:
            assert time.monotonic() < deadline
            time.sleep(0.005)
        probe.disconnect(hold=True)
        return s


def wait_for_board_line(proc: subprocess.Popen[str]) -> None:
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("board: native"):
            return
    raise AssertionError(f"no board line; stderr: {proc.stderr.read() if proc.stderr else ''}")


def playing_on(path: str) -> subprocess.Popen[str]:
    """`antleg play … --loop --serial PATH --arm` in a process, once it has reported the board."""
    proc = subprocess.Popen(
        [ANTLEG, *PLAY, "--loop", "--serial", path, "--arm"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_for_board_line(proc)
    except BaseException:
        proc.kill()
        raise
    return proc


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, f"expected one line, got {err!r}"
    assert "Traceback" not in err
    return lines[0]


def test_without_arm_it_reports_and_moves_nothing(
    native_board: Board, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([*PLAY, "--serial", native_board.path]) == 0
    out = capsys.readouterr().out
    assert "board: native on" in out and "firmware" in out and "not armed" in out
    s = board_says(native_board.path)
    assert s.board_state == "DISARMED" and s.applied_pulses_us == (0.0,) * 4


def test_arm_plays_then_holds_the_last_pose(native_board: Board, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*PLAY, "--serial", native_board.path, "--arm", "--failsafe", "hold"]) == 0
    out = capsys.readouterr().out
    assert "frames sent" in out and "holding the last pose" in out and "failsafe acts (hold)" in out
    s = board_says(native_board.path)
    # Not E-STOPped: still driving the servos (the watchdog may already have moved it to HOLD).
    assert s.board_state in ("ACTIVE", "HOLD") and all(p > 0 for p in s.applied_pulses_us)


@pytest.mark.parametrize("board_protocol", ["maestro", "ssc32"])
def test_a_board_that_does_not_answer_is_exit_2(
    board_protocol: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with SimBoard(board_protocol) as board:
        assert main([*PLAY, "--serial", board.path, "--arm"]) == 2
        line = one_line(capsys.readouterr().err)
        assert "no answer" in line and "--protocol" in line
        assert board.received_q == [] and board.snapshot().applied_us == (0.0,) * 4


def test_arm_needs_serial(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*PLAY, "--arm"]) == 2
    assert "--arm needs --serial" in one_line(capsys.readouterr().err)


def test_other_protocols_play_and_hold(capsys: pytest.CaptureFixture[str]) -> None:
    with SimBoard("maestro") as board:
        assert main([*PLAY, "--serial", board.path, "--protocol", "maestro", "--arm"]) == 0
        out = capsys.readouterr().out
        assert "keeps the last pulses" in out
        assert "reported outputting the last pose (Get Position)" in out and "was not checked" in out
        assert all(board.snapshot().applied_us), "a Maestro went limp at the end of play"


def test_a_maestro_that_does_not_output_the_last_pose_is_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    """Its own limits (set in its settings, out of the app's reach) clamp the pose: Get Position says so."""
    with SimBoard("maestro", limits_us=(1300.0, 1700.0)) as board:
        assert main([*PLAY, "--serial", board.path, "--protocol", "maestro", "--arm"]) == 2
        out, err = capsys.readouterr()
        line = one_line(err)
        assert "played" not in out
        assert "did not confirm the last pose" in line and "(Get Position), not the" in line, line
        assert "the board confirmed its E-STOP" in line and not any(board.snapshot().applied_us)


def test_fault_during_play_is_exit_2(
    native_board: Board, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"n": 0}
    original = NativeDriver.targets

    def breaks_later(self: NativeDriver, pulses_q: tuple[int, int, int, int]):
        calls["n"] += 1
        if calls["n"] > 10:
            raise OverflowError("encoder broke")
        return original(self, pulses_q)

    monkeypatch.setattr(NativeDriver, "targets", breaks_later)
    assert main([*PLAY, "--duration", "3", "--serial", native_board.path, "--arm"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "bridge FAULT: encode: OverflowError: encoder broke" in line
    monkeypatch.undo()
    assert board_says(native_board.path).board_state == "ESTOP"


def test_link_lost_during_play_is_exit_2(native_board: Board) -> None:
    proc = playing_on(native_board.path)
    try:
        time.sleep(0.5)
        native_board.unplug()
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 2
        assert "link lost" in one_line(err)
    finally:
        proc.kill()
        native_board.replug()


@pytest.mark.parametrize("stall_s", [1.8, 4.0])
def test_a_board_that_stalls_during_play_is_exit_2(native_board: Board, stall_s: float) -> None:
    """A board that stops answering mid-play (and whose watchdog then lets go) is not a success."""
    proc = playing_on(native_board.path)
    try:
        time.sleep(0.5)
        native_board.stall()
        time.sleep(stall_s)
        native_board.resume()
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 2, err
        line = one_line(err)
        assert "no answer from the board" in line or "watchdog tripped" in line, line
    finally:
        proc.kill()


def test_ctrl_c_is_estop_and_exit_130(native_board: Board) -> None:
    proc = playing_on(native_board.path)
    try:
        time.sleep(0.8)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 130
        assert "E-STOP" in one_line(err)
    finally:
        proc.kill()
    s = board_says(native_board.path)
    assert s.board_state == "ESTOP" and s.applied_pulses_us == (0.0,) * 4


def test_a_board_that_stops_on_its_own_is_exit_2() -> None:
    with SimBoard("native") as board:
        proc = playing_on(board.path)
        try:
            board.wait_for(lambda s: s.frames.get("SET_TARGETS", 0) > 10)
            board.boot()  # a brown-out: the board restarts DISARMED, the link stays up
            _, err = proc.communicate(timeout=30)
            assert proc.returncode == 2
            line = one_line(err)
            assert "stopped on its own" in line and "arm again" in line
            assert "the board confirmed its E-STOP" in line
            # The board that came back from its reset is stopped, not left to itself.
            assert board.snapshot().state == "ESTOP"
        finally:
            proc.kill()
