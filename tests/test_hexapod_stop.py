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
from app.viewer.hexapod.controller import VELOCITY_LIMITS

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
