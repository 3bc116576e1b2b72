"""Physics benchmark: a physics point's simulated seconds per CPU second, against bare MuJoCo.

The point is what `antleg hexapod sim --json` and the study's `sim` measure run
(`app.physics.walk.simulate`): the default robot walking a tripod from standing, the walker's
ticks at 50 Hz planned first (`plan_walk`), each tick's servo set points computed from its
pulses (dead band, slew, top speed), MuJoCo stepping them in C (`mujoco.rollout`) at the
converged step (0.5 ms), the loop gap, pose, feet, contact forces, fall and margins read every
tick and the saturation of every physics step from the rollout's sensor data.

Baselines, in the same run, the same compiled model and the same number of steps:

- **bare walk**: MuJoCo alone on the same walk: the point's servo set points of every physics
  step computed first, then all the steps in one `mujoco.rollout` call (`mj_step` in C, no
  Python per step or per tick, nothing read). This is the point's target baseline: the same
  contacts and constraints per step;
- **bare standing**: the standing robot's set points held, the same steps in one rollout (six
  feet on the ground: more contact rows per step than a tripod's three, so slower per step);
- **loop**: the same point stepped from Python, one `mj_step` call per physics step (the way a
  walk was stepped before; `stepping="loop"`), the same figures to the bit.

Rates are CPU time, which a machine shared with other work distorts least. The point's time
includes planning the walk but not compiling the model (reported on its own).
"""

from __future__ import annotations

import time

import mujoco
import mujoco.rollout
import numpy as np

from app.bench import Figure
from app.hexapod.gait import GAITS
from app.hexapod.robot import Robot
from app.kinematics import Leg
from app.physics.mjcf import ModelOptions
from app.physics.sim import Simulator
from app.physics.walk import TICK_RATE_HZ, plan_walk, simulate

TARGET = 0.8
"""A point's rate over bare MuJoCo stepping of the same model (issue 26)."""
SEEDS = 3
"""The seeds a physics point walks on: `antleg hexapod sim`'s default `--seeds`, one walk plan
shared by all of them (`over_seeds`)."""
REALTIME_TARGET = 3.0
"""Simulated seconds per CPU second the Physics switch needs with room to spare."""


def _point_cpu(robot: Robot, cycles: float, options: ModelOptions, **kw: object) -> tuple[float, float]:
    """(simulated s, CPU s) of one `simulate`, the model's compile excluded (timed on its own)."""
    c0 = time.process_time()
    run = simulate(robot, GAITS["tripod"], cycles=cycles, options=options, **kw)  # type: ignore[arg-type]
    return run.sim_s, time.process_time() - c0


def _tick_ctrl(sim: Simulator, inputs: np.ndarray, steps: int) -> np.ndarray:
    """The servo set points (steps, 24) of one tick, as `Simulator.drive` computes them."""
    sim.servos.command(inputs)
    return sim.servos.plan(steps, sim.model.opt.timestep)


def run(leg: Leg, *, quick: bool = False) -> list[Figure]:
    """The point's, the planned point's, the Python loop's and bare MuJoCo's rates."""
    del leg  # the hexapod's legs come from its robot file
    robot = Robot.default()
    options = ModelOptions()
    tripod = GAITS["tripod"]
    cycles = (1.0 if quick else 4.0) / tripod.period_s

    c0 = time.process_time()
    bare = Simulator(robot, options)
    build_cpu = time.process_time() - c0
    m, d = bare.model, bare.data
    steps = round(cycles * tripod.period_s / m.opt.timestep)
    state = np.empty(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS.value))
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_FULLPHYSICS.value)
    warm = d.qacc_warmstart[None].copy()
    plan = plan_walk(robot, tripod, cycles=cycles)
    per_tick = round(1.0 / (TICK_RATE_HZ * m.opt.timestep))
    walk_ctrl = np.concatenate([_tick_ctrl(bare, t.solution.inputs, per_tick) for t in plan.ticks])[None]
    walk_steps = walk_ctrl.shape[1]
    with mujoco.rollout.Rollout(nthread=0) as roller:
        c0 = time.process_time()
        roller.rollout(m, d, state[None], walk_ctrl, initial_warmstart=warm)
        bare_cpu = time.process_time() - c0
        c0 = time.process_time()
        roller.rollout(m, d, state[None], np.tile(d.ctrl, (1, steps, 1)), initial_warmstart=warm)
        standing_cpu = time.process_time() - c0
    bare_rate = walk_steps * m.opt.timestep / bare_cpu
    standing_rate = steps * m.opt.timestep / standing_cpu

    sim_s, cpu = _point_cpu(robot, cycles, options)
    point_rate = sim_s / (cpu - build_cpu)
    sim_s, cpu = _point_cpu(robot, cycles, options, plan=plan)
    planned_rate = sim_s / (cpu - build_cpu)
    # A physics point: the walk planned once, then walked on each of its seeds.
    c0 = time.process_time()
    shared = plan_walk(robot, tripod, cycles=cycles)
    seeds_sim = sum(_point_cpu(robot, cycles, options, plan=shared, seed=s)[0] for s in range(SEEDS))
    seeds_rate = seeds_sim / (time.process_time() - c0 - SEEDS * build_cpu)
    sim_s, cpu = _point_cpu(robot, cycles, options, stepping="loop")
    loop_rate = sim_s / (cpu - build_cpu)
    share = point_rate / bare_rate
    return [
        Figure(
            "physics_realtime_factor",
            f"a physics point (tripod walk, rollout, dt = {options.timestep_s:g} s): simulated s per CPU s",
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
            "a single walk, its plan included, over bare MuJoCo stepping",
            share,
            "ratio",
            f">= {TARGET:g}",
            share >= TARGET,
        ),
        Figure(
            "physics_seeds_point_over_bare",
            f"a physics point over its {SEEDS} seeds: one walk plan, {SEEDS} walks (over_seeds)",
            seeds_rate / bare_rate,
            "ratio",
            f">= {TARGET:g}",
            seeds_rate / bare_rate >= TARGET,
        ),
        Figure(
            "physics_planned_over_bare",
            "the same point with its walk already planned (a dt/2 run, another seed, a torque step)",
            planned_rate / bare_rate,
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
