"""What `hexapod sim` reports means what it says: saturation per physics step, turns, light bodies."""

from __future__ import annotations

import contextlib
import io
import json

import mujoco
import numpy as np
import pytest

from app.cli import main
from app.hexapod.gait import GAITS
from app.hexapod.robot import Robot
from app.hexapod.settings import apply_settings
from app.physics import walk as walk_module
from app.physics.sim import SATURATED
from app.physics.sweep import body_mass_limit
from app.physics.walk import simulate


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def test_saturated_fraction_is_the_share_of_physics_steps(monkeypatch):
    counted = {"steps": 0, "saturated": 0}

    class Counted(walk_module.Simulator):
        def _count(self) -> None:
            if not counted["steps"]:  # from the first tick on (not the assembly)
                limit = SATURATED * self.limit.reshape(24)

                def control(model: mujoco.MjModel, data: mujoco.MjData) -> None:
                    # Inside every mj_step, before the new forces: it sees the forces of the
                    # step before, so the count lags the walk by one step.
                    counted["steps"] += 1
                    counted["saturated"] += bool((np.abs(data.actuator_force) >= limit).any())

                mujoco.set_mjcb_control(control)

        def drive(self, inputs, dt):
            self._count()
            super().drive(inputs, dt)

        def step_ticks(self, ctrl):  # a walk steps its ticks in chunks
            self._count()
            return super().step_ticks(ctrl)

    monkeypatch.setattr(walk_module, "Simulator", Counted)
    try:
        run = simulate(Robot.default(), GAITS["tripod"], cycles=1.0)
    finally:
        mujoco.set_mjcb_control(None)
    steps = counted["steps"]
    assert steps == round(run.sim_s / 0.0005)
    # The per-step share, within the one step the callback lags; a per-tick sample differs by far more.
    assert abs(run.saturated_fraction - counted["saturated"] / steps) <= 2.0 / steps
    ticks = np.mean([s.saturated.any() for s in run.samples])
    assert abs(run.saturated_fraction - ticks) > 0.02


def test_a_turn_on_the_spot_is_measured():
    robot = Robot.default()
    walk = apply_settings(robot, GAITS["tripod"], {"yaw_rate_deg_s": 20.0})
    run = simulate(robot, walk.gait, velocity=walk.velocity, offset=walk.offset, cycles=1.0)
    assert run.commanded_travel_m < 1e-4 and run.commanded_yaw > 0.1
    assert 0.8 < run.yaw_ratio < 1.2 and run.walks
    code, out, _ = _run(["hexapod", "sim", "--gait", "tripod", "--cycles", "1", "--set", "yaw_rate_deg_s=20"])
    assert code == 0 and "nan" not in out and "turn" in out
    code, out, _ = _run(["hexapod", "sim", "--gait", "tripod", "--cycles", "0.5", "--set", "vy_mm_s=10",
                         "--json"])  # fmt: skip
    tripod = json.loads(out)["gaits"]["tripod"]
    assert abs(tripod["lateral_mm"]) < 0.2 * tripod["travel_mm"]  # walking left, measured along left


def test_a_body_of_zero_grams_is_simulated():
    argv = ["hexapod", "sim", "--gait", "tripod", "--cycles", "0.5", "--body-mass", "0", "--json"]
    code, out, err = _run(argv)
    assert code == 0, err
    assert json.loads(out)["body_mass_g"] == 0.0 and json.loads(out)["gaits"]["tripod"]["walks"]


def test_a_walk_is_given_over_seeds():
    argv = ["hexapod", "sim", "--gait", "tripod", "--cycles", "0.5", "--seed", "4", "--seeds", "3", "--json"]
    code, out, err = _run(argv)
    assert code == 0, err
    record = json.loads(out)
    tripod = record["gaits"]["tripod"]
    over = tripod["over_seeds"]
    assert record["seeds"] == over["seeds"] == [4, 5, 6] and over["of"] == 3
    ratios = over["progress_ratio"]["values"]
    assert round(ratios[0], 4) == tripod["travel_ratio"]  # the first seed: the run described above
    # Another seed's figure is that seed's own walk.
    own = simulate(Robot.default(), GAITS["tripod"], cycles=0.5, seed=6).travel_ratio
    assert abs(ratios[2] - own) < 1e-9
    assert over["progress_ratio"]["min"] == min(ratios)
    assert abs(over["progress_ratio"]["spread"] - (max(ratios) - min(ratios))) < 2e-4
    assert over["walks_on"] == sum(r >= 0.9 for r in ratios)  # none fell at this light body
    code, out, _ = _run(argv[:-1])
    assert "over 3 seeds" in out and "walks on" in out


def test_a_limit_is_a_bracket_over_seeds():
    result = body_mass_limit(Robot.default(), GAITS["tripod"], steps=1, seeds=(0, 1))
    assert result.seeds == (0, 1) and result.runs == 6  # both ends and one midpoint, on two seeds each
    assert result.walks_at is not None and result.fails_at is not None
    assert result.walks_on_at_fail is not None and result.walks_on_at_fail < 2
    text = result.text()
    head = f"walks at {result.walks_at:.3g} g on 2 of 2 seeds, fails at {result.fails_at:.3g}"
    assert text.startswith(head)


def test_travel_is_measured_over_a_whole_cycle_not_at_the_last_tick():
    # The body sways across a sideways walk by about 2 mm within every cycle; at the last tick
    # of 3 cycles it was at the top of that sway and the walk read 102.7 %.
    robot = Robot.default()
    walk = apply_settings(robot, GAITS["tripod"], {"vy_mm_s": 17.5})
    run = simulate(robot, walk.gait, velocity=walk.velocity, offset=walk.offset, cycles=3.0)
    lead = np.array([(s.pose.y - s.commanded.y) for s in run.samples])
    n = round(walk.gait.period_s * walk_module.TICK_RATE_HZ)
    assert np.ptp(lead[-n:]) > 1e-3  # the sway is there, a millimetre and more
    # Sideways is +y: the travel is the commanded travel plus the cycle's mean lead along it.
    assert run.travel_m == pytest.approx(run.commanded_travel_m + lead[-n:].mean(), abs=1e-5)
    assert abs(run.travel_ratio - 1.0) < 0.015
    assert abs(run.commanded_travel_m + lead[-1] - run.travel_m) > 5e-4  # the last tick differs
