"""The kinematic core against KINEMATICS.md: reference vectors, round trips, Jacobian, modes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.kinematics import Leg, Reason, sfb

LEG = Leg()
STROKE_DEG = float(np.degrees(LEG.stroke[0]))

# KINEMATICS.md, "Reference vectors": inputs (deg) → foot (mm), θ1..θ4 (deg).
REFERENCES = [
    ((0, 0, 0, 0), (17.6777, 0, -42.6777), (0, 0, 0, 0)),
    ((10, 10, 10, 10), (9.9982, 0, -45.0990), (10, 0, 0, 0)),
    ((10, 10, -10, -10), (18.6806, 0, -45.0990), (10, 0, 0, 20)),
    ((10, -10, 10, -10), (16.9286, 14.4011, -40.8692), (0, 16.7396, 6.8034, 2.0042)),
    ((20, -5, 12, -30), (17.5734, 21.9601, -39.5510), (7.5, 20.5502, 29.7503, 17.1631)),
]
IK_REFERENCES = [
    ((10, 5, -40), 0.0, (1.6999, -8.0023, 21.5529, 17.9032)),
    ((10, 5, -40), 15.0, (-2.7814, -0.8961, 27.5473, 11.9723)),
]

inputs_in_stroke = st.lists(st.floats(-STROKE_DEG, STROKE_DEG, allow_nan=False), min_size=4, max_size=4).map(
    lambda q: np.radians(q)
)


@pytest.mark.parametrize(("inputs_deg", "foot_mm", "virtual_deg"), REFERENCES)
def test_fk_reference_vectors(inputs_deg, foot_mm, virtual_deg):
    state = LEG.fk(np.radians(inputs_deg))
    np.testing.assert_allclose(state.foot * 1e3, foot_mm, atol=6e-5)
    np.testing.assert_allclose(np.degrees(state.virtual), virtual_deg, atol=6e-5)
    assert math.isclose(float(state.theta3), float(state.virtual[2]))


@pytest.mark.parametrize(("foot_mm", "theta3_deg", "inputs_deg"), IK_REFERENCES)
def test_ik_reference_vectors(foot_mm, theta3_deg, inputs_deg):
    sol = LEG.ik(np.array(foot_mm) * 1e-3, math.radians(theta3_deg))
    assert bool(sol.reachable) and sol.messages() == "reachable"
    np.testing.assert_allclose(np.degrees(sol.inputs), inputs_deg, atol=6e-5)
    one = LEG.ik_one(np.array(foot_mm) * 1e-3, math.radians(theta3_deg))
    np.testing.assert_allclose(one.inputs, sol.inputs, atol=1e-12)


def test_ik_of_the_virtual_chain_reproduces_fk_directions():
    """The chain R = Rot(e_y,θ1)·Rot(a2,θ2)·Rot(d1⁰,θ3) written with explicit matrices."""

    def rot(axis, angle):
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k

    q = np.radians([20, -5, 12, -30])
    state = LEG.fk(q)
    t1, t2, t3, t4 = state.virtual
    d10, ey = LEG.d1_neutral, np.array([0.0, 1.0, 0.0])
    r = rot(ey, t1) @ rot(np.cross(d10, ey), t2) @ rot(d10, t3)
    np.testing.assert_allclose(r @ d10, state.d1, atol=1e-12)
    np.testing.assert_allclose(r @ rot(ey, -(t4 + LEG.psi0)) @ d10, state.d2, atol=1e-12)


def test_sfb_closed_form_matches_the_cross_product_of_its_axes():
    q_a, q_b = np.radians([[10, -25, 33]]), np.radians([[-7, 30, 33]])
    w_a, w_b = sfb.axes(q_a, q_b)
    d = np.cross(w_a, w_b)
    np.testing.assert_allclose(
        d / np.linalg.norm(d, axis=-1, keepdims=True), sfb.direction(q_a, q_b), atol=1e-15
    )


@settings(max_examples=300, deadline=None)
@given(inputs_in_stroke)
def test_ik_of_fk_returns_the_inputs(q):
    state = LEG.fk(q)
    sol = LEG.ik(state.foot, state.theta3)
    assert bool(sol.reachable), sol.messages()
    np.testing.assert_allclose(sol.inputs, q, atol=1e-9)
    one = LEG.ik_one(state.foot, float(state.theta3))
    assert one.reachable
    np.testing.assert_allclose(one.inputs, sol.inputs, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(inputs_in_stroke)
def test_fk_of_ik_returns_the_target(q):
    foot, theta3 = LEG.fk(q).foot, float(LEG.fk(q).theta3)
    sol = LEG.ik(foot, theta3)
    back = LEG.fk(sol.inputs)
    np.testing.assert_allclose(back.foot, foot, atol=1e-9)
    assert abs(float(back.theta3) - theta3) < 1e-9


def test_batch_shapes_broadcast_theta3():
    rng = np.random.default_rng(1)
    q = rng.uniform(-LEG.stroke, LEG.stroke, size=(5, 7, 4))
    state = LEG.fk(q)
    assert state.foot.shape == (5, 7, 3) and state.theta3.shape == (5, 7) and state.virtual.shape == (5, 7, 4)
    sol = LEG.ik(state.foot[:, :1, :], state.theta3)  # (5,1,3) with (5,7) → (5,7)
    assert sol.inputs.shape == (5, 7, 4) and sol.reachable.shape == (5, 7)
    np.testing.assert_allclose(
        LEG.fk(sol.inputs).foot, np.broadcast_to(state.foot[:, :1, :], (5, 7, 3)), atol=1e-9
    )


def test_long_batches_equal_short_ones():
    """The chunked path for long batches gives exactly what the one-pass path gives."""
    rng = np.random.default_rng(2)
    foot = rng.uniform(-0.05, 0.05, size=(40_000, 3))
    theta3 = rng.uniform(-1, 1, size=40_000)
    big = LEG.ik(foot, theta3)
    small = [LEG.ik(foot[i : i + 1000], theta3[i : i + 1000]) for i in range(0, 40_000, 1000)]
    np.testing.assert_array_equal(big.reason, np.concatenate([s.reason for s in small]))
    np.testing.assert_array_equal(big.inputs, np.concatenate([s.inputs for s in small]))


def test_ik_one_agrees_with_batch_on_every_reason():
    rng = np.random.default_rng(3)
    foot = rng.uniform(-0.06, 0.06, size=(3000, 3))
    theta3 = rng.uniform(-1.5, 1.5, size=3000)
    batch = LEG.ik(foot, theta3)
    assert len(set(batch.reason.tolist())) >= 6  # many different reasons are exercised
    for i in range(3000):
        one = LEG.ik_one(foot[i], theta3[i])
        assert one.reason == batch.reason[i]
        if one.reachable:
            np.testing.assert_allclose(one.inputs, batch.inputs[i], atol=1e-12)


def test_reasons_name_the_failing_step():
    far = LEG.ik(np.array([0.1, 0.0, 0.0]), 0.0)
    assert Reason(int(far.reason)) is Reason.OUT_OF_REACH and not far.reachable
    nan = LEG.ik(np.array([np.nan, 0.0, -0.04]), 0.0)
    assert Reason(int(nan.reason)) is Reason.NOT_FINITE
    # A pose just past channel 2's stroke: its foot is reachable only with channel 2 too far.
    q = np.radians([0.0, STROKE_DEG + 2.0, 0.0, 0.0])
    state = LEG.fk(q)
    sol = LEG.ik(state.foot, state.theta3)
    assert Reason(int(sol.reason)) is Reason.STROKE_2
    assert "channel 2" in sol.messages()
    assert Reason(int(LEG.pose_reason(q))) is Reason.STROKE_2


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(4)
    q = rng.uniform(-LEG.stroke, LEG.stroke, size=(50, 4))
    jac = LEG.jacobian(q)
    h = 1e-6
    for j in range(4):
        dq = np.zeros(4)
        dq[j] = h
        fd = (LEG.fk(q + dq).foot - LEG.fk(q - dq).foot) / (2 * h)
        np.testing.assert_allclose(jac[..., j], fd, atol=1e-9)


def test_force_capability_is_half_a_newton_at_neutral_and_follows_duality():
    assert math.isclose(float(LEG.force_capability(np.zeros(4))), 0.5, rel_tol=1e-12)
    q = np.radians([12, -8, 20, 5])
    u = np.array([0.0, 0.0, -1.0])
    f = float(LEG.force_capability(q, u))
    tau = LEG.jacobian(q).T @ (f * u)
    assert math.isclose(float(np.max(np.abs(tau) / LEG.torque)), 1.0, rel_tol=1e-12)


def test_theta3_moves_the_posture_not_the_foot():
    foot = np.array([0.012, 0.004, -0.041])
    theta3 = np.radians(np.linspace(-20, 20, 9))
    sol = LEG.ik(foot, theta3)
    assert sol.reachable.all()
    np.testing.assert_allclose(LEG.fk(sol.inputs).foot, np.broadcast_to(foot, (9, 3)), atol=1e-12)
    assert np.ptp(sol.inputs[:, 2]) > np.radians(5)  # the inputs really change


def test_margins_at_neutral_and_their_signs():
    m = LEG.margins(np.zeros(4))
    np.testing.assert_allclose(m.stroke, LEG.stroke)
    np.testing.assert_allclose(m.sfb, [math.pi / 3] * 2)
    assert math.isclose(float(m.leg), math.pi - LEG.psi0)
    beyond = LEG.margins(np.radians([40, 0, 0, 0]))
    assert beyond.stroke[0] < 0 < beyond.stroke[1]


MODES = {
    # KINEMATICS.md mode table: sign per channel → the foot must stay in this plane.
    "pitch": ((1, 1, 1, 1), 1),  # XZ plane: y stays 0
    "knee": ((1, 1, -1, -1), 1),
    "roll": ((1, -1, -1, 1), 1),
}


@pytest.mark.parametrize("mode", sorted(MODES))
def test_mode_table_plane(mode):
    signs, zero_axis = MODES[mode]
    t = np.linspace(0, 1, 101)
    q = np.radians(15.0) * np.sin(2 * np.pi * t)[:, None] * np.array(signs)
    foot = LEG.fk(q).foot
    assert np.max(np.abs(foot[:, zero_axis])) < 1e-12
    assert np.ptp(foot[:, 0]) + np.ptp(foot[:, 2]) > 1e-4  # and it really moves


def test_mode_table_abduction_is_mostly_yz():
    t = np.linspace(0, 1, 101)
    q = np.radians(15.0) * np.sin(2 * np.pi * t)[:, None] * np.array([1, -1, 1, -1])
    foot = LEG.fk(q).foot
    assert np.ptp(foot[:, 1]) > 5 * np.ptp(foot[:, 0])


def test_near_tracks_the_branch_along_a_path():
    """Along a path the tracked solution never jumps, and a far branch loses to the near one."""
    path = np.stack([np.full(200, 0.014), np.linspace(-0.012, 0.012, 200), np.full(200, -0.040)], axis=-1)
    prev = LEG.ik(path[0], 0.0).inputs
    for p in path[1:]:
        sol = LEG.ik(p, 0.0, near=prev)
        assert bool(sol.reachable)
        assert np.max(np.abs(sol.inputs - prev)) < np.radians(2)
        one = LEG.ik_one(p, 0.0, near=prev)
        np.testing.assert_allclose(one.inputs, sol.inputs, atol=1e-12)
        prev = sol.inputs


def test_ik_toward_stops_at_the_boundary():
    start = LEG.fk(np.zeros(4)).foot
    target = start + np.array([0.0, 0.0, -0.05])  # straight down, far beyond reach
    fraction, point = LEG.ik_toward(start, target, 0.0, near=np.zeros(4))
    assert 0.0 < fraction < 1.0 and point.reachable
    stop = start + fraction * (target - start)
    np.testing.assert_allclose(LEG.fk(np.array(point.inputs)).foot, stop, atol=1e-9)
    # Just beyond the stop the target is out of reach.
    beyond = LEG.ik_one(start + (fraction + 1e-6) * (target - start), 0.0, near=point.inputs)
    assert not beyond.reachable


def test_ik_toward_from_inside_the_straight_margin_may_leave_it_but_not_go_straighter():
    from app.kinematics import straight_margin

    margin = math.radians(2.0)
    home = LEG.fk(np.zeros(4)).foot
    hip = home / np.linalg.norm(home)
    # Where a jog may take the leg: 1.2° short of straight, inside the margin.
    q = np.array(LEG.ik_one(hip * (LEG.femur + LEG.tibia) * math.cos(math.radians(0.6)), 0.0).inputs)
    st = LEG.fk(q)
    inside = straight_margin(tuple(st.virtual), psi0=LEG.psi0)
    assert 0.0 < inside < margin
    inward = st.foot - 0.004 * hip
    fraction, point = LEG.ik_toward(st.foot, inward, 0.0, near=q, leg_margin=margin)
    assert fraction == 1.0 and point.reachable
    outward = st.foot + 0.004 * hip
    fraction, point = LEG.ik_toward(st.foot, outward, 0.0, near=q, leg_margin=margin)
    assert fraction < 1.0
    assert straight_margin(point.virtual, psi0=LEG.psi0) >= inside - 1e-9


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 5))])
def test_bad_shapes_raise(bad):
    with pytest.raises(ValueError, match="shape"):
        LEG.fk(bad)


def test_pulses_are_clamped_to_the_calibration():
    pulses = LEG.pulses_us(np.radians([[0, 0, 0, 0], [200, -200, 1e6, -1e6]]))
    np.testing.assert_allclose(pulses[0], 1500.0)
    assert np.all(pulses >= LEG.pulse_min_us) and np.all(pulses <= LEG.pulse_max_us)
    q = np.radians([3.0, -7.0, 11.0, 20.0])
    np.testing.assert_allclose(LEG.inputs_from_pulses_us(LEG.pulses_us(q)), q, atol=1e-12)
