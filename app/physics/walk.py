"""A gait walked in the physics: the walker's ticks drive the simulator, and the figures of the run.

`simulate` walks a gait from standing for a few cycles: every tick the walker's inputs go to the
servos as the boards' pulses would (`app.physics.servo`), and the physics steps until the next
tick. The walk is planned first (`plan_walk`: nothing the walker does depends on the simulated
state); `walk_seeds` then walks one plan on several seeds together, a chunk of ticks per
`mujoco.rollout` call, and reads every tick from the rollout's record (`Simulator.step_ticks`).
The figures compare the simulated body with the commanded one:

- travel along the commanded direction, against the commanded travel (`travel_ratio`), and
  across it (`lateral_m`): the commanded travel plus the body's mean lead over the last whole
  cycle (`cycle_mean`), so the body's sway within a cycle does not count; the body's turn
  against the commanded one (`yaw_ratio`: a turn on the spot is judged by it);
- body height (mean and lowest), the largest roll and pitch;
- `saturated_fraction`: the share of physics steps with any servo at its torque limit;
- `stance_slip_mm`: the farthest a foot slides while it is meant to stand;
- `loop_gap_mm`: the widest any loop cut opened;
- `fell`: the belly or a servo stack touched the ground, or the body tipped past `FALL_TILT`;
- the dynamic stability margin: the centre of pressure of the contact forces against the
  support polygon of the feet that carry load.

`figures` runs it twice, at dt and dt/2, and says whether the two agree (`converged`).

Example:
    >>> from app.hexapod.robot import Robot
    >>> run = simulate(Robot.default(), GAITS["tripod"], cycles=0.5)
    >>> run.fell, run.travel_ratio > 0.9, run.loop_gap_m < 1e-5
    (False, True, True)
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import numpy.typing as npt

from app.hexapod.frames import BodyPose
from app.hexapod.gait import GAITS, Gait
from app.hexapod.polygon import support_and_margin
from app.hexapod.robot import Robot
from app.hexapod.walker import Tick, Velocity, Walker
from app.physics.mjcf import ModelOptions
from app.physics.servo import ServoBanks
from app.physics.sim import STEPPINGS, SimulationDiverged, Simulator, Ticks, body_pose_of

__all__ = [
    "CONVERGED",
    "FALL_TILT",
    "GAITS",
    "MAX_CYCLES",
    "MAX_SIM_S",
    "MAX_STEPS",
    "STILL_M",
    "Figures",
    "Run",
    "Sample",
    "Seeds",
    "Spread",
    "WalkPlan",
    "check_size",
    "cycle_mean",
    "dynamic_margins",
    "figures",
    "over_seeds",
    "plan_walk",
    "simulate",
    "walk_seeds",
]

Array = npt.NDArray[np.float64]

FALL_TILT = math.radians(45.0)
"""A body rolled or pitched past this has fallen."""
CONVERGED = 0.05
"""Travel and height at dt and dt/2 within this share of each other: the step is fine enough."""
MAX_SIM_S = 120.0
"""The longest walk one run simulates (s)."""
MAX_CYCLES = 50.0
"""The most gait cycles one run walks."""
MAX_STEPS = 400_000
"""The most physics steps one run takes (a minute or two of CPU; the dt/2 run takes twice as many)."""
TICK_RATE_HZ = 50.0
"""Walker ticks per second: the rate at which `antleg hexapod play` sends frames to the boards."""
STILL_M = 1e-4
"""A walk commanded to travel less than this (m) is a turn on the spot (or standing)."""
TURNING = math.radians(0.5)
"""A commanded turn smaller than this (rad) is no turn."""
LOADED_SHARE = 0.01
"""A foot carrying more than this share of the robot's weight is part of the support polygon
(a share, not a force: a 0.25× robot weighs 1/64 of the paper's, its feet a few mN each)."""
LOADED_N = 0.01
"""`dynamic_margin`'s threshold (N) where no robot is given: `LOADED_SHARE` of the default robot's
1.2 N, rounded. A walk passes its own robot's (`loaded_n`)."""
CHUNK_TICKS = 10
"""Walker ticks the first `mujoco.rollout` call of a walk steps; each next chunk is twice as
long, up to `MAX_CHUNK_TICKS`. A fall inside a chunk still ends the run at the fall's tick,
and the chunk's steps after it are wasted: short chunks early, where most falls are, long
ones later, where the calls and the reading between them cost less per tick."""
MAX_CHUNK_TICKS = 40
"""The longest chunk (0.8 s of walk at 50 Hz)."""


@dataclasses.dataclass(frozen=True)
class Sample:
    """One tick of a simulated walk (SI, world frame)."""

    t: float
    commanded: BodyPose
    pose: BodyPose
    inputs: Array
    """(6, 4) the commanded inputs (rad)."""
    sim_inputs: Array
    """(6, 4) the simulated shaft angles (rad)."""
    feet: Array
    """(6, 3) the simulated foot points."""
    commanded_feet: Array
    contact: npt.NDArray[np.bool_]
    """(6,) the walker's stance feet."""
    forces: Array
    """(6, 3) the ground's force on each foot (N)."""
    saturated: npt.NDArray[np.bool_]
    """(6, 4) servos at their torque limit."""
    torques: Array
    """(6, 4) each servo's torque on its shaft (N·m)."""
    static_margin: float
    dynamic_margin: float
    """Centre of pressure to the loaded feet's support polygon (m; < 0 outside)."""


@dataclasses.dataclass(frozen=True)
class Run:
    """One simulated walk and its figures (SI)."""

    gait: str
    dt_s: float
    samples: tuple[Sample, ...]
    commanded_travel_m: float
    travel_m: float
    lateral_m: float
    """Travel across the commanded direction (m, to its left): a straight walk's sideways drift."""
    commanded_yaw: float
    """The commanded turn over the walk (rad, counter-clockwise, unwrapped)."""
    yaw: float
    """The simulated body's turn over the walk (rad, unwrapped)."""
    body_height_mean_m: float
    body_height_min_m: float
    max_roll: float
    max_pitch: float
    saturated_fraction: float
    stance_slip_m: float
    loop_gap_m: float
    fell: bool
    fell_t_s: float | None
    fell_reason: str
    min_static_margin_m: float
    min_dynamic_margin_m: float
    sim_s: float
    wall_s: float

    @property
    def travel_ratio(self) -> float:
        """Travel over commanded travel."""
        return self.travel_m / self.commanded_travel_m if self.commanded_travel_m > 0 else math.nan

    @property
    def yaw_ratio(self) -> float:
        """Turn over commanded turn (NaN when no turn was commanded)."""
        return self.yaw / self.commanded_yaw if abs(self.commanded_yaw) > TURNING else math.nan

    @property
    def progress_ratio(self) -> float:
        """What `walks` judges: the travel ratio, or for a turn on the spot the yaw ratio."""
        return self.travel_ratio if self.commanded_travel_m > STILL_M else self.yaw_ratio

    @property
    def walks(self) -> bool:
        """Covers at least 90 % of the commanded travel (a turn on the spot: of the commanded turn)
        and does not fall."""
        return not self.fell and self.progress_ratio >= 0.9

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.inf


@dataclasses.dataclass(frozen=True)
class Figures:
    """A gait's run at dt and at dt/2."""

    run: Run
    half: Run

    @property
    def converged(self) -> bool:
        """Travel (a turn on the spot: the turn) and mean height at dt and dt/2 agree within `CONVERGED`."""
        moved = (
            _close(self.run.travel_m, self.half.travel_m)
            if self.run.commanded_travel_m > STILL_M
            else _close(self.run.yaw, self.half.yaw)
        )
        return moved and _close(self.run.body_height_mean_m, self.half.body_height_mean_m)

    def to_dict(self) -> dict:
        """The figures in people's units, JSON-ready."""
        out = run_dict(self.run)
        out["half_step"] = {
            "dt_s": self.half.dt_s,
            "travel_mm": self.half.travel_m * 1e3,
            "travel_ratio": self.half.travel_ratio,
            "yaw_deg": math.degrees(self.half.yaw),
            "body_height_mean_mm": self.half.body_height_mean_m * 1e3,
            "body_height_min_mm": self.half.body_height_min_m * 1e3,
            "loop_gap_mm": self.half.loop_gap_m * 1e3,
            "fell": self.half.fell,
        }
        out["converged"] = self.converged
        return out


def run_dict(r: Run) -> dict:
    """One run's figures in people's units."""
    return {
        "gait": r.gait,
        "commanded_travel_mm": r.commanded_travel_m * 1e3,
        "travel_mm": r.travel_m * 1e3,
        "travel_ratio": r.travel_ratio,
        "lateral_mm": r.lateral_m * 1e3,
        "commanded_yaw_deg": math.degrees(r.commanded_yaw),
        "yaw_deg": math.degrees(r.yaw),
        "yaw_ratio": r.yaw_ratio,
        "body_height_mean_mm": r.body_height_mean_m * 1e3,
        "body_height_min_mm": r.body_height_min_m * 1e3,
        "max_roll_deg": math.degrees(r.max_roll),
        "max_pitch_deg": math.degrees(r.max_pitch),
        "saturated_fraction": r.saturated_fraction,
        "stance_slip_mm": r.stance_slip_m * 1e3,
        "loop_gap_mm": r.loop_gap_m * 1e3,
        "min_static_margin_mm": r.min_static_margin_m * 1e3,
        "min_dynamic_margin_mm": r.min_dynamic_margin_m * 1e3,
        "fell": r.fell,
        "fell_t_s": r.fell_t_s,
        "fell_reason": r.fell_reason,
        "walks": r.walks,
        "dt_s": r.dt_s,
        "sim_s": r.sim_s,
        "realtime_factor": r.realtime_factor,
    }


def _close(a: float, b: float) -> bool:
    scale = max(abs(a), abs(b))
    return scale == 0.0 or abs(a - b) <= CONVERGED * scale


def check_size(gait: Gait, cycles: float, *, dt_s: float = ModelOptions.timestep_s) -> float:
    """The simulated seconds of `cycles` cycles of `gait`, checked against the caps.

    Raises:
        ValueError: a non-finite walk, one that ends before its first step
            (`Gait.first_step_cycles`), a too long one, or one of more than
            `MAX_STEPS` physics steps at `dt_s` (one line).
    """
    least = gait.first_step_cycles
    if not (math.isfinite(cycles) and least <= cycles <= MAX_CYCLES):
        # (Fewer cycles than one step measure no walking: the travel is the body settling.)
        raise ValueError(
            f"cycles must be at least {least:.3g} (where {gait.name}'s first step ends) and at most "
            f"{MAX_CYCLES:g}, got {cycles:g}"
        )
    duration = cycles * gait.period_s
    if duration > MAX_SIM_S:
        raise ValueError(f"{cycles:g} cycles of {gait.name} last {duration:g} s, more than {MAX_SIM_S:g} s")
    if duration / dt_s > MAX_STEPS:
        raise ValueError(
            f"{duration:g} s of {gait.name} at dt = {dt_s:g} s is more than {MAX_STEPS} physics steps "
            f"(at most {MAX_STEPS * dt_s:g} s at this step)"
        )
    return duration


@dataclasses.dataclass(frozen=True)
class WalkPlan:
    """A walk's ticks computed before any physics: the walker's poses, feet, inputs and margins.

    Nothing the walker does depends on the simulated state, so one plan drives every run of the
    same walk: at dt and dt/2, on every seed, at every torque scale.
    """

    gait: str
    ticks: tuple[Tick, ...]
    """Each tick until the walk's end or the walker's fault (the faulted tick not included)."""
    start: BodyPose
    direction: Array
    """(2,) the unit vector of the commanded travel (+x when standing still)."""
    fault: str


def plan_walk(
    robot: Robot,
    gait: Gait,
    *,
    velocity: Velocity | None = None,
    policy: str = "force",
    offset: BodyPose | None = None,
    cycles: float = 3.0,
    dt_s: float = ModelOptions.timestep_s,
) -> WalkPlan:
    """The walker's ticks of `cycles` cycles of `gait` at `TICK_RATE_HZ`.

    Raises:
        ValueError: a walk longer than the caps (`check_size` at `dt_s`).
    """
    duration = check_size(gait, cycles, dt_s=dt_s)
    walker = Walker(robot, gait, velocity=velocity, policy=policy, offset=offset)
    dt = 1.0 / TICK_RATE_HZ
    start = walker.body_pose()
    direction = _direction(walker)
    ticks: list[Tick] = []
    for _ in range(max(1, round(duration / dt))):
        tick = walker.step(dt)
        if tick.fault:
            break
        ticks.append(tick)
    return WalkPlan(gait.name, tuple(ticks), start, direction, walker.fault)


def simulate(
    robot: Robot,
    gait: Gait,
    *,
    velocity: Velocity | None = None,
    policy: str = "force",
    offset: BodyPose | None = None,
    cycles: float = 3.0,
    options: ModelOptions | None = None,
    seed: int = 0,
    stop_on_fall: bool = True,
    plan: WalkPlan | None = None,
    stepping: str = "rollout",
) -> Run:
    """Walk `gait` from standing in the physics for `cycles` cycles.

    `plan`: the walk's ticks already computed (`plan_walk` with the same robot, gait and
    walk); `stepping`: how MuJoCo steps each tick (`Simulator`: "rollout" in C, "loop" from
    Python, the same figures to the bit).

    Raises:
        ValueError: a walk longer than the caps.
        SimulationDiverged: the state turned non-finite.
    """
    opt = options or ModelOptions()
    check_size(gait, cycles, dt_s=opt.timestep_s)
    planning = time.perf_counter()
    if plan is None:
        plan = plan_walk(
            robot, gait, velocity=velocity, policy=policy, offset=offset, cycles=cycles, dt_s=opt.timestep_s
        )
    planning = time.perf_counter() - planning
    if stepping == "loop":
        return _walk_loop(robot, gait, plan, opt, seed=seed, stop_on_fall=stop_on_fall, planning=planning)
    if stepping not in STEPPINGS:
        raise ValueError(f"stepping must be one of {', '.join(STEPPINGS)}, got {stepping!r}")
    return walk_seeds(robot, gait, plan, opt, (seed,), stop_on_fall=stop_on_fall, planning=planning)[0]


def walk_seeds(
    robot: Robot,
    gait: Gait,
    plan: WalkPlan,
    options: ModelOptions,
    seeds: tuple[int, ...],
    *,
    stop_on_fall: bool = True,
    planning: float = 0.0,
) -> list[Run]:
    """One walk plan walked on each of `seeds` together, each seed's run what `simulate` gives.

    The seeds' servo set points come from one numpy loop (`ServoBanks`); each seed's physics
    steps a chunk of ticks per `mujoco.rollout` call (`Simulator.step_ticks`: `CHUNK_TICKS`,
    doubling up to `MAX_CHUNK_TICKS`), its ticks
    read from the rollout's record. Each run's `wall_s` is its share of the walk's time plus
    `planning`.

    Raises:
        SimulationDiverged: the first seed (in order) whose state turned non-finite.
    """
    sims = [Simulator(robot, options, seed=s) for s in seeds]
    if not plan.ticks:
        raise ValueError(f"{gait.name}: the walker stopped before its first tick ({plan.fault})")
    wall = time.perf_counter()
    h = sims[0].model.opt.timestep
    per = max(1, round(1.0 / TICK_RATE_HZ / h))
    banks = ServoBanks([sim.servos for sim in sims])
    walks = [_Walk(plan, sim, stop_on_fall) for sim in sims]
    failed: list[SimulationDiverged | None] = [None] * len(sims)
    going = list(range(len(sims)))
    ticks = plan.ticks
    first, size = 0, CHUNK_TICKS
    while first < len(ticks):
        chunk = ticks[first : first + size]
        ctrl = np.empty((len(sims), len(chunk), per, 24))
        for i, tick in enumerate(chunk):
            banks.command(tick.solution.inputs)
            ctrl[:, i] = banks.plan(per, h)
        for k in list(going):
            try:
                stepped = sims[k].step_ticks(ctrl[k])
            except SimulationDiverged as exc:
                failed[k] = exc
                going.remove(k)
                continue
            if walks[k].add(stepped, first):
                going.remove(k)
        if not going:
            break
        first, size = first + len(chunk), min(2 * size, MAX_CHUNK_TICKS)
    banks.store()
    wall = (time.perf_counter() - wall) / len(sims) + planning
    for exc in failed:
        if exc is not None:
            raise exc
    return [w.run(gait, options, wall) for w in walks]


def _walk_loop(
    robot: Robot,
    gait: Gait,
    plan: WalkPlan,
    opt: ModelOptions,
    *,
    seed: int,
    stop_on_fall: bool,
    planning: float,
) -> Run:
    """`simulate` tick by tick, one `mj_step` call per physics step (`stepping="loop"`): the reference."""
    sim = Simulator(robot, opt, seed=seed, stepping="loop")
    if not plan.ticks:
        raise ValueError(f"{gait.name}: the walker stopped before its first tick ({plan.fault})")
    dt = 1.0 / TICK_RATE_HZ
    walk = _Walk(plan, sim, stop_on_fall)
    wall = time.perf_counter()
    for i, tick in enumerate(plan.ticks):
        before = sim.saturated_steps
        sim.drive(tick.solution.inputs, dt)
        if walk.add(sim.now(sim.saturated_steps - before), i):
            break
    return walk.run(gait, opt, time.perf_counter() - wall + planning)


class _Walk:
    """One run's ticks as they are stepped (a chunk of them, or one), and its figures."""

    def __init__(self, plan: WalkPlan, sim: Simulator, stop_on_fall: bool) -> None:
        self.plan, self.sim, self.stop_on_fall = plan, sim, stop_on_fall
        self.per = max(1, round(1.0 / TICK_RATE_HZ / sim.model.opt.timestep))
        self.loaded_n = LOADED_SHARE * sim.robot.weight_n
        self.samples: list[Sample] = []
        self.steps = self.saturated = 0
        self.gap = sim.assembly_gap
        self.time = 0.0
        self.fell_t: float | None = None
        self.reason = ""

    def add(self, ticks: Ticks, first: int) -> bool:
        """Take the stepped `ticks` (the plan's from index `first`); True when the run ends
        there (a fall, with `stop_on_fall`): the ticks after it do not count."""
        r = self.sim.read(ticks)
        margins = dynamic_margins(r.feet, r.forces, loaded_n=self.loaded_n).tolist()
        for i in range(len(ticks)):
            tick = self.plan.ticks[first + i]
            pose = body_pose_of(ticks.qpos[i])
            feet, forces = r.feet[i], r.forces[i]
            self.samples.append(
                Sample(
                    t=tick.t,
                    commanded=tick.pose,
                    pose=pose,
                    inputs=tick.solution.inputs.copy(),
                    sim_inputs=r.inputs[i],
                    feet=feet,
                    commanded_feet=tick.solution.feet_world.copy(),
                    contact=tick.contact.copy(),
                    forces=forces,
                    saturated=r.saturated[i],
                    torques=r.torques[i],
                    static_margin=float(tick.stability.margin),
                    dynamic_margin=margins[i],
                )
            )
            self.steps += self.per
            self.saturated += int(ticks.saturated[i])
            self.gap = max(self.gap, float(r.gap[i]))
            self.time = float(ticks.time[i])
            if self.fell_t is None:
                self.reason = _fall(bool(r.belly[i]), pose)
                if self.reason:
                    self.fell_t = tick.t
                    if self.stop_on_fall:
                        return True
        return False

    def run(self, gait: Gait, opt: ModelOptions, wall: float) -> Run:
        """The run's figures."""
        samples = self.samples
        start, direction = self.plan.start, self.plan.direction
        last = samples[-1]
        heights = np.array([s.pose.z for s in samples])
        end = last.commanded
        commanded = float(np.hypot(end.x - start.x, end.y - start.y))
        # The commanded travel plus the body's mean lead over the last whole cycle: the body sways
        # within every cycle (sideways by up to 2 mm), so its position at the last tick alone moves
        # the ratio by a few per cent with the phase the walk ends at.
        lead = [(s.pose.x - s.commanded.x, s.pose.y - s.commanded.y) for s in samples]
        moved = np.array([end.x - start.x, end.y - start.y]) + cycle_mean(lead, gait.period_s)
        left = np.array([-direction[1], direction[0]])
        return Run(
            gait=gait.name,
            dt_s=opt.timestep_s,
            samples=tuple(samples),
            commanded_travel_m=commanded,
            travel_m=float(moved @ direction),
            lateral_m=float(moved @ left),
            commanded_yaw=_turn([start.yaw, *(s.commanded.yaw for s in samples)]),
            yaw=_turn([0.0, *(s.pose.yaw for s in samples)]),
            body_height_mean_m=float(heights.mean()),
            body_height_min_m=float(heights.min()),
            max_roll=max(abs(s.pose.roll) for s in samples),
            max_pitch=max(abs(s.pose.pitch) for s in samples),
            saturated_fraction=self.saturated / self.steps if self.steps else 0.0,
            stance_slip_m=stance_slip(samples),
            loop_gap_m=self.gap,
            fell=self.fell_t is not None,
            fell_t_s=self.fell_t,
            fell_reason=self.reason,
            min_static_margin_m=min(s.static_margin for s in samples),
            min_dynamic_margin_m=min(s.dynamic_margin for s in samples),
            sim_s=self.time,
            wall_s=wall,
        )


def figures(
    robot: Robot,
    gait: Gait,
    *,
    velocity: Velocity | None = None,
    policy: str = "force",
    offset: BodyPose | None = None,
    cycles: float = 3.0,
    options: ModelOptions | None = None,
    seed: int = 0,
    stepping: str = "rollout",
    plan: WalkPlan | None = None,
) -> Figures:
    """`simulate` at the options' timestep and at half of it (one walk plan for both)."""
    opt = options or ModelOptions()
    half = dataclasses.replace(opt, timestep_s=opt.timestep_s / 2)
    check_size(gait, cycles, dt_s=half.timestep_s)
    if plan is None:
        plan = plan_walk(
            robot, gait, velocity=velocity, policy=policy, offset=offset, cycles=cycles, dt_s=half.timestep_s
        )
    runs = [
        simulate(robot, gait, cycles=cycles, options=o, seed=seed, plan=plan, stepping=stepping)
        for o in (opt, half)
    ]
    return Figures(runs[0], runs[1])


@dataclasses.dataclass(frozen=True)
class Spread:
    """One figure over seeds: every value, their mean, the lowest and the spread (max − min)."""

    values: tuple[float, ...]

    @property
    def mean(self) -> float:
        """The mean over seeds."""
        return float(np.mean(self.values))

    @property
    def min(self) -> float:
        """The lowest value."""
        return float(np.min(self.values))

    @property
    def spread(self) -> float:
        """The largest minus the lowest value."""
        return float(np.max(self.values) - np.min(self.values))

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {"values": list(self.values), "mean": self.mean, "min": self.min, "spread": self.spread}


@dataclasses.dataclass(frozen=True)
class Seeds:
    """A gait walked on several seeds (each servo resting elsewhere in its dead band), at one dt."""

    seeds: tuple[int, ...]
    runs: tuple[Run, ...]

    @property
    def walks_on(self) -> int:
        """How many seeds walk."""
        return sum(r.walks for r in self.runs)

    def figure(self, name: str) -> Spread:
        """A `Run` figure (an attribute or property name) over the seeds."""
        return Spread(tuple(float(getattr(r, name)) for r in self.runs))

    def to_dict(self) -> dict:
        """The figures over seeds in people's units."""
        mm = 1e3
        return {
            "seeds": list(self.seeds),
            "walks_on": self.walks_on,
            "of": len(self.runs),
            "fell_on": sum(r.fell for r in self.runs),
            "progress_ratio": self.figure("progress_ratio").to_dict(),
            "travel_mm": _scaled(self.figure("travel_m"), mm),
            "lateral_mm": _scaled(self.figure("lateral_m"), mm),
            "saturated_fraction": self.figure("saturated_fraction").to_dict(),
            "min_static_margin_mm": _scaled(self.figure("min_static_margin_m"), mm),
            "body_height_min_mm": _scaled(self.figure("body_height_min_m"), mm),
        }


def _scaled(spread: Spread, k: float) -> dict:
    return Spread(tuple(v * k for v in spread.values)).to_dict()


def over_seeds(
    robot: Robot,
    gait: Gait,
    seeds: tuple[int, ...],
    *,
    velocity: Velocity | None = None,
    policy: str = "force",
    offset: BodyPose | None = None,
    cycles: float = 3.0,
    options: ModelOptions | None = None,
    first: Run | None = None,
    plan: WalkPlan | None = None,
) -> Seeds:
    """`simulate` on each seed (`first`: the run of `seeds[0]`, already done), one walk plan for all,
    the seeds walked together (`walk_seeds`)."""
    dt_s = (options or ModelOptions()).timestep_s
    if plan is None and len(seeds) > (first is not None):
        plan = plan_walk(
            robot, gait, velocity=velocity, policy=policy, offset=offset, cycles=cycles, dt_s=dt_s
        )
    opt = options or ModelOptions()
    check_size(gait, cycles, dt_s=dt_s)
    runs: list[Run] = [first] if first is not None and seeds else []
    rest = tuple(seeds[len(runs) :])
    if rest and plan is not None:
        runs += walk_seeds(robot, gait, plan, opt, rest)
    return Seeds(tuple(seeds), tuple(runs))


def dynamic_margin(feet: Array, forces: Array, *, loaded_n: float = LOADED_N) -> float:
    """The centre of pressure of the ground forces against the loaded feet's support polygon (m).

    Negative outside; -inf with no foot loaded (pushing down by more than `loaded_n`). With one
    or two loaded feet the polygon is a point or a segment and the margin is zero at best.

    Example:
        >>> feet = np.array([[0.1, 0, 0], [-0.1, 0.1, 0], [-0.1, -0.1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
        >>> f = np.zeros((6, 3)); f[:3, 2] = 1.0
        >>> round(dynamic_margin(feet, f), 4)
        0.0596
    """
    fz = forces[:, 2]
    loaded = fz > loaded_n
    if not loaded.any():
        return -math.inf
    cop = (feet[loaded, :2] * fz[loaded, None]).sum(axis=0) / fz[loaded].sum()
    # The hull and the margin in one call, the margin in plain floats (the same value as
    # `stability_margin`'s, without numpy's per-call cost on a handful of edges).
    polygon, margin, _ = support_and_margin(feet[loaded, :2], cop.tolist())
    if len(polygon) < 3:  # a point or a segment: zero on it at best
        a, b = polygon[0], polygon[-1]
        ab = b - a
        t = float(np.clip((cop - a) @ ab / (ab @ ab), 0.0, 1.0)) if ab @ ab > 0 else 0.0
        return -float(np.linalg.norm(cop - (a + t * ab)))
    return margin


_PAIRS = np.array([(i, j) for i in range(6) for j in range(6) if i != j])
"""Every ordered pair of feet: the candidate edges (start, end) of a support polygon."""
GENERIC_M2 = 1e-12
"""Three loaded feet whose cross product is smaller than this (m²) are (nearly) on one line:
that tick's margin is left to `dynamic_margin`, whose hull decides such cases."""


def dynamic_margins(feet: Array, forces: Array, *, loaded_n: float = LOADED_N) -> Array:
    """`dynamic_margin` of many ticks at once: feet and forces (T, 6, 3), margins (T,) m.

    A tick with three or more loaded feet, no two of them at one point and no three (nearly)
    on one line, has the support polygon whose edges are the pairs of loaded feet with every
    other loaded foot strictly to their left; its margin is the smallest signed distance to
    them, in the same arithmetic as `dynamic_margin` (the same values to the bit). Any other
    tick is handed to `dynamic_margin`.

    Example:
        >>> feet = np.array([[0.1, 0, 0], [-0.1, 0.1, 0], [-0.1, -0.1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
        >>> f = np.zeros((6, 3)); f[:3, 2] = 1.0
        >>> dynamic_margins(feet[None], f[None]).tolist() == [dynamic_margin(feet, f)]
        True
    """
    fz = forces[..., 2]
    loaded = fz > loaded_n
    # The centre of pressure summed in the feet's order, unloaded feet adding an exact zero.
    weighted = np.where(loaded[..., None], feet[..., :2] * fz[..., None], 0.0)
    total = np.where(loaded, fz, 0.0).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = weighted.sum(axis=-2) / total[..., None]
    xy = feet[..., :2]
    a, b = xy[:, _PAIRS[:, 0]], xy[:, _PAIRS[:, 1]]  # (T, 30, 2)
    edge = b - a
    rel = xy[:, None, :, :] - a[:, :, None, :]  # (T, 30, 6, 2): every foot from each start
    cross = edge[..., None, 0] * rel[..., 1] - edge[..., None, 1] * rel[..., 0]  # (T, 30, 6)
    pair_loaded = loaded[:, _PAIRS[:, 0]] & loaded[:, _PAIRS[:, 1]]
    others = loaded[:, None, :] & (np.arange(6) != _PAIRS[:, 0, None]) & (np.arange(6) != _PAIRS[:, 1, None])
    generic = (loaded.sum(axis=-1) >= 3) & ~(
        pair_loaded[..., None] & others & (np.abs(cross) <= GENERIC_M2)
    ).any(axis=(1, 2))
    is_edge = pair_loaded & ~(others & (cross <= 0.0)).any(axis=-1)
    length = np.hypot(edge[..., 0], edge[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        nx, ny = -edge[..., 1] / length, edge[..., 0] / length
    signed = (cop[:, None, 0] - a[..., 0]) * nx + (cop[:, None, 1] - a[..., 1]) * ny
    out = np.where(is_edge, signed, np.inf).min(axis=-1)
    for t in np.flatnonzero(~generic):
        out[t] = dynamic_margin(feet[t], forces[t], loaded_n=loaded_n)
    return out


def stance_slip(samples: list[Sample]) -> float:
    """The farthest any foot slid (m, horizontally) during one of its commanded stances."""
    worst = 0.0
    anchor: list[Array | None] = [None] * 6
    for s in samples:
        for k in range(6):
            if not s.contact[k]:
                anchor[k] = None
            elif anchor[k] is None:
                anchor[k] = s.feet[k, :2].copy()
            else:
                worst = max(worst, float(np.linalg.norm(s.feet[k, :2] - anchor[k])))
    return worst


def _fall(belly: bool, pose: BodyPose) -> str:
    if belly:
        return "belly on the ground"
    if abs(pose.roll) > FALL_TILT or abs(pose.pitch) > FALL_TILT:
        roll, pitch = math.degrees(pose.roll), math.degrees(pose.pitch)
        return f"tipped over (roll {roll:.0f} deg, pitch {pitch:.0f} deg)"
    return ""


def cycle_mean(values: npt.ArrayLike, period_s: float) -> Array:
    """The mean of per-tick `values` (N, …) over the last whole cycle of the gait (all N when
    the walk is shorter than a cycle).

    A whole cycle holds every phase of the gait once, so a sway that repeats every cycle
    averages out and only what is steady stays.

    Example:
        >>> t = np.arange(100) / TICK_RATE_HZ  # 2 s of ticks; a 0.8 s cycle is 40 of them
        >>> sway = 0.3 + np.sin(2 * np.pi * t / 0.8)
        >>> round(float(cycle_mean(sway, 0.8)), 12), round(float(sway[-1]), 3)
        (0.3, 0.456)
    """
    n = max(1, round(period_s * TICK_RATE_HZ))
    return np.asarray(values, dtype=float)[-n:].mean(axis=0)


def _turn(yaws: list[float]) -> float:
    """The total turn (rad) of a sequence of yaw angles, unwrapped across ±π."""
    return float(np.unwrap(np.asarray(yaws, dtype=float))[-1] - yaws[0])


def _direction(walker: Walker) -> Array:
    """The unit vector of the commanded travel in the world (+x when standing still)."""
    v = walker.target
    norm = math.hypot(v.vx, v.vy)
    return np.array([v.vx / norm, v.vy / norm]) if norm > 0 else np.array([1.0, 0.0])
