"""The leg file: defaults, validation messages that name the file and key, derived values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.kinematics import Leg
from app.legfile import LegFileError, default_leg_path, load_leg, parse_leg


def test_default_leg_file_matches_the_kinematics_defaults():
    spec = load_leg()
    g = spec.geometry
    assert (g.femur_mm, g.tibia_mm, g.crank_mm, g.femur_neutral_deg, g.knee_neutral_deg) == (
        25.0,
        25.0,
        6.0,
        -45.0,
        135.0,
    )
    assert spec.limits.strokes_deg() == (34.0,) * 4
    assert [c.controller_channel for c in spec.channel.all()] == [0, 1, 2, 3]
    assert default_leg_path().is_file() and spec.source == str(default_leg_path())


def test_an_empty_file_is_the_default_leg():
    empty = Leg(parse_leg(""))
    default = Leg()
    np.testing.assert_allclose(empty.fk(np.zeros(4)).foot, default.fk(np.zeros(4)).foot)
    np.testing.assert_allclose(empty.torque, default.torque)


def test_four_strokes_and_explicit_torque(tmp_path):
    path = tmp_path / "leg.toml"
    path.write_text("[limits]\nstroke_deg = [30, 31, 32, 33]\ntorque_nm = 0.01\n")
    leg = Leg.from_file(path)
    np.testing.assert_allclose(np.degrees(leg.stroke), [30, 31, 32, 33])
    np.testing.assert_allclose(leg.torque, 0.01)


def test_default_torque_gives_half_a_newton_for_any_geometry():
    leg = Leg(parse_leg("[geometry]\nfemur_mm = 30\ntibia_mm = 20\n"))
    assert math.isclose(float(leg.force_capability(np.zeros(4))), 0.5, rel_tol=1e-12)


def test_geometry_reaches_the_kinematics():
    leg = Leg(parse_leg("[geometry]\nfemur_mm = 30\ntibia_mm = 20\n"))
    foot = leg.fk(np.zeros(4)).foot
    np.testing.assert_allclose(foot, 0.030 * leg.d1_neutral - 0.020 * leg.d2_neutral)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[geometry]\nfemur_mm = 'long'\n", "geometry.femur_mm"),
        ("[geometry]\nfemur_mm = -1\n", "`femur_mm` must be > 0"),
        ("[geometry]\ntibia_mm = 0\n", "`tibia_mm` must be > 0"),
        ("[geometry]\nknee_neutral_deg = 180\n", "knee_neutral_deg"),
        ("[geometry]\nfemur_length = 3\n", "unknown key `femur_length`"),
        ("colour = 'red'\n", "unknown key `colour`"),
        ("[limits]\nstroke_deg = [30, 30]\n", "one number or four"),
        ("[limits]\nstroke_deg = -5\n", "`stroke_deg` must be > 0"),
        ("[channel.2]\ncontroller_channel = 1\nmin_pulse_us = 2000\nmax_pulse_us = 1000\n", "channel.2"),
        ("[channel.3]\ncontroller_channel = 2\ndirection = 0\n", "`direction` must be 1 or -1"),
        ("[channel.5]\ncontroller_channel = 4\n", "unknown key `5`"),
        ("[channel.1]\ncontroller_channel = 1\n", "must differ between channels"),
        ("[geometry\n", "not valid TOML"),
        ("source = 'x'\n", "unknown key `source`"),
    ],
)
def test_bad_leg_files_name_the_file_and_the_key(text, expected):
    with pytest.raises(LegFileError) as info:
        parse_leg(text, source="my_leg.toml")
    message = str(info.value)
    assert message.startswith("my_leg.toml: ") and expected in message
    assert "\n" not in message


def test_missing_file_is_one_clear_line(tmp_path):
    with pytest.raises(LegFileError, match="cannot read leg file"):
        load_leg(tmp_path / "nope.toml")


def test_digest_follows_the_content():
    a, b = parse_leg("name = 'a'\n"), parse_leg("name = 'b'\n")
    assert a.digest != b.digest and parse_leg("name = 'a'\n").digest == a.digest
