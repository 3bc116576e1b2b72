"""The MJCF model: the standing robot is the kinematics' robot, its loops are closed, its servos
hear what the boards would be sent."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import msgspec
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.hexapod.robot import Robot
from app.hexapod.robotfile import load_robot
from app.kinematics import Leg
from app.legfile import RANGES, LegFileError, parse_leg
from app.model.meshes import Drawing, link_origins
from app.model.urdf import ROOT_LINK, collision_boxes, urdf_text
from app.physics.mjcf import FOOT_RADIUS, ModelOptions, mjcf_text, name_of
from app.physics.servo import ServoBank
from app.physics.sim import SimulationDiverged, Simulator
from app.study.keys import Base, Scaling, build


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.default()


@pytest.fixture(scope="module")
def standing(robot: Robot) -> Simulator:
    """Assembled at rest, then standing 0.2 s under gravity."""
    sim = Simulator(robot)
    sim.drive(sim.standing_inputs, 0.2)
    return sim


def test_assembled_feet_are_the_kinematics_feet(robot):
    sim = Simulator(robot)
    # Every foot where each leg's FK through its mount puts it, and on the standing points.
    fk = robot.fk_world(sim.body_pose(), sim.inputs())
    assert np.abs(sim.feet() - fk).max() < 1e-6
    # The servos stand at the standing inputs as quarter-µs pulses carry them (±0.011°).
    assert np.abs(sim.feet() - robot.standing_feet_world).max() < 1e-5
    assert sim.loop_gap() < 1e-9


def test_standing_under_gravity_feet_follow_fk_and_loops_hold(robot, standing):
    fk = robot.fk_world(standing.body_pose(), standing.inputs())
    assert np.abs(standing.feet() - fk).max() < 1e-6
    assert standing.loop_gap() < 1e-6
    # The six feet carry the whole weight, and nothing else touches the ground.
    forces = standing.foot_forces()
    assert forces[:, 2].sum() == pytest.approx(robot.weight_n, rel=1e-3)
    assert not standing.belly_down()
    # Left and right mirror each other: the right feet's loads equal the left ones'.
    right, left = [0, 1, 2], [5, 4, 3]
    assert np.allclose(forces[right, 2], forces[left, 2], rtol=1e-3)


def test_model_masses_are_the_robot_file_and_mass_model(robot, standing):
    total = float(standing.model.body_mass.sum())
    assert total == pytest.approx(robot.total_mass_kg, rel=1e-6)


def test_tibia_box_ends_at_the_foot():
    leg = Leg()
    centre, size = collision_boxes(leg)["tibia"]
    origins = link_origins(Drawing.of(leg))
    foot = origins["foot"] - origins["tibia"]
    assert centre[2] - size[2] / 2 == pytest.approx(foot[2], abs=1e-12)
    # The URDF carries the same box.
    root = ET.fromstring(urdf_text(leg).split("\n", 1)[1])
    box = root.find("link[@name='tibia']/collision/geometry/box")
    origin = root.find("link[@name='tibia']/collision/origin")
    z = float(origin.get("xyz").split()[2]) - float(box.get("size").split()[2]) / 2
    assert z == pytest.approx(foot[2], abs=1e-9)


def test_every_loop_is_two_connects_and_every_shaft_a_limited_servo(robot):
    root = ET.fromstring(mjcf_text(robot))
    # One connect per five-bar cut, two on the parallelogram's.
    assert len(root.findall("equality/connect")) == 6 * (1 + 1 + 2)
    servos = root.findall("actuator/position")
    assert len(servos) == 24
    for servo, torque in zip(servos, robot.torque_limits.reshape(24), strict=True):
        lo, hi = (float(v) for v in servo.get("forcerange").split())
        assert (lo, hi) == pytest.approx((-torque, torque))
    assert root.find("worldbody/body/freejoint") is not None
    feet = [g for g in root.iter("geom") if g.get("type") == "sphere"]
    assert len(feet) == 6 and all(float(g.get("size")) == FOOT_RADIUS for g in feet)


def test_a_non_finite_state_is_refused(robot):
    sim = Simulator(robot)
    sim.data.qvel[10] = math.nan
    with pytest.raises(SimulationDiverged, match="non-finite"):
        sim.drive(sim.standing_inputs, 0.01)


def test_the_servo_hears_the_pulse_limits_of_its_calibration():
    spec = load_robot()
    text = "[channel.1]\ncontroller_channel = 0\nmax_pulse_us = 1550.0\n"
    leg = parse_leg(text)
    narrow = Robot(msgspec.structs.replace(spec, legs=(leg,) * 6))
    bank = ServoBank(narrow)
    q = np.zeros((6, 4))
    q[:, 0] = math.radians(10.0)
    bank.command(q)
    bank.advance(1.0)
    # 10° asks 1611 µs; the calibration clamps it to 1550 µs = 4.5°.
    assert math.degrees(bank.setpoint[0, 0]) == pytest.approx(50.0 / 11.111, abs=0.03)


@settings(max_examples=40, deadline=None)
@given(
    key=st.sampled_from(["stiffness_nm_per_deg", "top_speed_deg_s", "deadband_us"]),
    value=st.one_of(st.sampled_from([math.nan, math.inf, -math.inf]), st.floats(-1e9, 1e9)),
)
def test_servo_keys_are_checked(key, value):
    lo, hi, _ = RANGES[key]
    text = f"[servo]\n{key} = {value!r}\n"
    if math.isfinite(value) and lo <= value <= hi:
        assert getattr(parse_leg(text).servo, key) == value
    else:
        with pytest.raises(LegFileError, match=key) as info:
            parse_leg(text)
        assert "\n" not in str(info.value)


@pytest.mark.parametrize(("scale", "mass_exponent"), [(0.1, 2.0), (0.25, 3.0), (0.5, 3.0), (2.0, 3.0)])
def test_mujoco_compiles_the_hexapod_at_every_size(scale, mass_exponent):
    # MuJoCo's compiler checks every body's inertia (positive, A + B >= C): at 0.5x and 0.25x
    # it once refused the input shafts'.
    import mujoco

    scaling = Scaling(mass_exponent=mass_exponent, torque_exponent=3)
    point = build(Base.default(), {"scale": scale}, scaling=scaling)
    model = mujoco.MjModel.from_xml_string(mjcf_text(point.robot))
    legs = sum(m.total_kg for m in point.robot.mass_models)
    assert float(model.body_mass.sum()) == pytest.approx(legs + point.robot.body_mass_kg, rel=1e-6)
    assert np.all(model.body_inertia[1:] > 0.0)


def test_mujoco_holds_the_mass_models_inertia_tensors(robot):
    # The inertials are written as principal moments and axes: rebuilt, they are the tensors.
    import mujoco

    model = mujoco.MjModel.from_xml_string(mjcf_text(robot))
    k = 2  # a mirrored leg: its tensors are turned through a reflection
    assert np.linalg.det(robot.mount_rotation[k]) < 0
    for name, link in robot.mass_models[k].links.items():
        body = model.body(f"leg{k + 1}_{name}")
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, body.iquat)
        rot = rot.reshape(3, 3)
        tensor = rot @ np.diag(body.inertia) @ rot.T
        mount = robot.mount_rotation[k]
        expected = mount @ link.inertia @ mount.T
        np.testing.assert_allclose(tensor, expected, rtol=0, atol=1e-6 * link.inertia.max())


def _contact_by_contact(sim: Simulator) -> tuple[np.ndarray, bool]:
    """The ground's force on each foot and the belly's touch, read from `MjData`'s contacts one
    by one (`mj_contactForce`, each contact frame turned into the world)."""
    m, d = sim.model, sim.data
    ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    feet = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name_of(k, "foot")) for k in range(6)]
    base = {
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b)
        for b in [ROOT_LINK] + [name_of(k, ROOT_LINK) for k in range(6)]
    }
    out, belly, wrench = np.zeros((6, 3)), False, np.zeros(6)
    for i in range(d.ncon):
        g1, g2 = (int(g) for g in d.contact.geom[i])
        if ground not in (g1, g2):
            continue
        other = g2 if g1 == ground else g1
        belly |= int(m.geom_bodyid[other]) in base
        if other in feet:
            mujoco.mj_contactForce(m, d, i, wrench)
            force = d.contact.frame[i].reshape(3, 3).T @ wrench[:3]  # from geom1 onto geom2
            out[feet.index(other)] += force if g1 == ground else -force
    return out, belly


def test_the_foot_and_belly_sensors_read_what_the_contacts_say(robot, standing):
    # Standing on six feet, and lying on its belly with its legs folded up by weak servos.
    forces, belly = _contact_by_contact(standing)
    assert np.allclose(standing.foot_forces(), forces, rtol=1e-12, atol=1e-15) and not belly
    assert not standing.belly_down()
    weak = Simulator(robot, ModelOptions(torque_scale=0.02))
    for _ in range(20):
        weak.drive(weak.standing_inputs, 0.02)
    forces, belly = _contact_by_contact(weak)
    assert belly and weak.belly_down()
    assert np.allclose(weak.foot_forces(), forces, rtol=1e-12, atol=1e-15)


def test_only_the_feet_belly_and_servo_stacks_can_touch_the_ground(robot, standing):
    # What `belly_down` counts on: the ground's contacts the feet do not account for are the
    # belly box's or a servo stack's.
    m = standing.model
    ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    touching = {
        g
        for g in range(m.ngeom)
        if g != ground
        and (m.geom_contype[g] & m.geom_conaffinity[ground] or m.geom_conaffinity[g] & m.geom_contype[ground])
    }
    feet = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name_of(k, "foot")) for k in range(6)}
    bodies = [ROOT_LINK] + [name_of(k, ROOT_LINK) for k in range(6)]
    base = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in bodies}
    assert feet < touching and touching - feet == {g for g in range(m.ngeom) if m.geom_bodyid[g] in base}
