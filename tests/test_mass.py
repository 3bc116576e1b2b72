"""The leg's mass model and the URDF's inertials: masses add up to the leg file's, inertias are
physical, the closed-form centre of mass agrees with the URDF's own kinematics, and physics
engines load the model."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from app.kinematics import Leg
from app.legfile import RANGES, LegFileError, default_leg_path, parse_leg
from app.model import packaged_urdf, write_model
from app.model.mass import mass_model
from app.study.keys import Base, Scaling, build

LEG = Leg()
STROKE = float(np.degrees(LEG.stroke[0]))
angles = st.floats(-STROKE, STROKE, allow_nan=False)
inputs_in_stroke = st.lists(angles, min_size=4, max_size=4).map(np.radians)


@pytest.fixture(scope="module")
def urdf() -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(packaged_urdf()), load_meshes=False)


def test_masses_in_the_urdf_add_up_to_the_leg_file(urdf):
    masses = {link.name: link.inertial.mass for link in urdf.robot.links if link.inertial is not None}
    assert len(masses) == len(mass_model(LEG).links) == 13
    assert sum(masses.values()) == pytest.approx(LEG.spec.mass_g * 1e-3, rel=1e-8)
    assert LEG.spec.mass_g == 18.9
    # The servos sit in the body link: it carries most of the leg.
    assert masses["body"] > 0.8 * sum(masses.values())
    assert all(m > 0 for m in masses.values())


def test_inertias_are_physical(urdf):
    for link in urdf.robot.links:
        if link.inertial is None:
            continue
        inertia = link.inertial.inertia
        np.testing.assert_allclose(inertia, inertia.T)
        principal = np.linalg.eigvalsh(inertia)
        assert principal.min() > 0.0, link.name
        a, b, c = principal
        # Triangle inequality of principal moments (a ≤ b ≤ c): c ≤ a + b.
        assert c <= a + b + 1e-12 * c, link.name


def test_every_drawn_link_has_a_collision_box(urdf):
    for link in urdf.robot.links:
        if link.visuals:
            (collision,) = link.collisions
            assert collision.geometry.box is not None and np.all(collision.geometry.box.size > 0)


def test_a_heavier_leg_file_scales_every_link(tmp_path):
    text = default_leg_path().read_text().replace("mass_g = 18.9", "mass_g = 30.0")
    leg = Leg(parse_leg(text, source="heavy.toml"))
    heavy, light = mass_model(leg), mass_model(LEG)
    assert heavy.total_kg == pytest.approx(0.030, rel=1e-12)
    for name, link in heavy.links.items():
        assert link.mass_kg / light.links[name].mass_kg == pytest.approx(30.0 / 18.9, rel=1e-9)
    write_model(leg, tmp_path)
    model = yourdfpy.URDF.load(str(tmp_path / "urdf" / "antleg.urdf"), load_meshes=False)
    total = sum(link.inertial.mass for link in model.robot.links if link.inertial is not None)
    assert total == pytest.approx(0.030, rel=1e-8)


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "'heavy'", "1e5"])
def test_bad_mass_is_one_line(value):
    with pytest.raises(LegFileError) as info:
        parse_leg(f"mass_g = {value}\n", source="leg.toml")
    message = str(info.value)
    assert message.startswith("leg.toml: ") and "mass_g" in message and "\n" not in message


def _urdf_com(urdf: yourdfpy.URDF, inputs: np.ndarray) -> np.ndarray:
    """The leg's centre of mass from the URDF: every link's inertial origin through its FK."""
    positions = LEG.joint_positions(inputs)
    urdf.update_cfg(np.full(len(urdf.actuated_joint_names), 2.5))
    urdf.update_cfg(np.array([positions[name] for name in urdf.actuated_joint_names]))
    total, weighted = 0.0, np.zeros(3)
    for link in urdf.robot.links:
        if link.inertial is None:
            continue
        frame = urdf.get_transform(link.name)
        com = frame[:3, :3] @ link.inertial.origin[:3, 3] + frame[:3, 3]
        total += link.inertial.mass
        weighted += link.inertial.mass * com
    return weighted / total


@given(inputs_in_stroke)
@settings(max_examples=40, deadline=None)
def test_closed_form_centre_of_mass_matches_the_urdf(inputs):
    urdf = yourdfpy.URDF.load(str(packaged_urdf()), load_meshes=False)
    # Away from the straight leg, where the leg plane (and the parallelogram's links) is defined.
    if float(LEG.margins(inputs).leg) < 1e-3:
        return
    np.testing.assert_allclose(mass_model(LEG).com(inputs), _urdf_com(urdf, inputs), atol=1e-9)


def test_centre_of_mass_moves_with_the_pose():
    model = mass_model(LEG)
    q = np.radians([[0, 0, 0, 0], [20, 20, 20, 20], [10, -10, 10, -10]])
    com = model.com(q)
    assert com.shape == (3, 3)
    assert np.linalg.norm(com[1] - com[0]) > 1e-5
    np.testing.assert_allclose(com[0], model.neutral_com(), atol=1e-12)


def test_mujoco_loads_and_steps_the_urdf():
    import mujoco  # the test extra installs it

    model = mujoco.MjModel.from_xml_path(str(packaged_urdf()))
    data = mujoco.MjData(model)
    for _ in range(50):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    # The root link is welded to the world; every moving body has its own mass.
    links = mass_model(LEG).links
    moving = sum(link.mass_kg for name, link in links.items() if name != "body")
    assert float(model.body_mass[1:].sum()) == pytest.approx(moving, rel=1e-6)


def _principal_ok(inertia: np.ndarray) -> bool:
    a, b, c = np.linalg.eigvalsh(inertia)
    return bool(a > 0.0 and c <= a + b + 1e-12 * c)


@given(st.floats(0.1, 2.0), st.floats(1.0, 3.0))
@settings(max_examples=15, deadline=None)
def test_every_size_of_leg_has_physical_inertias_and_its_stated_mass(scale, mass_exponent):
    # The study's `scale` with masses ~ size^e: every link keeps its share of the mass, its
    # inertia grows as size^(e + 2), and its principal moments are positive and a triangle.
    # (trimesh's absolute merge tolerance once broke the thin shafts below 0.5x.)
    mass_k = scale**mass_exponent
    assume(LEG.spec.mass_g * mass_k >= RANGES["mass_g"][0])  # the leg file's lightest leg
    scaling = Scaling(mass_exponent=mass_exponent, torque_exponent=3)
    point = build(Base.default(), {"scale": scale}, scaling=scaling)
    small, paper = mass_model(Leg(point.leg)), mass_model(LEG)
    assert small.total_kg == pytest.approx(LEG.spec.mass_g * 1e-3 * mass_k, rel=1e-9)
    for name, link in small.links.items():
        ref = paper.links[name]
        assert _principal_ok(link.inertia), (scale, name, np.linalg.eigvalsh(link.inertia))
        assert link.mass_kg == pytest.approx(ref.mass_kg * mass_k, rel=1e-6), name
        expected = ref.inertia * mass_k * scale**2
        np.testing.assert_allclose(link.inertia, expected, rtol=1e-5, atol=1e-9 * expected.max())
        np.testing.assert_allclose(link.com, ref.com * scale, rtol=1e-6, atol=1e-9 * scale)
