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
from app.physics.servo import ServoBank, ServoBanks
from app.physics.sim import Simulator
from app.physics.walk import (
    CHUNK_TICKS,
    MAX_CHUNK_TICKS,
    TICK_RATE_HZ,
    Run,
    figures,
    over_seeds,
    plan_walk,
    run_dict,
    simulate,
)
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


_CHUNK_ENDS = {CHUNK_TICKS * (2 ** (i + 1) - 1) for i in range(3)} | {
    7 * CHUNK_TICKS + i * MAX_CHUNK_TICKS for i in range(1, 20)
}
"""The ticks (counted from 1) that end a chunk: 10, 30, 70, then every 40."""


def test_seeds_walked_together_are_each_seed_walked_alone(robot):
    # One plan, three seeds stepped together in chunks of ticks, against each seed's own
    # Python loop; and a walk whose seeds fall at different ticks, not at a chunk's end.
    plan = plan_walk(robot, GAITS["tripod"], cycles=1.0)
    together = over_seeds(robot, GAITS["tripod"], (3, 4, 5), cycles=1.0, plan=plan)
    for seed, run in zip((3, 4, 5), together.runs, strict=True):
        _same_walk(run, simulate(robot, GAITS["tripod"], cycles=1.0, seed=seed, plan=plan, stepping="loop"))
    assert together.runs[0].travel_m != together.runs[1].travel_m
    weak = ModelOptions(torque_scale=0.15)
    falls = over_seeds(robot, GAITS["tripod"], (0, 1, 2), cycles=1.5, options=weak)
    assert all(r.fell for r in falls.runs)
    for seed, run in zip((0, 1, 2), falls.runs, strict=True):
        alone = simulate(robot, GAITS["tripod"], cycles=1.5, options=weak, seed=seed, stepping="loop")
        _same_walk(run, alone)
        assert run.fell_t_s == alone.fell_t_s and round(run.fell_t_s * TICK_RATE_HZ) not in _CHUNK_ENDS


def test_a_fall_not_stopped_on_is_walked_to_the_end(robot):
    weak = ModelOptions(torque_scale=0.1)
    fast = simulate(robot, GAITS["tripod"], cycles=1.0, options=weak, stop_on_fall=False)
    slow = simulate(robot, GAITS["tripod"], cycles=1.0, options=weak, stop_on_fall=False, stepping="loop")
    _same_walk(fast, slow)
    assert fast.fell and fast.samples[-1].t > fast.fell_t_s


def test_servo_banks_plan_each_bank_as_it_plans_alone(robot):
    plan = plan_walk(robot, GAITS["wave"], cycles=0.5)
    rng = np.random.default_rng(7)
    offsets = [None, rng.uniform(-10.0, 10.0, (6, 4)), rng.uniform(-10.0, 10.0, (6, 4))]
    start = plan.ticks[0].solution.inputs
    alone = [ServoBank(robot, start, rest_offset_us=o) for o in offsets]
    banks = ServoBanks([ServoBank(robot, start, rest_offset_us=o) for o in offsets])
    for i, tick in enumerate(plan.ticks):
        steps = 40 if i % 3 else 7  # also ticks that end before their set points arrive
        banks.command(tick.solution.inputs)
        rows = banks.plan(steps, 0.0005)
        for k, bank in enumerate(alone):
            bank.command(tick.solution.inputs)
            assert np.array_equal(rows[k], bank.plan(steps, 0.0005)), (i, k)
    banks.store()
    for mine, bank in zip(banks.banks, alone, strict=True):
        for name in ("wanted_us", "sent_us", "held_us", "target", "setpoint", "still"):
            assert np.array_equal(getattr(mine, name), getattr(bank, name)), name


def test_ticks_stepped_in_one_rollout_are_the_ticks_driven_one_by_one(robot):
    chunked, driven = Simulator(robot, seed=2), Simulator(robot, seed=2)
    plan = plan_walk(robot, GAITS["tripod"], cycles=0.5)
    ctrl = []
    for tick in plan.ticks[:6]:
        chunked.servos.command(tick.solution.inputs)
        ctrl.append(chunked.servos.plan(40, chunked.model.opt.timestep))
    ticks = chunked.step_ticks(np.stack(ctrl))
    rows = []
    for tick in plan.ticks[:6]:
        before = driven.saturated_steps
        driven.drive(tick.solution.inputs, 0.02)
        rows.append(driven.now(driven.saturated_steps - before))
    for name in ("time", "qpos", "sensors", "saturated"):
        assert np.array_equal(getattr(ticks, name), np.concatenate([getattr(r, name) for r in rows])), name
    assert (chunked.steps, chunked.saturated_steps, chunked.max_gap) == (
        driven.steps,
        driven.saturated_steps,
        driven.max_gap,
    )
    assert np.array_equal(chunked.data.qpos, driven.data.qpos)
    assert np.array_equal(chunked.data.qacc_warmstart, driven.data.qacc_warmstart)


def test_a_warning_inside_a_chunk_steps_its_ticks_one_by_one(robot):
    # A NaN control in the third tick: the chunk's rollout stops there, and the chunk is
    # stepped again tick by tick from where it began, as the loop steps it.
    fast, slow = Simulator(robot), Simulator(robot)
    ctrl = np.tile(fast.data.ctrl, (4, 20, 1))
    ctrl[2, 5, 3] = np.nan
    ticks = fast.step_ticks(ctrl)
    for tick in ctrl:
        for row in tick:
            slow.data.ctrl[:] = row
            mujoco.mj_step(slow.model, slow.data)
    assert fast.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].lastinfo == 3  # the NaN's actuator
    assert len(ticks) == 4 and ticks.time[-1] == slow.data.time == fast.data.time
    assert np.array_equal(fast.data.qpos, slow.data.qpos) and np.array_equal(ticks.qpos[-1], slow.data.qpos)
