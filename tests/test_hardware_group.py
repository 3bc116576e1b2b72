"""Six boards as one body: six simulated boards on six real ptys, one bridge each, one group.

Nothing moves before ARM; E-STOP stops all; unplugging one board stops all and latches FAULT;
no pulse leaves any bridge outside its own leg file's limits, however wild the commands.
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.boards.simboard import SimBoard
from app.hardware import HardwareError
from app.hardware.group import BoardGroup
from app.hardware.sharedport import offset_leg
from app.kinematics import Leg
from app.legfile import default_leg_path, load_leg

TIMEOUT = 15.0
NAMES = ("front right", "middle right", "rear right", "rear left", "middle left", "front left")


def wait(predicate: Callable[[], bool], what: str, timeout: float = TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.005)


def leg_with_limits(tmp_path: Path, k: int) -> Leg:
    """Leg k's own leg file: each leg a different, narrower pulse window per channel."""
    text = default_leg_path().read_text()
    for ch in range(1, 5):
        head = f"[channel.{ch}]"
        start = text.index(head)
        end = text.find("[channel.", start + 1)
        end = len(text) if end < 0 else end
        lo, hi = 1150.0 + 20 * k + 5 * ch, 1850.0 - 15 * k - 7 * ch
        block = f"{head}\ncontroller_channel = {ch - 1}\nmin_pulse_us = {lo}\nmax_pulse_us = {hi}\n\n"
        text = text[:start] + block + text[end:]
    path = tmp_path / f"leg{k}.toml"
    path.write_text(text)
    return Leg(load_leg(path))


@contextlib.contextmanager
def rig(
    tmp_path: Path, *, slew: float | None = None
) -> Iterator[tuple[list[Leg], list[SimBoard], BoardGroup]]:
    legs = [leg_with_limits(tmp_path, k) for k in range(6)]
    boards = [SimBoard("native", link=tmp_path / f"tty{k}") for k in range(6)]
    for b in boards:
        b.start()
    group = BoardGroup(legs, names=NAMES, rate_hz=100.0, reconnect_s=0.05, slew_us_per_s=slew)
    try:
        group.connect([b.path for b in boards])
        wait(
            lambda: all(s.rtt_ms is not None for s in group.status().boards), "a first reply from every board"
        )
        yield legs, boards, group
    finally:
        group.close()
        for b in boards:
            b.stop()


@pytest.fixture
def six(tmp_path: Path) -> Iterator[tuple[list[Leg], list[SimBoard], BoardGroup]]:
    with rig(tmp_path) as r:
        yield r


def all_active(boards: list[SimBoard]) -> bool:
    return all(b.snapshot().state == "ACTIVE" for b in boards)


def test_nothing_moves_before_arm(six) -> None:
    legs, boards, group = six
    q = np.radians(np.tile([10.0, -5.0, 3.0, 12.0], (6, 1)))
    assert group.status().state == "DISARMED"
    for _ in range(20):
        assert group.command(q) is False
    wait(lambda: all(b.snapshot().frames.get("PING", 0) >= 3 for b in boards), "pings on every board")
    for b in boards:
        s = b.snapshot()
        assert s.state == "DISARMED" and "SET_TARGETS" not in s.frames and s.applied_us == (0.0,) * 4
    group.arm()
    assert group.status().state == "ARMED"
    assert group.command(q)
    for leg, b in zip(legs, boards, strict=True):
        want = tuple(leg.pulses_us(q[0]))
        b.wait_for(lambda s, want=want: np.allclose(s.applied_us, want, atol=0.25), TIMEOUT)


def test_estop_stops_every_board(six) -> None:
    _, boards, group = six
    group.arm()
    group.command(np.full((6, 4), 0.1))
    wait(lambda: all_active(boards), "every board ACTIVE")
    group.estop()
    for b in boards:
        b.wait_for(lambda s: s.state == "ESTOP" and s.applied_us == (0.0,) * 4, TIMEOUT)
    assert group.status().state == "ESTOP"
    # Latched: commands are not sent, nothing moves again until ARM.
    sent = [b.snapshot().frames.get("SET_TARGETS", 0) for b in boards]
    for _ in range(30):
        assert group.command(np.full((6, 4), 0.2)) is False
    time.sleep(0.1)
    assert [b.snapshot().frames.get("SET_TARGETS", 0) for b in boards] == sent
    assert all(b.snapshot().state == "ESTOP" for b in boards)
    group.arm()
    wait(lambda: all_active(boards), "every board ACTIVE again")


def test_one_board_unplugged_stops_all(six) -> None:
    _, boards, group = six
    group.arm()
    group.command(np.full((6, 4), 0.1))
    wait(lambda: all_active(boards), "every board ACTIVE")
    boards[3].unplug()
    for k, b in enumerate(boards):
        if k != 3:
            b.wait_for(lambda s: s.state == "ESTOP" and s.applied_us == (0.0,) * 4, TIMEOUT)
    status = group.status()
    assert status.state == "FAULT" and status.fault is not None and "rear left" in status.fault
    assert "FAULT" in status.line
    # The fault is latched: no command goes out, even after the board comes back.
    assert group.command(np.full((6, 4), 0.2)) is False
    boards[3].replug()
    wait(lambda: group.status().boards[3].connected, "the reconnect")
    assert group.status().state == "FAULT"
    assert all(b.snapshot().state != "ACTIVE" for b in boards)
    group.arm()  # the user arms again: every board, the replugged one too
    assert group.status().state == "ARMED"
    wait(lambda: all_active(boards), "every board ACTIVE after arming again")


def test_arm_is_all_or_nothing(six) -> None:
    _, boards, group = six
    boards[1].unplug()
    wait(lambda: group.status().boards[1].state == "RECONNECTING", "the lost link")
    with pytest.raises(HardwareError, match="middle right"):
        group.arm()
    # A board known to be lost stops the ARM before any other board gets it.
    for k, b in enumerate(boards):
        if k != 1:
            s = b.snapshot()
            assert s.state != "ACTIVE" and s.frames.get("ARM", 0) == 0
    assert group.status().state != "ARMED"
    assert group.command(np.zeros((6, 4))) is False


def test_connect_is_all_or_nothing(tmp_path: Path) -> None:
    boards = [SimBoard("native") for _ in range(2)]
    for b in boards:
        b.start()
    group = BoardGroup([Leg()] * 3, names=NAMES[:3])
    try:
        with pytest.raises(HardwareError, match=r"^rear right: cannot open serial port /nonexistent"):
            group.connect([boards[0].path, boards[1].path, "/nonexistent/tty"])
        assert not any(s.connected for s in group.status().boards)
        assert group.status().state == "DISCONNECTED"
        with pytest.raises(HardwareError, match="need 3 ports"):
            group.connect([boards[0].path])
    finally:
        group.close()
        for b in boards:
            b.stop()


def test_bad_rows_move_nothing(six) -> None:
    legs, boards, group = six
    group.arm()
    q = np.full((6, 4), 0.05)
    group.command(q)
    for leg, b in zip(legs, boards, strict=True):
        want = tuple(leg.pulses_us(q[0]))
        b.wait_for(lambda s, want=want: np.allclose(s.applied_us, want, atol=0.25), TIMEOUT)
    bad = q.copy()
    bad[2, 1] = np.nan
    bad[:, 0] = 0.3
    assert group.command(bad) is False
    with pytest.raises(ValueError, match=r"\(6, 4\)"):
        group.command(np.zeros((5, 4)))
    time.sleep(0.1)
    for leg, b in zip(legs, boards, strict=True):
        assert np.allclose(b.snapshot().applied_us, leg.pulses_us(q[0]), atol=0.25)


extreme = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-10.0, 10.0),
    st.sampled_from([1e308, -1e308, 0.0, 0.6, -0.6]),
)


@dataclasses.dataclass
class LimitRig:
    legs: list[Leg]
    boards: list[SimBoard]
    group: BoardGroup
    rearmed: list[str] = dataclasses.field(default_factory=list)
    """Why the group had stopped each time it was armed again between examples."""

    def trips(self) -> list[int]:
        return [b.snapshot().watchdog_trips for b in self.boards]

    def armed(self) -> None:
        """Armed for the next example: a watchdog trip (a board starved under load) is re-armed."""
        s = self.group.status()
        if s.state == "ARMED":
            return
        # Only the load's own fault is forgiven; anything else fails the test with its reason.
        assert s.fault is not None and "watchdog tripped" in s.fault, f"the group stopped: {s.line}"
        self.rearmed.append(s.fault)
        self.group.arm()

    tripped: bool = False

    def trip(self) -> None:
        """What a loaded machine does: the body's clock starved past the boards' 250 ms watchdog."""
        with self.group.clock.held():
            time.sleep(0.4)
        wait(lambda: self.group.status().state == "FAULT", "the group to stop on the trip")
        self.tripped = True

    def why(self) -> str:
        return f"watchdog trips per board {self.trips()}, re-armed {len(self.rearmed)} times: {self.rearmed}"


@pytest.fixture(scope="module")
def limit_rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LimitRig]:
    with rig(tmp_path_factory.mktemp("group"), slew=0.0) as (legs, boards, group):
        group.arm()
        yield LimitRig(legs, boards, group)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(extreme, min_size=24, max_size=24), min_size=1, max_size=10))
def test_no_pulse_outside_each_channels_limits(limit_rig: LimitRig, commands: list) -> None:
    legs, boards, group = limit_rig.legs, limit_rig.boards, limit_rig.group
    for attempt in range(3):
        limit_rig.armed()
        for values in commands:
            group.command(np.array(values).reshape(6, 4))
        counts = [len(b.received_q) for b in boards]
        try:
            for b, n in zip(boards, counts, strict=True):
                b.wait_for(lambda s, b=b, n=n: len(b.received_q) >= n + 2, TIMEOUT)
            break
        except TimeoutError:
            # A trip under load mid-example stops the body (as it must): armed again, the
            # example is sent again; any other stop fails in `armed()` with its reason.
            if attempt == 2:
                pytest.fail(f"a board got no more frames ({group.status().line}); {limit_rig.why()}")
    for leg, b in zip(legs, boards, strict=True):
        received = np.array(b.received_q, dtype=float)
        lo, hi = np.ceil(leg.pulse_min_us * 4), np.floor(leg.pulse_max_us * 4)
        outside = ~((received >= lo) & (received <= hi))
        assert not outside.any(), f"a pulse outside its leg file's limits was sent; {limit_rig.why()}"
        applied = b.snapshot().applied_us
        # A channel at 0 µs is off (a board whose watchdog tripped under load let go): no pulse at all.
        inside = all(
            applied[i] == 0.0 or leg.pulse_min_us[i] <= applied[i] <= leg.pulse_max_us[i] for i in range(4)
        )
        assert inside, f"an applied pulse outside its limits: {applied}; {limit_rig.why()}"
    if not limit_rig.tripped:
        limit_rig.trip()  # once: the next examples must start armed again all the same


# ------------------------------------------------------------------------------- antleg hexapod play
def _play(args: list[str], capsys) -> tuple[int, str, str]:
    from app.cli import main

    code = main(["hexapod", "play", *args])
    out, err = capsys.readouterr()
    return code, out, err


def test_hexapod_play_mirrors_the_walk_to_six_boards(tmp_path: Path, capsys) -> None:
    from app.hexapod.play import pulses_us, record
    from app.hexapod.robot import Robot
    from app.hexapod.walker import GAITS, Walker

    boards = [SimBoard("native") for _ in range(6)]
    for b in boards:
        b.start()
    try:
        ports = [a for b in boards for a in ("--serial", b.path)]
        # Without --arm: every board handshaken, nothing moves.
        code, out, err = _play(["--duration", "0.4", *ports], capsys)
        assert code == 0 and "6 boards connected; not armed, nothing moved" in out and err == ""
        for b in boards:
            s = b.snapshot()
            assert s.frames.get("CONFIG", 0) >= 1 and "SET_TARGETS" not in s.frames and s.state != "ACTIVE"
        code, out, err = _play(["--duration", "0.4", "--arm", *ports], capsys)
        played = re.search(
            r"played 20 frames in (\d+) ticks on 6 boards: every board reported applying the last pose, "
            r"and its applied pulses followed the targets it took within 10 µs \((\d+) reports",
            out,
        )
        assert code == 0 and played and int(played.group(1)) >= 10, (out, err)
        # The boards were sent the walk: the last frame's pulses reached every leg's board.
        robot = Robot.default()
        rec = record(Walker(robot, GAITS["tripod"], policy="force"), duration_s=0.4, rate_hz=50.0)
        last = pulses_us(robot, rec.inputs[-1])
        for k, b in enumerate(boards):
            assert b.received_q, f"board {k + 1} got nothing"
            assert np.allclose(np.array(b.received_q[-1]) / 4.0, last[k], atol=0.26)
            s = b.snapshot()
            assert s.state == "ESTOP" and s.applied_us == (0.0,) * 4  # disarmed at the end
    finally:
        for b in boards:
            b.stop()


def test_hexapod_play_refuses_bad_ports_in_one_line(capsys) -> None:
    code, _, err = _play(["--duration", "0.2", "--serial", "/nonexistent/tty0"], capsys)
    assert code == 2 and err.count("\n") == 1 and "one port per leg (6), got 1" in err
    ports = [a for k in range(6) for a in ("--serial", f"/nonexistent/tty{k}")]
    code, _, err = _play(["--duration", "0.2", "--arm", *ports], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "front right: cannot open serial port /nonexistent/tty0" in err
    code, _, err = _play(["--duration", "0.2", "--arm"], capsys)  # the robot file names no ports
    assert code == 2 and "leg 1 (front right) has no port" in err


# ---------------------------------------------------------------------- one 24-channel board for six legs
@contextlib.contextmanager
def shared_rig(tmp_path: Path, protocol: str):
    legs = [offset_leg(leg_with_limits(tmp_path, k), 4 * k) for k in range(6)]
    board = SimBoard(protocol)
    board.start()
    group = BoardGroup(legs, names=NAMES, rate_hz=50.0, slew_us_per_s=0.0)
    try:
        group.connect_shared(board.path, protocol=protocol)
        yield legs, board, group._shared, group
    finally:
        group.close()
        board.stop()


def _targets_us(board: SimBoard) -> np.ndarray:
    with board._lock:
        return np.array(board.targets_q[:24], dtype=float) / 4.0


@pytest.mark.parametrize("protocol", ["maestro", "ssc32"])
def test_one_board_for_all_six_legs(tmp_path: Path, protocol: str) -> None:
    with shared_rig(tmp_path, protocol) as (legs, board, shared, group):
        # Every bridge's handshake went through the one port; nothing moves before ARM.
        assert all(s.state == "DISARMED" for s in group.status().boards), group.status().line
        q = np.radians(np.array([[2.0 * k, -k, 1.5 * k, -2.0 * k] for k in range(6)]))
        assert group.command(q) is False
        time.sleep(0.2)
        assert np.all(_targets_us(board) == 0.0)
        group.arm()
        group.command(q)
        want = np.concatenate([leg.pulses_us(row) for leg, row in zip(legs, q, strict=True)])
        step = 1.0 if protocol == "ssc32" else 0.25  # the SSC-32 takes whole microseconds
        wait(lambda: np.allclose(_targets_us(board), want, atol=step), "every leg's channels at its offset")
        # Wild commands: no channel of the 24 ever outside its own leg file's limits.
        lo = np.concatenate([leg.pulse_min_us for leg in legs])
        hi = np.concatenate([leg.pulse_max_us for leg in legs])
        rng = np.random.default_rng(3)
        for _ in range(20):
            group.command(rng.uniform(-5, 5, (6, 4)))
            time.sleep(0.02)
            t = _targets_us(board)
            assert np.all((t >= lo - 1e-9) & (t <= hi + 1e-9))
        group.estop()
        wait(lambda: np.all(_targets_us(board) == 0.0), "all 24 outputs off")
        assert group.status().state == "ESTOP" and shared.dropped_replies == 0


def test_shared_board_unplugged_stops_every_leg(tmp_path: Path) -> None:
    with shared_rig(tmp_path, "maestro") as (_, board, shared, group):
        group.arm()
        group.command(np.full((6, 4), 0.1))
        wait(lambda: np.all(_targets_us(board) > 0), "all 24 channels on")
        board.unplug()
        wait(lambda: group.status().state == "FAULT", "the group to stop")
        assert shared.error is not None
        assert all(s.state != "ACTIVE" for s in group.status().boards)
        assert group.command(np.full((6, 4), 0.2)) is False


def test_hexapod_play_on_one_maestro(tmp_path: Path, capsys) -> None:
    from app.hexapod.robotfile import default_robot_path

    board = SimBoard("maestro")
    board.start()
    try:
        text = default_robot_path().read_text()
        text = text.replace('protocol = "native"', 'protocol = "maestro"', 1)
        text = text.replace('port = ""', f'port = "{board.path}"', 1)
        legs = text.split("[[leg]]")
        text = legs[0] + "".join(
            f"[[leg]]\nchannel_offset = {4 * k}{body}" for k, body in enumerate(legs[1:])
        )
        robot = tmp_path / "maestro_robot.toml"
        robot.write_text(text)
        code, out, err = _play(["--robot", str(robot), "--duration", "0.3", "--arm"], capsys)
        assert code == 0 and re.search(
            r"played 15 frames in \d+ ticks on 1 board: the maestro answered every frame \(Get Errors\) and "
            r"reported outputting the last pose \(Get Position\); it reports nothing while moving, so "
            r"following was not checked",
            out,
        ), (out, err)
        with board._lock:
            sent = set(board.frames)
        assert "0x84" in sent or "0x9f" in sent
        # The walk reached the board (the log holds leg 1's channels); every output is off after the disarm.
        wait(lambda: all(q == 0 for q in board.targets_q[:24]), "every output off after play")
        assert any(np.any(np.array(t) > 0) for _, t in board.target_log)
    finally:
        board.stop()


@pytest.mark.timeout(20)
def test_play_on_an_unarmed_group_refuses_in_one_line_at_once() -> None:
    # It used to ask for the group's status while holding the lock status() takes: a hang.
    group = BoardGroup([Leg()] * 2, names=NAMES[:2])
    try:
        with pytest.raises(HardwareError, match=r"^not armed \(disconnected\)$"):
            group.play(np.zeros((3, 2, 4)), rate_hz=50.0)
    finally:
        group.close()
