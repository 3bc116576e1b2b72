"""The bridge against the simulated board over real ptys: arm, e-stop, unplug, stall, limits."""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
import serial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.boards.simboard import SimBoard
from app.hardware import HardwareError
from app.hardware.bridge import Bridge, BridgeStatus
from app.hardware.sender import WINDOW
from app.kinematics import Leg
from app.legfile import default_leg_path, load_leg

TIMEOUT = 15.0


def wait(predicate: Callable[[], bool], what: str, timeout: float = TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}")
        time.sleep(0.005)


def wait_status(bridge: Bridge, predicate: Callable[[BridgeStatus], bool], what: str) -> BridgeStatus:
    wait(lambda: predicate(bridge.status()), f"{what}; last status: {bridge.status()}")
    return bridge.status()


def odd_leg(tmp_path: Path, *, controller: tuple[int, int, int, int] = (0, 1, 2, 3)) -> Leg:
    """A leg with different limits, trims and directions per channel."""
    text = default_leg_path().read_text()
    lims = [
        (1000.0, 2000.0, 0.0, 1),
        (1250.0, 1700.0, 20.0, -1),
        (900.0, 2100.0, -35.5, 1),
        (1400.0, 1600.0, 0.0, -1),
    ]
    for i, (lo, hi, trim, direction) in enumerate(lims, start=1):
        head = f"[channel.{i}]"
        start = text.index(head)
        end = text.find("[channel.", start + 1)
        end = len(text) if end < 0 else end
        block = (
            f"{head}\ncontroller_channel = {controller[i - 1]}\ndirection = {direction}\n"
            f"min_pulse_us = {lo}\nmax_pulse_us = {hi}\ntrim_us = {trim}\n\n"
        )
        text = text[:start] + block + text[end:]
    path = tmp_path / "odd.toml"
    path.write_text(text)
    return Leg(load_leg(path))


@pytest.fixture
def board() -> Iterator[SimBoard]:
    with SimBoard("native") as b:
        yield b


@pytest.fixture
def bridge() -> Iterator[Bridge]:
    b = Bridge(Leg(), rate_hz=100.0)
    yield b
    b.close()


def connect_and_arm(bridge: Bridge, board: SimBoard, protocol: str = "native") -> None:
    bridge.connect(board.path, protocol=protocol)
    wait_status(bridge, lambda s: s.rtt_ms is not None, "a first reply")
    bridge.arm()
    wait_status(bridge, lambda s: s.state == "ACTIVE", "ACTIVE")


# ---------------------------------------------------------------------------------------- errors
def test_wrong_port_is_one_clear_error(bridge: Bridge) -> None:
    with pytest.raises(HardwareError) as info:
        bridge.connect("/dev/does-not-exist-antleg")
    message = str(info.value)
    assert "/dev/does-not-exist-antleg" in message and "No such file" in message and "\n" not in message
    assert not bridge.status().connected and bridge.status().state == "DISCONNECTED"


def test_busy_port_is_one_clear_error(bridge: Bridge, board: SimBoard) -> None:
    with serial.Serial(board.path, exclusive=True), pytest.raises(HardwareError, match="busy"):
        bridge.connect(board.path)


def test_unknown_protocol_and_bad_mapping(bridge: Bridge, board: SimBoard, tmp_path: Path) -> None:
    with pytest.raises(HardwareError, match="unknown protocol"):
        bridge.connect(board.path, protocol="dmx")
    far = Bridge(odd_leg(tmp_path, controller=(8, 9, 10, 11)))
    with pytest.raises(HardwareError, match="native board has channels"):
        far.connect(board.path, protocol="native")
    far.close()


def test_arm_needs_a_connection(bridge: Bridge) -> None:
    with pytest.raises(HardwareError, match="no board"):
        bridge.arm()
    bridge.estop()  # never raises
    assert bridge.status().state == "DISCONNECTED"


def test_rate_is_bounded() -> None:
    with pytest.raises(ValueError):
        Bridge(Leg(), rate_hz=500.0)
    with pytest.raises(ValueError):
        Bridge(Leg(), rate_hz=0.0)


# ---------------------------------------------------------------------------------------- streaming
def test_connect_configures_and_streams_after_arm(bridge: Bridge, board: SimBoard) -> None:
    leg = Leg()
    bridge.connect(board.path)
    s = board.wait_for(lambda s: s.frames.get("CONFIG") == 1 and s.frames.get("PING", 0) > 3, TIMEOUT)
    assert s.config is not None
    assert s.config.min_q == (4400,) * 4 and s.config.max_q == (7600,) * 4 and s.config.home_q == (6000,) * 4
    assert s.config.hold_ms == 250 and s.config.relax_ms == 2000
    # Disarmed: commands are held in the mailbox, nothing moves.
    bridge.command(np.radians([10.0, -5.0, 0.0, 20.0]))
    assert "SET_TARGETS" not in board.snapshot().frames and board.snapshot().state == "DISARMED"
    status = wait_status(bridge, lambda s: s.firmware is not None, "INFO")
    assert status.state == "DISARMED" and status.connected and status.protocol == "native"
    assert status.warnings == ()
    bridge.arm()
    want = tuple(leg.pulses_us(np.radians([10.0, -5.0, 0.0, 20.0])))
    board.wait_for(lambda s: np.allclose(s.applied_us, want, atol=0.25), TIMEOUT)
    status = wait_status(bridge, lambda s: s.applied_pulses_us is not None and s.state == "ACTIVE", "ACTIVE")
    assert status.armed and status.rtt_ms is not None and status.rtt_ms > 0
    assert np.allclose(status.commanded_pulses_us, want)
    wait_status(bridge, lambda s: np.allclose(s.applied_pulses_us, want, atol=0.25), "applied pulses")
    assert "ACTIVE" in bridge.status().line and board.path in bridge.status().line


def test_latest_wins(bridge: Bridge, board: SimBoard) -> None:
    connect_and_arm(bridge, board)
    for x in np.linspace(-0.3, 0.3, 5000):  # far more commands than frames
        bridge.command([x, 0.0, 0.0, 0.0])
    want = Leg().pulses_us([0.3, 0.0, 0.0, 0.0])
    board.wait_for(lambda s: np.allclose(s.applied_us, want, atol=0.25), TIMEOUT)
    status = bridge.status()
    # (A tick may be held while the board confirms earlier frames: that is latest-wins too.)
    assert status.frames_sent < 5000 and status.unacked_frames <= WINDOW


def test_slew_limited_on_the_host(board: SimBoard) -> None:
    with Bridge(Leg(), rate_hz=100.0, slew_us_per_s=2000.0) as bridge:
        connect_and_arm(bridge, board)
        start = len(board.received_q)
        bridge.command_pulses_us([1900.0, 1100.0, 1500.0, 1500.0])
        board.wait_for(lambda s: s.targets_us[:2] == (1900.0, 1100.0), TIMEOUT)
        sent = board.received_q[start:]
        steps = [max(abs(b[i] - a[i]) for i in range(4)) for a, b in itertools.pairwise(sent)]
        assert max(steps) == 2000.0 / 100.0 * 4  # quarter-µs per frame
        assert len(sent) >= 400 / 20  # 400 µs at 20 µs a frame


def test_set_leg_sends_new_config(bridge: Bridge, board: SimBoard, tmp_path: Path) -> None:
    from app.hardware.calibration import save_calibration

    path = tmp_path / "leg.toml"
    path.write_text(default_leg_path().read_text())
    connect_and_arm(bridge, board)
    bridge.command([0.0, 0.0, 0.0, 0.0])
    board.wait_for(lambda s: s.applied_us == (1500.0,) * 4, TIMEOUT)
    bridge.set_leg(Leg(save_calibration(path, 2, trim_us=40.0, direction=-1)))
    s = board.wait_for(lambda s: s.frames.get("CONFIG") == 2, TIMEOUT)
    assert s.config is not None and s.config.home_q == (6000, 6160, 6000, 6000)
    bridge.command(np.radians([0.0, 10.0, 0.0, 0.0]))
    board.wait_for(
        lambda s: np.allclose(s.applied_us, (1500.0, 1540.0 - 111.11, 1500.0, 1500.0), atol=0.25), TIMEOUT
    )
    assert bridge.status().armed


def test_nan_is_refused_and_the_target_held(bridge: Bridge, board: SimBoard) -> None:
    connect_and_arm(bridge, board)
    assert bridge.command([0.1, 0.0, 0.0, 0.0])
    assert not bridge.command([math.nan, 0.0, 0.0, 0.0])
    assert not bridge.command_pulses_us([1500.0, math.inf, 1500.0, 1500.0])
    status = bridge.status()
    assert status.rejected_commands == 2
    assert np.allclose(status.commanded_pulses_us, Leg().pulses_us([0.1, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError):
        bridge.command([0.0, 0.0])


def test_clamps_count(bridge: Bridge, board: SimBoard) -> None:
    connect_and_arm(bridge, board)
    bridge.command([10.0, 0.0, 0.0, 0.0])
    bridge.command_pulses_us([1500.0, 5000.0, 1500.0, 1500.0])
    bridge.command([0.0, 0.0, 0.0, 0.0])
    assert bridge.status().clamp_hits == 2
    assert bridge.status().commanded_pulses_us == (1500.0,) * 4


# ---------------------------------------------------------------------------------------- safety
def test_estop_within_one_frame_and_latched(board: SimBoard) -> None:
    # A slow rate makes "before the next tick" observable: the stop must not wait for it.
    with Bridge(Leg(), rate_hz=10.0) as bridge:
        connect_and_arm(bridge, board)
        bridge.command([0.2, 0.2, 0.2, 0.2])
        board.wait_for(lambda s: s.frames.get("SET_TARGETS", 0) >= 3, TIMEOUT)
        before = board.snapshot().frames["SET_TARGETS"]
        bridge.estop()
        s = board.wait_for(lambda s: s.state == "ESTOP", TIMEOUT)
        assert s.frames["SET_TARGETS"] - before <= 1
        assert s.applied_us == (0.0,) * 4
        assert bridge.status().state == "ESTOP" and not bridge.status().armed
        # Latched: commands keep coming, nothing is sent, the board stays stopped.
        pings = board.snapshot().frames.get("PING", 0)
        for _ in range(50):
            bridge.command([0.3, 0.0, 0.0, 0.0])
        board.wait_for(lambda s: s.frames.get("PING", 0) >= pings + 3, TIMEOUT)
        s = board.snapshot()
        assert s.state == "ESTOP" and s.frames["SET_TARGETS"] - before <= 1
        assert bridge.status().state == "ESTOP"
        bridge.arm()
        board.wait_for(lambda s: s.state == "ACTIVE" and s.applied_us[0] > 1500.0, TIMEOUT)


def test_disarm_switches_outputs_off(bridge: Bridge, board: SimBoard) -> None:
    connect_and_arm(bridge, board)
    bridge.disarm()
    board.wait_for(lambda s: s.applied_us == (0.0,) * 4 and s.state == "ESTOP", TIMEOUT)
    assert bridge.status().state == "DISARMED"


def test_board_reset_while_armed_needs_arm_again(bridge: Bridge, board: SimBoard) -> None:
    connect_and_arm(bridge, board)
    board.boot()  # a brown-out: the board restarts DISARMED with the link still up
    status = wait_status(bridge, lambda s: not s.armed, "the bridge to notice")
    assert any("arm again" in w for w in status.warnings)
    # The board that came back from its reset is E-STOPped, and stays so until ARM.
    assert status.state == "ESTOP" and (status.stopped or "").startswith("stopped on its own")
    board.wait_for(lambda s: s.state == "ESTOP", TIMEOUT)
    bridge.arm()
    board.wait_for(lambda s: s.state == "ACTIVE", TIMEOUT)
    assert not any("arm again" in w for w in bridge.status().warnings)


def test_unplug_and_replug(tmp_path: Path) -> None:
    link = tmp_path / "ttyANTLEG"
    with SimBoard("native", link=link) as board, Bridge(Leg(), rate_hz=100.0, reconnect_s=0.05) as bridge:
        connect_and_arm(bridge, board)
        bridge.command([0.1, 0.0, 0.0, 0.0])
        board.unplug()
        status = wait_status(bridge, lambda s: s.state == "RECONNECTING", "RECONNECTING")
        assert not status.armed and not status.connected and status.error
        assert "reconnecting" in status.line
        for _ in range(100):
            bridge.command([0.2, 0.0, 0.0, 0.0])  # still returns at once
        board.replug()
        status = wait_status(bridge, lambda s: s.connected and s.reconnects == 1, "the reconnect")
        assert status.state == "ESTOP" and not status.armed
        assert any("arm again" in w for w in status.warnings)
        s = board.wait_for(lambda s: s.frames.get("CONFIG") == 1 and s.frames.get("PING", 0) >= 3, TIMEOUT)
        # The returning board was E-STOPped before anything else, and nothing moved it.
        assert "SET_TARGETS" not in s.frames and s.state == "ESTOP" and s.frames.get("ESTOP", 0) >= 1
        bridge.arm()
        want = Leg().pulses_us([0.2, 0.0, 0.0, 0.0])
        board.wait_for(lambda s: np.allclose(s.applied_us, want, atol=0.25), TIMEOUT)


def test_stalled_board_drops_frames_not_the_caller(bridge: Bridge, board: SimBoard) -> None:
    connect_and_arm(bridge, board)
    board.stall(fill=True)
    wait_status(bridge, lambda s: s.frames_dropped > 5, "dropped frames")
    done = threading.Event()

    def caller() -> None:
        for i in range(2000):
            bridge.command([0.001 * (i % 100), 0.0, 0.0, 0.0])
            bridge.status()
        done.set()

    worker = threading.Thread(target=caller, daemon=True)
    worker.start()
    worker.join(TIMEOUT)
    assert done.is_set(), "command()/status() blocked on a stalled board"
    status = bridge.status()
    assert any("not reading" in w for w in status.warnings)
    assert status.connected and status.frames_dropped > 5
    sent = status.frames_sent
    board.resume()
    wait_status(bridge, lambda s: s.frames_sent > sent + 5, "frames to flow again")
    bridge.command([0.05, 0.0, 0.0, 0.0])
    want = Leg().pulses_us([0.05, 0.0, 0.0, 0.0])
    board.wait_for(lambda s: np.allclose(s.applied_us, want, atol=0.25), TIMEOUT)


def test_line_noise_from_the_board_is_counted(bridge: Bridge, board: SimBoard) -> None:
    connect_and_arm(bridge, board)
    board.inject(b"\x00\x07garbage\x99\x00" * 3)
    status = wait_status(bridge, lambda s: s.crc_errors >= 3, "CRC errors")
    rtt_before = status.frames_sent
    wait_status(bridge, lambda s: s.frames_sent > rtt_before + 5 and s.state == "ACTIVE", "still streaming")


def test_close_stops_the_thread(board: SimBoard) -> None:
    bridge = Bridge(Leg())
    bridge.connect(board.path)
    assert any(t.name == "antleg-bridge" for t in threading.enumerate())
    bridge.close()
    assert not any(t.name == "antleg-bridge" and t.is_alive() for t in threading.enumerate())
    assert bridge.status().state == "DISCONNECTED"


# ---------------------------------------------------------------------------------------- other boards
@pytest.mark.parametrize("protocol", ["maestro", "ssc32"])
def test_other_protocols_map_channels_and_warn(protocol: str, tmp_path: Path) -> None:
    leg = odd_leg(tmp_path, controller=(11, 8, 10, 9))
    with SimBoard(protocol, channels=(11, 8, 10, 9)) as board, Bridge(leg, rate_hz=100.0) as bridge:
        bridge.connect(board.path, protocol=protocol)
        status = wait_status(bridge, lambda s: s.rtt_ms is not None, "a reply")
        assert status.warnings and "watchdog" in status.warnings[0]
        bridge.arm()
        inputs = np.radians([5.0, -5.0, 10.0, 3.0])
        bridge.command(inputs)
        want = leg.pulses_us(inputs)
        board.wait_for(lambda s: np.allclose(s.applied_us, want, atol=0.5), TIMEOUT)
        bridge.estop()
        board.wait_for(lambda s: s.applied_us == (0.0,) * 4, TIMEOUT)


# ---------------------------------------------------------------------------------------- limits
extreme = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-10.0, 10.0),
    st.sampled_from([1e308, -1e308, 0.0]),
)


@pytest.fixture(scope="module")
def limit_rig(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Leg, SimBoard, Bridge]]:
    leg = odd_leg(tmp_path_factory.mktemp("leg"))
    board = SimBoard("native")
    board.start()
    bridge = Bridge(leg, rate_hz=200.0, slew_us_per_s=0.0)
    connect_and_arm(bridge, board)
    yield leg, board, bridge
    bridge.close()
    board.stop()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.booleans(), st.lists(extreme, min_size=4, max_size=4)), min_size=1, max_size=20))
def test_no_pulse_outside_limits(limit_rig: tuple[Leg, SimBoard, Bridge], commands: list) -> None:
    leg, board, bridge = limit_rig
    lo = np.ceil(leg.pulse_min_us * 4)
    hi = np.floor(leg.pulse_max_us * 4)
    for direct, values in commands:
        if direct:
            bridge.command_pulses_us(values)
        else:
            bridge.command(values)
    n = len(board.received_q)
    board.wait_for(lambda s: len(board.received_q) >= n + 2, TIMEOUT)
    received = np.array(board.received_q, dtype=float)
    assert np.all((received >= lo) & (received <= hi)), "a pulse outside the calibrated limits was sent"
    applied = board.snapshot().applied_us
    assert all(leg.pulse_min_us[i] <= applied[i] <= leg.pulse_max_us[i] for i in range(4))
    commanded = bridge.status().commanded_pulses_us
    assert commanded is not None and all(math.isfinite(v) for v in commanded)
