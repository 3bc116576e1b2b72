"""Latest-wins all the way to the wire: a board that stalls finds at most 3 stale targets.

While the board does not read (0.8 s: past the native board's 250 ms hold, short of the
bridge's `SILENT_LIMIT_S`, after which it stops the board: tests/test_hardware_stall.py), the
test keeps commanding a new target every tick, as a moving leg would. When it resumes, at most
`WINDOW` (3) old targets are waiting for it, and the next target frame carries the newest
command. The native board is observed on the wire (a relay pty
records every frame the bridge sends; TELEM says what the board applies); the Maestro and
SSC-32 boards have no telemetry, so their own record of received targets is read.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import msgspec
import pytest
from boards import Board, WireTap

from app.boards.simboard import SimBoard
from app.hardware.bridge import Bridge, BridgeStatus
from app.hardware.sender import WINDOW
from app.kinematics import Leg
from app.legfile import Hardware

STALL_S = 0.8
RATE_HZ = 50.0
TIMEOUT = 15.0


def wait_status(bridge: Bridge, predicate: Callable[[BridgeStatus], bool], what: str) -> BridgeStatus:
    deadline = time.monotonic() + TIMEOUT
    while not predicate(status := bridge.status()):
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out waiting for {what}; last status {status}")
        time.sleep(0.005)
    return status


def sweep(bridge: Bridge, seconds: float) -> float:
    """Command a new channel-1 pulse every tick for `seconds`; returns the last (µs)."""
    end = time.monotonic() + seconds
    pulse = 1200.0
    while time.monotonic() < end:
        pulse = 1200.0 + (pulse - 1199.0) % 600.0  # a new value each time, within the limits
        bridge.command_pulses_us([pulse, 1500.0, 1500.0, 1500.0])
        time.sleep(1.0 / RATE_HZ)
    return pulse


def test_native_stall_leaves_at_most_three_stale_targets(native_board: Board) -> None:
    with WireTap(native_board.path) as tap, Bridge(Leg(), rate_hz=RATE_HZ, slew_us_per_s=0.0) as bridge:
        bridge.connect(tap.path)
        bridge.command_pulses_us([1500.0] * 4)
        bridge.arm()
        wait_status(bridge, lambda s: s.applied_pulses_us == (1500.0,) * 4, "the first pose applied")
        native_board.stall()
        stalled_at = time.monotonic()
        newest = sweep(bridge, STALL_S)
        status = bridge.status()
        assert status.unacked_frames <= WINDOW and status.frames_dropped > STALL_S * RATE_HZ / 2
        assert any("not reading" in w for w in status.warnings)
        resumed_at = time.monotonic()
        native_board.resume()
        want = (newest, 1500.0, 1500.0, 1500.0)
        wait_status(bridge, lambda s: s.applied_pulses_us == want, "the newest target applied")
        during = [q for t, q in tap.targets() if stalled_at <= t < resumed_at]
        after = [q for t, q in tap.targets() if t >= resumed_at]
        assert 1 <= len(during) <= WINDOW, f"{len(during)} targets queued behind a stalled board"
        assert after and after[0][0] == round(newest * 4), "the first frame after the stall is not the newest"
        # The old frames were never applied over the newest, as TELEM keeps telling.
        time.sleep(0.1)
        assert bridge.status().applied_pulses_us == want and bridge.status().state == "ACTIVE"


@pytest.mark.parametrize("protocol", ["maestro", "ssc32"])
def test_other_boards_stall_leaves_at_most_three_stale_targets(protocol: str) -> None:
    # A Mini Maestro takes a frame as one Set Multiple Targets: one record per frame on the board.
    leg = Leg(msgspec.structs.replace(Leg().spec, hardware=Hardware(maestro_model="mini12")))
    with (
        SimBoard(protocol, maestro_model="mini12") as board,
        Bridge(leg, rate_hz=RATE_HZ, slew_us_per_s=0.0) as bridge,
    ):
        bridge.connect(board.path, protocol=protocol)
        bridge.command_pulses_us([1500.0] * 4)
        bridge.arm()
        board.wait_for(lambda s: s.applied_us == (1500.0,) * 4)
        board.stall()
        newest = sweep(bridge, STALL_S)
        assert bridge.status().unacked_frames <= WINDOW
        resumed_at = time.monotonic()
        board.resume()
        board.wait_for(lambda s: s.applied_us[0] == newest)
        after = [raw for t, raw in list(board.target_log) if t >= resumed_at]
        stale = [raw for raw in after if raw[0] != round(newest * 4)]
        assert len(stale) <= WINDOW, f"{len(stale)} stale targets reached the board after the stall"
        assert after[len(stale)][0] == round(newest * 4)
        assert all(raw[0] == round(newest * 4) for raw in after[len(stale) :])


def test_replies_lost_in_an_overflow_are_given_up() -> None:
    # Filling the board's buffer loses some of the host's bytes, and so their replies: the
    # bridge must find the board again instead of waiting for those replies forever.
    with SimBoard("maestro") as board, Bridge(Leg(), rate_hz=RATE_HZ, slew_us_per_s=0.0) as bridge:
        bridge.connect(board.path, protocol="maestro")
        bridge.arm()
        board.wait_for(lambda s: all(s.applied_us))
        board.stall(fill=True)
        newest = sweep(bridge, 0.5)
        board.resume()
        board.wait_for(lambda s: s.applied_us[0] == newest)
        status = wait_status(bridge, lambda s: s.unacked_frames < WINDOW, "the window to open")
        assert status.state == "ACTIVE"


def test_line_noise_both_ways_is_counted_and_survived(native_board: Board) -> None:
    with WireTap(native_board.path) as tap, Bridge(Leg(), rate_hz=RATE_HZ, slew_us_per_s=0.0) as bridge:
        bridge.connect(tap.path)
        bridge.arm()
        wait_status(bridge, lambda s: s.state == "ACTIVE", "ACTIVE")
        noise = b"\x00\x07garbage\x99\x00" * 3
        tap.noise_to_host(noise)  # the bridge drops these and resynchronises at the next 0x00
        tap.noise_to_board(noise)  # the board does, and counts them in its TELEM
        status = wait_status(bridge, lambda s: s.crc_errors >= 6, "both sides' CRC errors")
        bridge.command_pulses_us([1600.0, 1500.0, 1400.0, 1500.0])
        wait_status(bridge, lambda s: s.applied_pulses_us == (1600.0, 1500.0, 1400.0, 1500.0), "a new target")
        assert bridge.status().state == "ACTIVE" and status.state == "ACTIVE"
