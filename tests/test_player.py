"""The player: every tick on the schedule's grid, ends on the final sample, loops, stops cleanly,
refuses unreachable trajectories. No assertion depends on how fast this machine is."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from app.demos import DEMOS
from app.kinematics import Leg
from app.player import Player, UnplayableError

LEG = Leg()


class Recorder:
    def __init__(self) -> None:
        self.samples: list[tuple[float, np.ndarray]] = []
        self.lock = threading.Lock()

    def __call__(self, t: float, q: np.ndarray) -> None:
        with self.lock:
            self.samples.append((t, q.copy()))

    @property
    def times(self) -> list[float]:
        with self.lock:
            return [t for t, _ in self.samples]


def test_plays_every_tick_of_the_schedule_and_ends_on_the_last_sample():
    traj = DEMOS["phase1-abduction"].trajectory(LEG, duration_s=0.3)
    rec = Recorder()
    finished = threading.Event()
    player = Player(rec, rate_hz=100.0, on_finish=finished.set)
    t0 = time.monotonic()
    player.play(traj)
    assert player.wait(10.0) and finished.is_set()
    elapsed = time.monotonic() - t0
    times = rec.times
    # Ticks sit on the 100 Hz grid (late ones may be skipped, never bunched or shifted).
    k = np.array(times) * 100.0
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    assert np.all(np.diff(times) > 0)
    assert times[0] == 0.0 and times[-1] == traj.duration_s
    assert player.ticks + player.skipped == 31 and player.ticks == len(times)
    assert player.progress == 1.0 and not player.is_playing and player.error is None
    # The schedule is kept: it cannot end before the trajectory's own duration.
    assert elapsed >= traj.duration_s
    for t, q in rec.samples:
        np.testing.assert_allclose(q, traj.at(t), atol=1e-15)


def test_loop_wraps_until_stopped_and_stop_is_clean():
    traj = DEMOS["circle-xy"].trajectory(LEG, period_s=0.2, duration_s=0.2)
    rec = Recorder()
    finished = threading.Event()
    player = Player(rec, rate_hz=100.0, on_finish=finished.set)
    player.play(traj, loop=True)
    deadline = time.monotonic() + 20.0
    while len(rec.times) < 45 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert player.is_playing
    player.stop()
    assert not player.is_playing and not finished.is_set()
    n = len(rec.times)
    time.sleep(0.05)
    assert len(rec.times) == n  # nothing after stop() returned
    times = np.array(rec.times)
    assert n >= 45 and times.max() < 0.2 + 1e-12 and np.any(np.diff(times) < 0)  # it wrapped
    assert 0.0 <= player.progress <= 1.0


def test_play_replaces_the_current_playback_and_stop_from_the_callback_works():
    long = DEMOS["phase3-pitch"].trajectory(LEG, duration_s=30.0)
    short = DEMOS["phase2-knee"].trajectory(LEG, duration_s=0.05)
    got: list[float] = []
    player = Player(lambda t, q: got.append(float(q[2])), rate_hz=100.0)
    player.play(long)
    player.play(short)  # the long one ends first: no two threads feed the callback
    assert player.wait(10.0) and player.trajectory is short
    # Knee pattern + + − −: channel 3 goes negative, pitch would have kept it positive.
    assert got[-1] == pytest.approx(float(short.inputs[-1, 2]))

    calls = []

    def stop_self(t: float, q: np.ndarray) -> None:
        calls.append(t)
        if len(calls) == 3:
            player2.stop()

    player2 = Player(stop_self, rate_hz=100.0)
    player2.play(long)
    assert player2.wait(10.0)
    assert len(calls) == 3 and player2.error is None


def test_unreachable_trajectories_are_refused_and_consumer_errors_are_kept():
    bad = DEMOS["circle-xz"].trajectory(LEG, radius_mm=12.0)
    calls = []
    player = Player(lambda t, q: calls.append(t))
    with pytest.raises(UnplayableError, match="circle-xz leaves the workspace at t = "):
        player.play(bad)
    assert calls == [] and not player.is_playing

    def boom(t: float, q: np.ndarray) -> None:
        raise RuntimeError("port gone")

    p2 = Player(boom)
    p2.play(DEMOS["line-y"].trajectory(LEG))
    assert p2.wait(10.0)
    assert isinstance(p2.error, RuntimeError) and p2.ticks == 0


def test_rate_is_validated():
    with pytest.raises(ValueError, match="rate_hz"):
        Player(lambda t, q: None, rate_hz=0.0)


def test_a_demo_played_to_the_simulated_board_arrives_at_the_bridge_rate():
    """Player → Bridge → pty → SimBoard: count the targets the board applied over the playback."""
    from app.hardware.bridge import Bridge
    from app.hardware.simboard import SimBoard

    traj = DEMOS["phase3-pitch"].trajectory(LEG, duration_s=1.5)
    with SimBoard("native") as board:
        path = board.start()
        with Bridge(LEG, rate_hz=50.0) as bridge:
            bridge.connect(path, protocol="native")
            bridge.arm()
            board.wait_for(lambda s: s.state == "ACTIVE")
            before = board.snapshot().frames.get("SET_TARGETS", 0)
            player = Player(lambda t, q: bridge.command(q), rate_hz=50.0)
            player.play(traj)
            assert player.wait(20.0) and player.error is None
            after = board.snapshot().frames.get("SET_TARGETS", 0)
            # The board applies the final pose (slew-limited, so allow it a moment).
            final = LEG.pulses_us(traj.inputs[-1])
            state = board.wait_for(lambda s: np.allclose(s.applied_us, final, atol=0.25))
            status = bridge.status()
    # 1.5 s at 50 Hz is 75 frames; a loaded 2-core machine may skip some ticks, never add many.
    assert 40 <= after - before <= 110, after - before
    assert state.state == "ACTIVE" and state.clamp_hits == 0
    assert status.frames_sent >= after
    # The board saw the pattern: all channels together, swinging ±15° (1333..1667 µs).
    seen = np.array(board.received_q[-(after - before) :]) / 4.0
    assert np.ptp(seen, axis=1).max() <= 0.25
    assert seen.max() == pytest.approx(LEG.pulses_us(np.radians([15.0] * 4))[0], abs=2.0)
    assert seen.min() == pytest.approx(LEG.pulses_us(np.radians([-15.0] * 4))[0], abs=2.0)
