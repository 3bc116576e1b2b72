"""Physics benchmark: a physics point's simulated seconds per CPU second, against bare MuJoCo.

A walk is what the study's `sim` measure runs for one seed (`app.physics.walk.simulate`):
the default robot walking a tripod from standing, the walker's
ticks at 50 Hz planned first (`plan_walk`), each tick's servo set points computed from its
pulses (dead band, slew, top speed), MuJoCo stepping them in C (`mujoco.rollout`, a chunk of
ticks per call) at the converged step (0.5 ms), the loop gap, pose, feet, contact forces, fall
and margins of every tick and the saturation of every physics step read from the rollout's
state and sensor data.

**A physics point**, the one the target (>= 0.8 of bare MuJoCo) is for, is one walk measured
over its seeds: the walk planned once (`plan_walk`: the walker does not depend on the simulated
state), then walked on `SEEDS` (3) seeds at dt by `over_seeds` (the seeds together: one servo
loop for all, each seed's chunks of ticks in its own rollout calls); its CPU time against bare
MuJoCo's on the same 3 walks' steps. Also reported: a single walk with its plan (one seed, what
a study task runs today: each seed is its own task and plans its own walk), the same walk with
its plan given, and `antleg hexapod sim`'s point (one plan for the run at dt, its check at
dt/2 and the 2 other seeds at dt) against bare MuJoCo on those steps (the dt/2 ones at dt/2),
and the plan's own CPU: per walker tick, and as a share of the physics point's.

Baselines, in the same run, the same compiled model (with the sensors the walk reads, which
MuJoCo computes at every step whether read or not) and the same number of steps:

- **bare walk**: MuJoCo alone on the same walk: the point's servo set points of every physics
  step computed first, then all the steps in one `mujoco.rollout` call (`mj_step` in C, no
  Python per step or per tick, nothing read). This is the point's target baseline: the same
  contacts and constraints per step;
- **bare standing**: the standing robot's set points held, the same steps in one rollout (six
  feet on the ground: more contact rows per step than a tripod's three, so slower per step);
- **loop**: the same point stepped from Python, one `mj_step` call per physics step (the way a
  walk was stepped before; `stepping="loop"`), the same figures to the bit.

Rates are CPU time, which a machine shared with other work distorts least; each point is timed
between two bare runs of the same walk and its ratio taken against their mean (the machine's
pace drifts within a run), and the bare rate reported is the mean of all of them. A walk's time
includes planning it (where it is not shared) but not compiling the model: a warm compile and
assembly (the lesser of two, reported on its own) is taken off each walk's time.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import mujoco
import mujoco.rollout
import numpy as np

from app.bench import Figure
from app.hexapod.gait import GAITS
from app.hexapod.robot import Robot
from app.kinematics import Leg
from app.physics.mjcf import ModelOptions
from app.physics.sim import Simulator
from app.physics.walk import TICK_RATE_HZ, Run, WalkPlan, over_seeds, plan_walk, simulate

TARGET = 0.8
"""A point's rate over bare MuJoCo stepping of the same model (issue 26)."""
SEEDS = 3
"""The seeds a physics point walks on: `antleg hexapod sim`'s default `--seeds`, one walk plan
shared by all of them (`over_seeds`)."""
REALTIME_TARGET = 3.0
"""Simulated seconds per CPU second the Physics switch needs with room to spare."""


def _point_cpu(robot: Robot, cycles: float, options: ModelOptions, **kw: object) -> tuple[float, float, Run]:
    """(simulated s, CPU s, the run) of one `simulate` (the model's compile is taken off later)."""
    c0 = time.process_time()
    run = simulate(robot, GAITS["tripod"], cycles=cycles, options=options, **kw)  # type: ignore[arg-type]
    return run.sim_s, time.process_time() - c0, run


def _tick_ctrl(sim: Simulator, inputs: np.ndarray, steps: int) -> np.ndarray:
    """The servo set points (steps, 24) of one tick, as `Simulator.drive` computes them."""
    sim.servos.command(inputs)
    return sim.servos.plan(steps, sim.model.opt.timestep)


def _bare(
    robot: Robot, options: ModelOptions, plan: WalkPlan
) -> tuple[Callable[[], float], float, Simulator]:
    """MuJoCo alone on the walk's set points, all its steps in one rollout: a function giving the
    CPU s of one such rollout (each from the same state), the simulated s, and the simulator
    whose compiled model it steps."""
    sim = Simulator(robot, options)
    m, d = sim.model, sim.data
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    state = np.empty(mujoco.mj_stateSize(m, full))
    mujoco.mj_getState(m, d, state, full)
    warm = d.qacc_warmstart[None].copy()
    standing = d.ctrl.copy()
    per_tick = round(1.0 / (TICK_RATE_HZ * m.opt.timestep))
    ctrl = np.concatenate([_tick_ctrl(sim, t.solution.inputs, per_tick) for t in plan.ticks])[None]
    roller = mujoco.rollout.Rollout(nthread=0)

    def cpu() -> float:
        c0 = time.process_time()
        roller.rollout(m, d, state[None], ctrl, initial_warmstart=warm)
        spent = time.process_time() - c0
        mujoco.mj_setState(m, d, state, full)
        d.ctrl[:] = standing
        return spent

    return cpu, ctrl.shape[1] * m.opt.timestep, sim


def run(leg: Leg, *, quick: bool = False) -> list[Figure]:
    """The point's, the planned point's, the Python loop's and bare MuJoCo's rates."""
    del leg  # the hexapod's legs come from its robot file
    robot = Robot.default()
    options = ModelOptions()
    half = dataclasses.replace(options, timestep_s=options.timestep_s / 2)
    tripod = GAITS["tripod"]
    cycles = (1.0 if quick else 4.0) / tripod.period_s

    # A model's compile and assembly, warm (the first compile of a run costs more): what each
    # walk's own `Simulator` costs on top of its walk, taken off every walk's time below.
    builds = []
    for _ in range(2):
        c0 = time.process_time()
        Simulator(robot, options)
        builds.append(time.process_time() - c0)
    build_cpu = min(builds)
    plan = plan_walk(robot, tripod, cycles=cycles)
    bare, bare_s, bare_sim = _bare(robot, options, plan)
    bare_half, _, _ = _bare(robot, half, plan)
    m, d = bare_sim.model, bare_sim.data
    steps = round(cycles * tripod.period_s / m.opt.timestep)
    state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS.value))
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS.value)
    with mujoco.rollout.Rollout(nthread=0) as roller:
        c0 = time.process_time()
        roller.rollout(
            m, d, state[None], np.tile(d.ctrl, (1, steps, 1)), initial_warmstart=d.qacc_warmstart[None].copy()
        )
        standing_cpu = time.process_time() - c0
    standing_rate = steps * m.opt.timestep / standing_cpu

    # Each point is timed between two bare runs of the same walk and set against their mean: a
    # machine shared with other work changes pace within a run, and the ratio is then still
    # that of neighbours.
    bares = [bare()]
    sim_s, cpu, _ = _point_cpu(robot, cycles, options)
    bares.append(bare())
    point_rate = sim_s / (cpu - build_cpu)
    share = point_rate / (bare_s / float(np.mean(bares[-2:])))
    sim_s, cpu, _ = _point_cpu(robot, cycles, options, plan=plan)
    bares.append(bare())
    planned_share = (sim_s / (cpu - build_cpu)) / (bare_s / float(np.mean(bares[-2:])))
    # A physics point: the walk planned once, then walked on each of its seeds at dt
    # (`over_seeds`), against bare MuJoCo on the same steps.
    c0 = time.process_time()
    shared = plan_walk(robot, tripod, cycles=cycles)
    plan_cpu, plan_ticks = time.process_time() - c0, len(shared.ticks)
    over_seeds(robot, tripod, tuple(range(SEEDS)), cycles=cycles, options=options, plan=shared)
    seeds_cpu = time.process_time() - c0 - SEEDS * build_cpu
    bares.append(bare())
    seeds_share = SEEDS * float(np.mean(bares[-2:])) / seeds_cpu
    # `hexapod sim`'s point: the same plan for the run at dt, its check at dt/2 and the other
    # seeds at dt (`figures`, then `over_seeds` with the first run given).
    halves = [bare_half()]
    c0 = time.process_time()
    shared = plan_walk(robot, tripod, cycles=cycles)
    first = _point_cpu(robot, cycles, options, plan=shared)[2]
    _point_cpu(robot, cycles, half, plan=shared)
    over_seeds(robot, tripod, tuple(range(SEEDS)), cycles=cycles, options=options, first=first, plan=shared)
    sim_cpu = time.process_time() - c0 - (SEEDS + 1) * build_cpu
    halves.append(bare_half())
    bares.append(bare())
    sim_share = (SEEDS * float(np.mean(bares[-2:])) + float(np.mean(halves))) / sim_cpu
    sim_s, cpu, _ = _point_cpu(robot, cycles, options, stepping="loop")
    loop_rate = sim_s / (cpu - build_cpu)
    bare_rate = bare_s / float(np.mean(bares))
    return [
        Figure(
            "physics_realtime_factor",
            f"a single walk (tripod, rollout, dt = {options.timestep_s:g} s, plan included): sim s per CPU s",
            point_rate,
            "x",
            f">= {REALTIME_TARGET:g}",
            point_rate >= REALTIME_TARGET,
        ),
        Figure(
            "physics_bare_realtime_factor",
            "baseline: MuJoCo alone on the same walk, its set points stepped in one rollout (mj_step in C)",
            bare_rate,
            "x",
        ),
        Figure(
            "physics_bare_standing_realtime_factor",
            "MuJoCo alone, the standing set points held, the same steps in one rollout",
            standing_rate,
            "x",
        ),
        Figure(
            "physics_point_over_bare",
            "one seed alone, its plan included (nothing shared), over bare MuJoCo stepping",
            share,
            "ratio",
        ),
        Figure(
            "physics_seeds_point_over_bare",
            f"a physics point: one walk plan, walked on {SEEDS} seeds at dt (over_seeds)",
            seeds_share,
            "ratio",
            f">= {TARGET:g}",
            seeds_share >= TARGET,
        ),
        Figure(
            "physics_plan_tick_ms",
            f"its plan (plan_walk, {plan_ticks} walker ticks): CPU per tick",
            plan_cpu / plan_ticks * 1e3,
            "ms",
        ),
        Figure(
            "physics_plan_share",
            "the plan's share of that point's CPU",
            plan_cpu / seeds_cpu,
            "ratio",
        ),
        Figure(
            "physics_sim_point_over_bare",
            f"hexapod sim's point: one plan, the run at dt, its dt/2 check, {SEEDS - 1} more seeds",
            sim_share,
            "ratio",
        ),
        Figure(
            "physics_planned_over_bare",
            "the same point with its walk already planned (a dt/2 run, another seed, a torque step)",
            planned_share,
            "ratio",
        ),
        Figure(
            "physics_loop_realtime_factor",
            "the same point stepped from Python, one mj_step call per physics step",
            loop_rate,
            "x",
        ),
        Figure(
            "physics_point_over_loop",
            "the point's rate over the Python loop's",
            point_rate / loop_rate,
            "ratio",
        ),
        Figure(
            "physics_model_build_s", "compiling the model and assembling it at rest (CPU)", build_cpu, "s"
        ),
    ]
