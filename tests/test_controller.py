"""The app's controller without a browser: drags, jogs, θ3, limits, and concurrent clients."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from app.kinematics import Leg
from app.viewer.controller import LegController

LEG = Leg()


@pytest.fixture
def controller() -> LegController:
    return LegController(LEG)


def test_drag_solves_ik_and_the_leg_follows(controller):
    target = (0.012, 0.004, -0.041)
    pose = controller.drag_to(target)
    assert pose.target_reachable and pose.reason == ""
    np.testing.assert_allclose(pose.foot, target, atol=1e-12)
    np.testing.assert_allclose(LEG.fk(np.array(pose.inputs)).foot, target, atol=1e-12)
    np.testing.assert_allclose(pose.pulses_us, LEG.pulses_us(np.array(pose.inputs)))


def test_unreachable_drag_stops_at_the_boundary_and_says_why(controller):
    start = controller.pose.foot
    target = (start[0], start[1], start[2] - 0.05)
    pose = controller.drag_to(target)
    assert not pose.target_reachable and "too far from the hip: at most 50.0 mm" in pose.reason
    assert pose.target == target
    # The foot stopped on the segment, short of the target, at a reachable pose.
    direction = np.subtract(target, start)
    along = np.subtract(pose.foot, start)
    np.testing.assert_allclose(np.cross(along, direction), 0.0, atol=1e-12)
    assert 0 < np.dot(along, direction) < np.dot(direction, direction)
    assert bool(LEG.ik(np.array(pose.foot), pose.theta3).reachable)


def test_a_drag_never_jumps_branch(controller):
    path = np.stack([np.full(80, 0.015), np.linspace(0.0, 0.03, 80), np.full(80, -0.038)], axis=-1)
    prev = np.array(controller.drag_to(path[0]).inputs)
    for p in path[1:]:
        pose = controller.drag_to(p)
        q = np.array(pose.inputs)
        assert np.max(np.abs(q - prev)) < math.radians(2.0)
        prev = q


def test_jog_runs_fk_and_clamps_to_the_stroke(controller):
    pose = controller.jog(3, math.radians(12.0))
    np.testing.assert_allclose(pose.inputs, [0, 0, math.radians(12.0), 0])
    np.testing.assert_allclose(pose.foot, LEG.fk(np.array(pose.inputs)).foot)
    assert pose.target == pose.foot and pose.target_reachable
    pose = controller.jog(1, math.radians(90.0))
    assert pose.inputs[0] == pytest.approx(float(LEG.stroke[0]))
    with pytest.raises(ValueError):
        controller.jog(5, 0.0)
    with pytest.raises(ValueError):
        controller.jog(1, math.nan)


def test_theta3_moves_the_posture_and_keeps_the_foot(controller):
    before = controller.drag_to((0.012, 0.004, -0.041))
    after = controller.set_theta3(math.radians(15.0))
    np.testing.assert_allclose(after.foot, before.foot, atol=1e-12)
    assert after.theta3 == pytest.approx(math.radians(15.0))
    assert np.max(np.abs(np.subtract(after.inputs, before.inputs))) > math.radians(3)


def test_theta3_beyond_reach_keeps_the_pose_and_says_why(controller):
    before = controller.pose
    after = controller.set_theta3(math.radians(89.0))
    assert after.inputs == before.inputs and not after.target_reachable and "θ3 = 89.0°" in after.reason


def test_force_policy_beats_theta3_zero(controller):
    target = (0.012, 0.004, -0.041)
    manual = controller.drag_to(target)
    controller.set_policy("force")
    optimised = controller.drag_to(target)
    np.testing.assert_allclose(optimised.foot, target, atol=1e-12)
    assert optimised.force_down_n > manual.force_down_n


def test_margin_policy_raises_the_smallest_stroke_margin(controller):
    target = (0.010, 0.012, -0.040)
    manual = controller.drag_to(target)
    controller.set_policy("margin")
    optimised = controller.drag_to(target)
    assert min(optimised.stroke_margin) > min(manual.stroke_margin)


def test_hold_policy_keeps_theta3_through_a_drag(controller):
    controller.set_theta3(math.radians(10.0))
    controller.set_policy("hold")
    for y in np.linspace(0.0, 0.01, 10):
        pose = controller.drag_to((0.014, y, -0.040))
        assert pose.theta3 == pytest.approx(math.radians(10.0), abs=1e-9)


def test_listeners_see_every_pose_in_order(controller):
    seen = []

    def listener(pose):
        seen.append(pose.seq)

    unsubscribe = controller.subscribe(listener)
    controller.jog(1, 0.1)
    controller.drag_to((0.012, 0.0, -0.041))
    unsubscribe()
    controller.jog(1, 0.2)
    assert seen == sorted(seen) and len(seen) == 3


def test_two_clients_at_once_are_serialised(controller):
    """Two threads drag and jog at the same time: every published pose is self-consistent."""
    poses = []
    controller.subscribe(poses.append, replay=False)
    errors: list[BaseException] = []

    def dragger():
        try:
            for y in np.linspace(-0.01, 0.01, 150):
                controller.drag_to((0.014, y, -0.040))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    def jogger():
        try:
            for a in np.linspace(-0.3, 0.3, 150):
                controller.jog(2, float(a))
        except BaseException as exc:  # pragma: no cover
            errors.append(exc)

    threads = [threading.Thread(target=dragger), threading.Thread(target=jogger)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert [p.seq for p in poses] == sorted(p.seq for p in poses) and len(poses) == 300
    for p in poses:
        np.testing.assert_allclose(p.foot, LEG.fk(np.array(p.inputs)).foot, atol=1e-12)


def test_home_returns_to_neutral(controller):
    controller.drag_to((0.012, 0.004, -0.041))
    pose = controller.home()
    assert pose.inputs == (0.0, 0.0, 0.0, 0.0) and pose.trail == (pose.foot,)


def test_a_drag_past_reach_stops_short_of_the_straight_leg_and_says_so():
    c = LegController(LEG)
    start = np.array(c.pose.foot)
    pose = c.drag_to(tuple(2.0 * start))  # straight out along the leg: past full extension
    assert not pose.target_reachable and "too far from the hip" in pose.reason
    psi = pose.virtual[3] + LEG.psi0
    assert math.degrees(min(psi, math.pi - psi)) == pytest.approx(2.0, abs=1e-3)
    assert math.degrees(pose.leg_margin) == pytest.approx(2.0, abs=1e-3)
    # A reachable target inside the margin is refused with its own reason, not parked on it.
    c.home()
    reach = LEG.femur + LEG.tibia
    near_straight = start / np.linalg.norm(start) * reach * math.cos(math.radians(0.4))
    assert LEG.ik_one(near_straight, 0.0).reachable
    pose = c.move_foot(near_straight)
    assert "within 2.0° of the straight leg" in pose.reason
    assert math.degrees(pose.leg_margin) == pytest.approx(2.0, abs=1e-3)
    # The margin is a setting: zero lets the leg go all the way to the edge of reach.
    c.home()
    c.straight_margin = 0.0
    assert c.move_foot(near_straight).target_reachable


@pytest.mark.parametrize("step_mm", [0.25, 0.5, 1.0])
def test_a_drag_stopped_on_the_straight_margin_can_come_back(step_mm):
    # Small drag steps outward end on the margin, where FK and IK agree only to rounding:
    # that stop must never trap the leg (every drag back and every typed target refused).
    c = LegController(LEG)
    start = np.array(c.pose.foot)
    for k in range(1, 80):
        c.drag_to(tuple(start + np.array([k * step_mm * 1e-3, 0.0, 0.0])))
    edge = c.drag_end()
    assert "too far from the hip" in edge.reason
    assert math.degrees(edge.leg_margin) == pytest.approx(2.0, abs=1e-3)
    back = c.drag_to(tuple(np.array(edge.foot) - [0.001, 0.0, 0.0]))
    assert back.target_reachable, back.reason
    typed = c.move_foot((0.020, edge.foot[1], edge.foot[2]))
    assert typed.target_reachable, typed.reason
    assert typed.foot[0] == pytest.approx(0.020, abs=1e-9)


def test_typed_unreachable_target_keeps_the_request_in_the_status_only():
    from app.viewer.panels.motion import status_html

    c = LegController(LEG)
    pose = c.move_foot((0.1, 0.0, -0.0427))
    text = status_html(pose)
    assert "asked 100.0, 0.0, −42.7; stopped at " in text
    assert f"{pose.foot[0] * 1e3:.1f}" in text
    assert text.count("too far from the hip") == 1  # said once, in plain words


def test_theta3_window_holds_exactly_the_theta3_that_reach_the_foot():
    from app.kinematics.window import theta3_window

    foot = (0.012, 0.004, -0.041)
    lo, hi = theta3_window(LEG, foot, 0.0)
    assert lo < 0.0 < hi
    inside = np.linspace(lo, hi, 200)
    assert LEG.ik(np.broadcast_to(foot, (200, 3)), inside).reachable.all()
    for end, out in ((lo, lo - 1e-3), (hi, hi + 1e-3)):
        if abs(end) < math.radians(90.0) - 1e-9:
            assert not LEG.ik_one(foot, out).reachable
    assert theta3_window(LEG, (0.1, 0.0, 0.0), 0.0) is None
