"""Gaits walked in the physics: strong servos follow the command, weak ones collapse, one seed
gives one result, the figures converge at half the step."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.bench import SECTIONS
from app.bench import physics as bench_physics
from app.hexapod.gait import GAITS
from app.hexapod.play import CSV_COLUMNS
from app.hexapod.robot import Robot
from app.kinematics import Leg
from app.physics.export import SIM_COLUMNS, sim_csv
from app.physics.mjcf import ModelOptions
from app.physics.sweep import bisect, with_body_mass
from app.physics.walk import (
    LOADED_N,
    LOADED_SHARE,
    Figures,
    dynamic_margin,
    dynamic_margins,
    figures,
    simulate,
)
from app.study.file import parse_study
from app.study.keys import Base, Scaling, build
from app.study.plan import make_plan

TRIPOD = GAITS["tripod"]


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.default()


@pytest.fixture(scope="module")
def tripod(robot: Robot) -> Figures:
    return figures(robot, TRIPOD, cycles=1.5)


def test_default_robot_walks_converged_with_closed_loops(tripod):
    run = tripod.run
    assert not run.fell and run.walks
    assert tripod.converged
    assert abs(run.travel_m - tripod.half.travel_m) < 0.05 * run.commanded_travel_m
    assert run.loop_gap_m < 5e-6 and tripod.half.loop_gap_m < 5e-6
    # It sags under its weight, but by millimetres, not centimetres.
    assert 0.035 < run.body_height_min_m < run.body_height_mean_m < 0.042
    d = tripod.to_dict()
    for key in (
        "commanded_travel_mm",
        "travel_mm",
        "travel_ratio",
        "body_height_mean_mm",
        "body_height_min_mm",
        "max_roll_deg",
        "max_pitch_deg",
        "saturated_fraction",
        "stance_slip_mm",
        "loop_gap_mm",
        "fell",
        "dt_s",
        "realtime_factor",
        "converged",
    ):
        assert key in d
    assert d["half_step"]["dt_s"] == pytest.approx(d["dt_s"] / 2)
    assert 0.0 <= d["saturated_fraction"] <= 1.0


def test_ten_times_the_torque_follows_the_commanded_walk(robot):
    run = simulate(robot, TRIPOD, cycles=1.5, options=ModelOptions(torque_scale=10.0))
    assert not run.fell
    # Within a millimetre: the body lags a steady 0.5-0.7 mm, as at 1x (the feet land a little
    # short), which over 1.5 cycles' 28 mm is 2.6 %.
    assert abs(run.travel_m - run.commanded_travel_m) <= 1e-3
    assert run.saturated_fraction == 0.0


def test_a_tenth_of_the_torque_collapses_and_says_so(robot):
    run = simulate(robot, TRIPOD, cycles=1.5, options=ModelOptions(torque_scale=0.1))
    assert run.fell and run.fell_reason == "belly on the ground"
    assert run.fell_t_s is not None and 0.0 < run.fell_t_s < 1.0
    assert not run.walks


def test_one_seed_gives_one_result_and_another_seed_another(robot):
    a, b, c = (simulate(robot, TRIPOD, cycles=0.5, seed=s) for s in (7, 7, 8))
    assert a.travel_m == b.travel_m and a.body_height_min_m == b.body_height_min_m
    assert all(np.array_equal(x.feet, y.feet) for x, y in zip(a.samples, b.samples, strict=True))
    assert a.travel_m != c.travel_m


def test_a_heavy_body_is_carried_worse(robot):
    light = simulate(robot, TRIPOD, cycles=1.0)
    heavy = simulate(with_body_mass(robot, 40.0), TRIPOD, cycles=1.0)
    assert heavy.body_height_mean_m < light.body_height_mean_m
    assert heavy.saturated_fraction > light.saturated_fraction


def test_export_has_plays_columns_then_the_simulated_ones(tripod):
    rows = list(csv.reader(io.StringIO(sim_csv(tripod.run))))
    assert tuple(rows[0]) == CSV_COLUMNS + SIM_COLUMNS
    assert len(rows) == len(tripod.run.samples) + 1
    last = dict(zip(rows[0], rows[-1], strict=True))
    pose = tripod.run.samples[-1].pose
    assert float(last["sim_body_x_mm"]) == pytest.approx(pose.x * 1e3, abs=1e-6)
    assert float(last["body_x_mm"]) == pytest.approx(tripod.run.samples[-1].commanded.x * 1e3, abs=1e-6)


def test_bisect_finds_the_edge():
    assert bisect(lambda x: x <= 0.7, 0.0, 1.0, steps=12) == pytest.approx(0.7, abs=1e-3)
    # The edge from the other side: large walks, small fails.
    assert bisect(lambda x: x >= 0.25, 1.0, 0.0, steps=12) == pytest.approx(0.25, abs=1e-3)


@settings(max_examples=60, deadline=None)
@given(
    loads=st.lists(st.floats(0.02, 5.0), min_size=6, max_size=6),
    feet_xy=st.lists(st.tuples(st.floats(-0.1, 0.1), st.floats(-0.1, 0.1)), min_size=6, max_size=6),
)
def test_centre_of_pressure_of_pushing_feet_lies_in_their_polygon(loads, feet_xy):
    feet = np.column_stack([np.array(feet_xy), np.zeros(6)])
    forces = np.zeros((6, 3))
    forces[:, 2] = loads
    margin = dynamic_margin(feet, forces)
    # A weighted mean of the corners cannot leave their hull.
    assert margin >= -1e-9 or math.isclose(margin, 0.0, abs_tol=1e-9)


def test_no_loaded_foot_has_no_margin():
    assert dynamic_margin(np.zeros((6, 3)), np.zeros((6, 3))) == -math.inf


def test_bench_section_measures_the_point_beside_bare_stepping_and_the_loop():
    assert "physics" in SECTIONS
    figures_ = {f.key: f for f in bench_physics.run(Leg(), quick=True)}
    point, bare = figures_["physics_realtime_factor"], figures_["physics_bare_realtime_factor"]
    loop = figures_["physics_loop_realtime_factor"]
    assert point.value > 0 and bare.value > 0 and loop.value > 0 and point.target == ">= 3"
    # Each share is against the bare runs beside it, not the run's mean bare rate: positive,
    # finite, and the 3-seed point (a physics answer is given over seeds) carries the issue's
    # target; a seed alone is reported beside it.
    share = figures_["physics_point_over_bare"]
    seeds = figures_["physics_seeds_point_over_bare"]
    assert share.target == "" and seeds.target == ">= 0.8"
    for key in ("point", "seeds_point", "sim_point", "planned"):
        value = figures_[f"physics_{key}_over_bare"].value
        assert math.isfinite(value) and value > 0, key
    assert figures_["physics_point_over_loop"].value == pytest.approx(point.value / loop.value)
    assert figures_["physics_bare_standing_realtime_factor"].value > 0
    # The plan's CPU per tick, and its share of the 3-seed point it is part of.
    assert figures_["physics_plan_tick_ms"].value > 0 and 0 < figures_["physics_plan_share"].value < 1


def test_dynamic_margins_of_many_ticks_are_each_ticks_margin():
    # Random feet and loads, with ticks where feet share a point, stand on one line or
    # fewer than three carry load: every margin is `dynamic_margin`'s, to the bit.
    rng = np.random.default_rng(11)
    n = 3000
    feet = rng.uniform(-0.15, 0.15, (n, 6, 3))
    forces = rng.uniform(-0.5, 2.0, (n, 6, 3))
    feet[::7, 1] = feet[::7, 0]
    feet[::11, 2, :2] = 0.5 * (feet[::11, 0, :2] + feet[::11, 1, :2])
    forces[::5, :4, 2] = 0.0
    forces[::13, :, 2] = 0.0
    margins = dynamic_margins(feet, forces)
    each = np.array([dynamic_margin(feet[t], forces[t]) for t in range(n)])
    assert np.array_equal(margins, each)
    assert np.isinf(margins).any() and (margins > 0).any() and (margins < 0).any()


def test_a_quarter_size_hexapods_feet_count_as_loaded_by_their_share_of_its_weight():
    # The 0.25× hexapod of docs/study.md (masses ~ size³, torque ~ size³ × 0.3) weighs 19 mN:
    # its feet push a few mN each, less than the default robot's 0.01 N threshold.
    spec = parse_study(
        'measure = ["sim"]\n[vary]\nscale = [0.25]\ntorque_scale = [0.3]\n'
        '[scaling]\nmass_exponent = 3\ntorque_exponent = 3\n[fixed]\ngait = "tripod"\n'
    )
    task = make_plan(spec, Base.default()).tasks[0]
    point = build(task.base, task.all_values(), scaling=Scaling(**task.scaling))
    run = simulate(
        point.robot, point.walk.gait, velocity=point.walk.velocity, cycles=1.0, options=point.options
    )
    assert not run.fell and math.isfinite(run.min_dynamic_margin_m), run.min_dynamic_margin_m
    # Inside the support polygon, near the static margin, as for the full-size robot.
    assert 0.0 < run.min_dynamic_margin_m <= run.min_static_margin_m + 1e-3
    feet = np.array([s.feet for s in run.samples])
    forces = np.array([s.forces for s in run.samples])
    assert forces[..., 2].max() < LOADED_N  # a fixed threshold would count no foot, ever
    assert np.isneginf(dynamic_margins(feet, forces, loaded_n=LOADED_N)).all()
    margins = dynamic_margins(feet, forces, loaded_n=LOADED_SHARE * point.robot.weight_n)
    assert [s.dynamic_margin for s in run.samples] == margins.tolist()
