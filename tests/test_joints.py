"""`Leg.joint_positions`: the closed form against rotation matrices built joint by joint."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from app.kinematics import Leg
from app.kinematics.joints import ACTUATED_JOINT_NAMES, JOINT_NAMES, MIMIC_JOINTS, joint_positions
from app.legfile import parse_leg

LEG = Leg()
STROKE_DEG = float(np.degrees(LEG.stroke[0]))
E_Y = np.array([0.0, 1.0, 0.0])
K, H = math.sqrt(3.0) / 2.0, 0.5

inputs_in_stroke = st.lists(st.floats(-STROKE_DEG, STROKE_DEG, allow_nan=False), min_size=4, max_size=4).map(
    lambda q: np.radians(q)
)


def rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def chain(leg, j):
    """Every link's rotation and the loop points, composed from the joint values one by one."""
    f, c = leg.frame_f, leg.frame_c
    d10, d20 = f[0], c[0]
    n0 = np.cross(d10, d20) / np.linalg.norm(np.cross(d10, d20))
    axes = {1: f.T @ (0, K, H), 2: f.T @ (0, -K, H), 4: c.T @ (0, K, H), 3: c.T @ (0, -K, H)}
    distal = {ch: rot(E_Y, j[f"input_{ch}"]) @ rot(axes[ch], j[f"arc_{ch}"]) for ch in (1, 2, 3, 4)}
    femur = distal[1] @ rot(d10, j["femur_roll"])
    crank = distal[4] @ rot(d20, j["crank_roll"])
    tibia = femur @ rot(n0, j["knee"])
    coupler = crank @ rot(n0, j["coupler_pivot"])
    b1 = femur @ (leg.femur * d10)
    b2 = crank @ (leg.crank * d20)
    return {
        "distal": distal,
        "femur": femur,
        "crank": crank,
        "tibia": tibia,
        "coupler": coupler,
        "n0": n0,
        "c2_tibia": b1 + tibia @ (leg.crank * d20),
        "c2_coupler": b2 + coupler @ (leg.femur * d10),
        "foot": b1 + tibia @ (-leg.tibia * d20),
    }


def check_closes(leg, inputs, tol=1e-12, *, axes=True):
    j = leg.joint_positions(inputs)
    ch = chain(leg, j)
    state = leg.fk(inputs)
    n = np.cross(state.d1, state.d2)
    n /= np.linalg.norm(n)
    d10, d20 = leg.frame_f[0], leg.frame_c[0]
    # Both distal arcs of each five-bar end on its output axis.
    for k in (1, 2):
        np.testing.assert_allclose(ch["distal"][k] @ d10, state.d1, atol=tol)
    for k in (3, 4):
        np.testing.assert_allclose(ch["distal"][k] @ d20, state.d2, atol=tol)
    # The rolls put every parallelogram axis on the leg-plane normal.
    for link in ("femur", "crank", "tibia", "coupler"):
        if axes:
            np.testing.assert_allclose(ch[link] @ ch["n0"], n, atol=tol)
    np.testing.assert_allclose(ch["femur"] @ d10, state.d1, atol=tol)
    np.testing.assert_allclose(ch["c2_tibia"], ch["c2_coupler"], atol=tol)
    np.testing.assert_allclose(ch["foot"], state.foot, atol=tol)
    assert j["knee"] == pytest.approx(float(state.virtual[3]), abs=1e-12)


@given(inputs_in_stroke)
@settings(max_examples=300, deadline=None)
def test_every_loop_closes_over_the_stroke_box(inputs):
    # Near the straight leg its plane is barely defined (exactly straight, not at all): the
    # error of the axes grows as 1/sin ψ while the points still meet.
    margin = float(LEG.margins(inputs).leg)
    check_closes(LEG, inputs, 1e-12 if margin > 1e-3 else 1e-9, axes=margin > 1e-6)


@given(inputs_in_stroke, st.lists(st.floats(-1e-4, 1e-4), min_size=4, max_size=4))
@settings(max_examples=200, deadline=None)
def test_values_are_continuous_away_from_the_straight_leg(inputs, step):
    """A step of 1e-4 rad moves every joint by little, wherever the leg is not near straight."""
    nearby = inputs + np.array(step)
    assume(min(float(LEG.margins(inputs).leg), float(LEG.margins(nearby).leg)) > 0.05)
    a, b = LEG.joint_positions(inputs), LEG.joint_positions(nearby)
    for name in JOINT_NAMES:
        change = (b[name] - a[name] + math.pi) % (2 * math.pi) - math.pi
        assert abs(change) < 1e-2, name


def test_exactly_straight_leg_is_defined():
    """Knee flexion (+ + − −) at 22.5° makes ψ = 180°: values are finite and the points meet."""
    inputs = np.radians([22.5, 22.5, -22.5, -22.5])
    assert float(LEG.margins(inputs).leg) < 1e-9
    j = LEG.joint_positions(inputs)
    assert all(math.isfinite(v) for v in j.values())
    assert j["knee"] == pytest.approx(math.pi - LEG.psi0)
    check_closes(LEG, inputs, 1e-9, axes=False)
    # The plane taken is θ3 = 0's, the same for femur and crank, so the knee axes still agree.
    ch = chain(LEG, j)
    for link in ("femur", "crank", "tibia", "coupler"):
        np.testing.assert_allclose(ch[link] @ ch["n0"], (0.0, -1.0, 0.0), atol=1e-9)


@given(inputs_in_stroke)
@settings(max_examples=50, deadline=None)
def test_loops_close_for_another_leg(inputs):
    other = Leg(
        parse_leg(
            "[geometry]\nfemur_mm = 31\ntibia_mm = 22\ncrank_mm = 4.5\n"
            "femur_neutral_deg = -70\nknee_neutral_deg = 100\n"
        )
    )
    check_closes(other, inputs)


def test_neutral_pose_is_all_zero():
    j = LEG.joint_positions(np.zeros(4))
    assert list(j) == list(JOINT_NAMES)
    assert all(v == 0.0 for v in j.values())


@given(st.floats(-STROKE_DEG, STROKE_DEG, allow_nan=False))
def test_in_phase_inputs_turn_the_leg_rigidly(q_deg):
    """All four inputs equal: the whole mechanism turns about the input axis, nothing bends."""
    q = math.radians(q_deg)
    j = LEG.joint_positions([q, q, q, q])
    for name in JOINT_NAMES:
        expected = q if name.startswith("input_") else 0.0
        assert j[name] == pytest.approx(expected, abs=1e-12)


def test_reference_values():
    """KINEMATICS.md's abduction case: Δ = ±10° per five-bar, arc_a = −atan2(2 sin Δ, cos Δ)."""
    j = LEG.joint_positions(np.radians([10, -10, 10, -10]))
    arc = math.degrees(math.atan2(2 * math.sin(math.radians(10)), math.cos(math.radians(10))))
    assert math.degrees(j["arc_1"]) == pytest.approx(-arc)
    assert math.degrees(j["arc_2"]) == pytest.approx(arc)
    # SFB-C: a = channel 4 at −10°, b = channel 3 at +10°, so Δ = −10°.
    assert math.degrees(j["arc_4"]) == pytest.approx(arc)
    assert math.degrees(j["arc_3"]) == pytest.approx(-arc)
    assert math.degrees(j["knee"]) == pytest.approx(2.0042, abs=1e-4)


def test_mimic_and_actuated_names():
    j = LEG.joint_positions(np.radians([20, -5, 12, -30]))
    for name, (source, multiplier) in MIMIC_JOINTS.items():
        assert j[name] == pytest.approx(multiplier * j[source])
    assert tuple(n for n in JOINT_NAMES if n not in MIMIC_JOINTS) == ACTUATED_JOINT_NAMES


def test_scalar_results_are_plain_floats_and_batches_match():
    rng = np.random.default_rng(7)
    q = rng.uniform(-LEG.stroke, LEG.stroke, size=(3, 5, 4))
    batch = joint_positions(LEG, q)
    for name in JOINT_NAMES:
        assert batch[name].shape == (3, 5)
    for idx in np.ndindex(3, 5):
        one = LEG.joint_positions(q[idx])
        assert all(type(v) is float for v in one.values())
        for name in JOINT_NAMES:
            assert one[name] == pytest.approx(float(batch[name][idx]), abs=1e-14)
    # The batch owns its arrays: changing the inputs afterwards changes nothing.
    before = batch["input_1"].copy()
    q[..., 0] += 1.0
    np.testing.assert_array_equal(batch["input_1"], before)
    assert LEG.joint_positions((0.1, 0.2, 0.3, 0.4)) == LEG.joint_positions(np.array([0.1, 0.2, 0.3, 0.4]))


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 5)), 0.0])
def test_wrong_shapes_are_refused(bad):
    with pytest.raises(ValueError, match="shape"):
        LEG.joint_positions(bad)
