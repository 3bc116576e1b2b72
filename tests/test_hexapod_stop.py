"""A stop from any commanded motion ends with every foot down and no limit crossed (the pure core).

Stopped at 45 mm/s and 5 °/s, the walker used to fault mid-stride ("leg 2 channel 3 beyond its
stroke or pulse limit"): the swings in the air were moved onto paths nobody had checked, and
the checks sampled a swing at nine points while the feet visit every tick's. The property runs
the walker itself over commands at and inside the commanded ranges and stop times.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from app.hexapod.frames import BodyPose
from app.hexapod.gait import GAITS
from app.hexapod.robot import Robot
from app.hexapod.walker import Velocity, Walker
from app.viewer.hexapod.controller import VELOCITY_LIMITS, HexapodController

DT = 0.02  # the viewer's gait clock (50 Hz)
ROBOT = Robot.default()
V_MAX, YAW_MAX = VELOCITY_LIMITS


def _walk(walker: Walker, seconds: float) -> None:
    for _ in range(round(seconds / DT)):
        tick = walker.step(DT)
        assert not tick.fault, tick.fault
        assert tick.solution.ok


def test_the_reported_stop_from_a_fast_turn_does_not_fault() -> None:
    """45 mm/s and 5 °/s, stopped as the viewer stops (the command set to zero) at the times
    that faulted; then stopped with `stop()`, which ends standing."""
    for t_stop in (1.14, 1.28, 1.56, 1.91, 2.33):
        walker = Walker(ROBOT, GAITS["tripod"], velocity=Velocity.from_mm_deg(45.0, 0.0, 5.0))
        _walk(walker, t_stop)
        walker.command(Velocity())
        _walk(walker, 3 * walker.gait.period_s)


def _stop_until_standing(walker: Walker) -> int:
    walker.stop()
    limit = round((12 * walker.gait.period_s + 2.0) / DT)
    for i in range(limit):
        tick = walker.step(DT)
        assert not tick.fault, tick.fault
        assert tick.solution.ok  # every leg inside its strokes and pulse limits
        if walker.standing:
            return i
    raise AssertionError(f"not standing after {limit} ticks: contact {walker.contact}")


speeds = st.one_of(st.sampled_from([0.0, V_MAX, -V_MAX]), st.floats(-V_MAX, V_MAX))
turns = st.one_of(st.sampled_from([0.0, YAW_MAX, -YAW_MAX]), st.floats(-YAW_MAX, YAW_MAX))


@settings(max_examples=12, deadline=None)
@given(
    gait=st.sampled_from(sorted(GAITS)),
    vx=speeds,
    vy=speeds,
    yaw=turns,
    t_stop=st.floats(0.0, 2.5),
)
def test_a_stop_from_any_command_ends_with_every_foot_down(gait, vx, vy, yaw, t_stop) -> None:
    walker = Walker(ROBOT, GAITS[gait], velocity=Velocity(vx, vy, yaw))
    _walk(walker, t_stop)
    _stop_until_standing(walker)
    assert np.all(walker.feet[:, 2] == 0.0) and walker.contact.all()
    v = walker.velocity
    assert math.hypot(v.vx, v.vy) < 1e-3 and abs(v.yaw_rate) < 1e-2
    # Standing stays standing: no leg lifts again while the walker is stopped.
    feet = walker.feet.copy()
    _walk(walker, walker.gait.period_s)
    assert walker.contact.all() and np.allclose(walker.feet, feet)


def test_the_apps_stop_is_the_walkers_stop() -> None:
    """The hexapod app's Stop, from a fast turn (45 mm/s, 5 °/s) at the times that faulted, runs
    `Walker.stop()`: every tick inside the limits, every foot down at the end, on the very feet a
    bare walker stopped the same way stands on (the app once had a stop of its own that let the
    feet in the air drop straight down)."""
    for t_stop in (1.14, 1.56, 2.33):
        c = HexapodController(ROBOT, rate_hz=1.0 / DT, gait="tripod")
        c.clock.stop()  # ticked by hand: the clock's code path, deterministic
        frames = []
        try:
            c.set_velocity(0.045, 0.0, math.radians(5.0))
            c.start()
            bare = Walker(ROBOT, GAITS["tripod"], velocity=Velocity(), policy="force")
            bare.command(Velocity(0.045, 0.0, math.radians(5.0)))
            bare.step(0.0)  # (the app's start publishes a tick at t = 0)
            for _ in range(round(t_stop / DT)):
                c._on_tick(DT)
                bare.step(DT)
            c.subscribe(frames.append, replay=False)
            c.stop()
            assert c._walker.stopping  # the walker's own stop is under way
            bare.stop()
            for _ in range(round((12 * GAITS["tripod"].period_s + 2.0) / DT)):
                if not c.frame.walking:
                    break
                c._on_tick(DT)
                if not bare.standing:
                    bare.step(DT)
            f = c.frame
        finally:
            c.close()
        assert not f.walking and f.source == "stop" and f.refusal == ""
        for fr in frames:
            assert not fr.tick.fault and fr.tick.solution.ok  # no stroke or pulse limit crossed
        assert f.tick.contact.all() and np.all(f.tick.solution.feet_world[:, 2] == 0.0)
        assert bare.standing and np.allclose(f.tick.solution.feet_world, bare.feet, atol=1e-9)


def test_a_fault_says_the_body_is_at_rest() -> None:
    """The tick a fault returns carries the walker's velocity then (zero), not the old speed:
    the panel's "now: … mm/s" read 42.8 mm/s after a fault had stopped the body."""
    walker = Walker(ROBOT, GAITS["tripod"], velocity=Velocity.from_mm_deg(30.0))
    _walk(walker, 1.0)
    walker.offset = BodyPose(0.03, 0.0, walker.offset.z, 0.0, 0.0, 0.0)  # 30 mm ahead: no leg reaches
    tick = walker.step(DT)
    assert tick.fault
    assert tick.velocity == Velocity() and walker.velocity == Velocity()
    assert walker.step(DT).velocity == Velocity()
