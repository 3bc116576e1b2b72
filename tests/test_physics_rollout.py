"""The walk stepped in C by `mujoco.rollout` is the walk the Python `mj_step` loop steps, to the bit;
`hexapod sim --json` and the study's physics measure step it that way."""

from __future__ import annotations

import contextlib
import io
import json
import math

import mujoco
import numpy as np
import pytest

from app.cli import main
from app.hexapod.gait import GAITS
from app.hexapod.robot import Robot
from app.hexapod.settings import apply_settings
from app.physics.mjcf import ModelOptions
from app.physics.sim import Simulator
from app.physics.walk import Run, figures, run_dict, simulate
from app.study.file import parse_study
from app.study.keys import Base
from app.study.measure import run_point
from app.study.plan import make_plan

TIMING = {"sim_s", "realtime_factor"}
"""Figures of the CPU, not of the walk (sim_s is equal too, but only by the steps' count)."""


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot.default()


def _same_walk(a: Run, b: Run) -> None:
    """Every figure and every tick's reading identical: tolerance zero (same state to the bit)."""
    da, db = run_dict(a), run_dict(b)
    for key in da.keys() - TIMING:
        x, y = da[key], db[key]
        assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), key
    assert a.sim_s == b.sim_s and len(a.samples) == len(b.samples)
    for s, t in zip(a.samples, b.samples, strict=True):
        assert s.pose == t.pose
        for name in ("sim_inputs", "feet", "forces", "torques", "saturated"):
            assert np.array_equal(getattr(s, name), getattr(t, name)), (s.t, name)


def test_the_rollout_walks_a_tripod_as_the_python_loop(robot):
    fast = simulate(robot, GAITS["tripod"], cycles=1.5, seed=5)
    slow = simulate(robot, GAITS["tripod"], cycles=1.5, seed=5, stepping="loop")
    _same_walk(fast, slow)
    assert not fast.fell and 0.0 < fast.saturated_fraction < 1.0  # a walk with something to count
    # Another seed is another walk: the comparison can tell two walks apart.
    other = simulate(robot, GAITS["tripod"], cycles=1.5, seed=6)
    assert other.travel_m != fast.travel_m


def test_the_rollout_turns_as_the_python_loop(robot):
    walk = apply_settings(robot, GAITS["tripod"], {"yaw_rate_deg_s": 20.0, "vx_mm_s": 10.0})
    kw = {"velocity": walk.velocity, "offset": walk.offset, "cycles": 1.0, "seed": 2}
    fast = simulate(robot, walk.gait, **kw)
    slow = simulate(robot, walk.gait, stepping="loop", **kw)
    _same_walk(fast, slow)
    assert fast.commanded_yaw > 0.1 and fast.yaw > 0.05 and fast.lateral_m != 0.0


def test_a_fall_is_the_same_fall(robot):
    weak = ModelOptions(torque_scale=0.1)
    fast = simulate(robot, GAITS["tripod"], cycles=1.5, options=weak)
    slow = simulate(robot, GAITS["tripod"], cycles=1.5, options=weak, stepping="loop")
    assert fast.fell and fast.fell_t_s == slow.fell_t_s and fast.fell_reason == slow.fell_reason
    _same_walk(fast, slow)


def test_figures_share_one_plan_and_equal_separate_runs(robot):
    f = figures(robot, GAITS["wave"], cycles=0.5, seed=1)
    _same_walk(f.run, simulate(robot, GAITS["wave"], cycles=0.5, seed=1, stepping="loop"))


def test_an_unknown_stepping_is_refused(robot):
    with pytest.raises(ValueError, match="stepping must be one of rollout, loop"):
        Simulator(robot, stepping="python")


@pytest.fixture()
def no_loop(monkeypatch):
    """The Python loop made to fail: what passes stepped through the rollout only."""

    def refuse(self: Simulator, steps: int) -> None:
        raise AssertionError("the Python mj_step loop was used")

    monkeypatch.setattr(Simulator, "_step_loop", refuse)


def test_hexapod_sim_json_steps_through_the_rollout(no_loop):
    out, err = io.StringIO(), io.StringIO()
    argv = ["hexapod", "sim", "--gait", "tripod", "--cycles", "0.5", "--seeds", "2", "--json"]
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    assert code == 0, err.getvalue()
    tripod = json.loads(out.getvalue())["gaits"]["tripod"]
    assert tripod["travel_mm"] > 0 and tripod["over_seeds"]["of"] == 2


def test_the_studys_physics_measure_steps_through_the_rollout(no_loop):
    text = 'measure = ["sim"]\n[settings]\ncycles = 0.5\n'
    plan = make_plan(parse_study(text), Base.default())
    row = run_point(plan.tasks[0])
    assert row["status"] == "ok", row["error"]
    assert row["sim.travel_mm"] > 0


def test_after_a_warning_the_steps_the_rollout_left_are_stepped_as_the_loop_steps_them(robot):
    # A NaN control: MuJoCo warns (bad controls, zeroed for that step) and its rollout stops.
    fast, slow = Simulator(robot), Simulator(robot)
    ctrl = np.tile(fast.data.ctrl, (40, 1))
    ctrl[5, 3] = np.nan
    fast._step_rollout(ctrl)
    limit = 0.999 * slow.limit.reshape(24)
    saturated = 0
    for row in ctrl:
        slow.data.ctrl[:] = row
        mujoco.mj_step(slow.model, slow.data)
        saturated += bool((np.abs(slow.data.actuator_force) >= limit).any())
    assert fast.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number == 1
    assert fast.data.time == slow.data.time
    assert np.array_equal(fast.data.qpos, slow.data.qpos) and np.array_equal(fast.data.qvel, slow.data.qvel)
    assert fast.saturated_steps == saturated
