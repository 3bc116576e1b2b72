"""`antleg hexapod sim`: walk the gaits in MuJoCo and print what the physics says.

    antleg hexapod sim [--gait G] [--cycles N] [--dt S] [--seed N] [--seeds K] [--body-mass G]
                       [--torque-scale K] [--set NAME=VALUE] [--json]
                       [--sweep body-mass|torque] [--export FILE.csv] [--record FILE.viser]

Every gait (or the one named) is walked from standing at dt and at dt/2; each result carries
the loop gap and whether the two steps agree (`converged`). Each gait is walked again on
`--seeds` seeds in all (default 3: seed, seed + 1, …; each servo rests elsewhere in its dead
band) and the figures given over them: mean, lowest, spread, and on how many it walks.
`--sweep` bisects the heaviest body each gait carries walking on every seed, or the weakest
servo that walks the robot, and gives the bracket with how many seeds walk at each end. Bad input, a walk
past the caps, or a simulation whose state turns non-finite: one line, exit status 2.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import TypeVar

from app.commands._files import Output, Outputs, add_force_argument, plan_outputs
from app.commands._flightlog import RunEnd, add_log_argument, hexapod_info, log_output, logged_run, open_log
from app.commands._foxglove import records_run
from app.commands._output import dumps, tidy
from app.commands._settings import output_file
from app.commands.errors import UsageError
from app.flightlog.messages import quaternion_xyzw
from app.flightlog.recorder import Recorder
from app.hexapod.robot import Robot
from app.hexapod.settings import Walk
from app.physics.export import sim_csv
from app.physics.mjcf import TORQUE_SCALE_RANGE, ModelOptions
from app.physics.sim import SimulationDiverged
from app.physics.sweep import SWEEP_STEPS, SweepResult, body_mass_limit, torque_limit, with_body_mass
from app.physics.walk import (
    MAX_CYCLES,
    STILL_M,
    TICK_RATE_HZ,
    Figures,
    Run,
    Seeds,
    WalkPlan,
    check_size,
    figures,
    over_seeds,
    plan_walk,
)

__all__ = ["DT_RANGE_S", "add_arguments", "run"]

T = TypeVar("T")

DT_RANGE_S = (1e-5, 0.002)
"""The physics timesteps `--dt` takes (s)."""
SWEEPS = ("body-mass", "torque")
DEFAULT_SEEDS = 3
"""Seeds a physics answer is given over, unless told otherwise."""
MAX_SEEDS = 64


def add_arguments(sim: argparse.ArgumentParser) -> None:
    """The options of `antleg hexapod sim` (besides --robot, --gait, --set, --policy)."""
    sim.add_argument(
        "--cycles",
        type=float,
        default=3.0,
        help=f"gait cycles (default 3, at most {MAX_CYCLES:g}; at least the first step: 0.5 for the tripod)",
    )
    sim.add_argument("--dt", type=float, default=0.0005, metavar="S", help="physics step (default 0.0005 s)")
    sim.add_argument(
        "--seed", type=int, default=0, help="where each servo rests in its dead band (default 0)"
    )
    sim.add_argument(
        "--seeds",
        type=int,
        default=DEFAULT_SEEDS,
        metavar="K",
        help=f"walk each gait on K seeds from --seed on (default {DEFAULT_SEEDS}; 1: --seed alone)",
    )
    sim.add_argument("--body-mass", type=float, default=None, metavar="G", help="the body's mass instead")
    sim.add_argument(
        "--torque-scale", type=float, default=1.0, metavar="K", help="every servo's torque_nm times K"
    )
    sim.add_argument(
        "--sweep", choices=SWEEPS, default=None, help="bisect the heaviest body or weakest servo"
    )
    sim.add_argument("--json", action="store_true", help="print one JSON object")
    sim.add_argument(
        "--export",
        type=output_file,
        metavar="FILE.csv",
        help="play's columns plus the simulated body and feet",
    )
    sim.add_argument(
        "--record", type=output_file, metavar="FILE.viser", help="a recording of the simulated walk"
    )
    add_log_argument(sim, default=argparse.SUPPRESS)
    add_force_argument(sim, default=argparse.SUPPRESS)


def options(args: argparse.Namespace) -> ModelOptions:
    """The model options the arguments ask for (UsageError when out of range)."""
    lo, hi = DT_RANGE_S
    if not (math.isfinite(args.dt) and lo <= args.dt <= hi):
        raise UsageError(f"--dt must be within {lo:g}..{hi:g} s, got {args.dt}")
    lo, hi = TORQUE_SCALE_RANGE
    if not (math.isfinite(args.torque_scale) and lo <= args.torque_scale <= hi):
        raise UsageError(f"--torque-scale must be within {lo:g}..{hi:g}, got {args.torque_scale}")
    if not 0 <= args.seed < 2**63:
        raise UsageError(f"--seed must be within 0..2**63-1, got {args.seed}")
    if not 1 <= args.seeds <= MAX_SEEDS or args.seed + args.seeds > 2**63:
        raise UsageError(f"--seeds must be within 1..{MAX_SEEDS} (seeds up to 2**63-1), got {args.seeds}")
    return ModelOptions(timestep_s=args.dt, torque_scale=args.torque_scale)


def run(robot: Robot, args: argparse.Namespace, walks: dict[str, Walk]) -> int:
    """Simulate each gait of `walks` (already checked settings) and print the figures."""
    opt = options(args)
    if args.body_mass is not None:
        try:
            robot = with_body_mass(robot, args.body_mass)
        except ValueError as exc:
            raise UsageError(f"--body-mass: {exc}") from None
    try:  # every size before the first run
        for walk in walks.values():
            check_size(walk.gait, args.cycles, dt_s=opt.timestep_s)
    except ValueError as exc:
        raise UsageError(f"--cycles: {exc}") from None
    if (args.export or args.record or records_run(args)) and len(walks) != 1:
        raise UsageError("--export, --record, --log and --foxglove take one gait: add --gait")
    if records_run(args) and args.sweep:
        raise UsageError("--log and --foxglove record one simulated walk, not a sweep")
    outputs = plan_outputs(
        [
            Output("--export", args.export, binary=False),
            Output("--record", args.record, binary=True, what="a .viser recording"),
            log_output(args),
        ],
        inputs=[getattr(args, "robot", None), getattr(args, "leg", None)],
        force=bool(getattr(args, "force", False)),
        stdout_for="--json" if args.json else None,
    )
    with outputs.people_on_stderr():
        return _run(robot, args, walks, opt, outputs)


def _run(
    robot: Robot, args: argparse.Namespace, walks: dict[str, Walk], opt: ModelOptions, outputs: Outputs
) -> int:
    if args.sweep:
        return _simulated(lambda: _sweep(robot, args, walks, opt))
    # A live stream is there before the walk is computed: a taken port is one line at once, and
    # Foxglove can connect while MuJoCo works (the walk streams at its pace once computed).
    early = (
        open_log(args, hexapod_info(robot, rate_hz=TICK_RATE_HZ), outputs=outputs)
        if getattr(args, "foxglove", None)
        else None
    )
    plans: dict[str, WalkPlan] = {}  # each gait's walk planned once: dt, dt/2 and every seed
    with logged_run(early) as end:
        results = _simulated(
            lambda: _walks(robot, args, walks, opt, outputs, recorder=early, end=end, plans=plans)
        )
    # The other seeds after the first seed's walk is logged (or streamed): the log is that one walk.
    spread = _simulated(
        lambda: {
            name: _seeds(robot, args, walks[name], opt, f.run, plans.get(name)) for name, f in results.items()
        }
    )
    out = {
        "robot": robot.name,
        "total_mass_g": robot.total_mass_kg * 1e3,
        "body_mass_g": robot.body_mass_kg * 1e3,
        "policy": args.policy,
        "seed": args.seed,
        "torque_scale": opt.torque_scale,
        "seeds": list(_seed_list(args)),
        "gaits": {name: {**f.to_dict(), "over_seeds": spread[name].to_dict()} for name, f in results.items()},
    }
    if args.json:
        print(dumps(tidy(out)))
    else:
        print(
            f"{robot.name}: {robot.total_mass_kg * 1e3:.1f} g "
            f"({robot.body_mass_kg * 1e3:.1f} g body), in MuJoCo"
        )
        for name, f in results.items():
            print(_text(name, f, spread[name]))
    return 0


def _seed_list(args: argparse.Namespace) -> tuple[int, ...]:
    return tuple(range(args.seed, args.seed + args.seeds))


def _seeds(
    robot: Robot, args: argparse.Namespace, walk: Walk, opt: ModelOptions, first: Run, plan: WalkPlan | None
) -> Seeds:
    """The gait on every seed at dt (the first seed's run is the one already done)."""
    return over_seeds(
        robot,
        walk.gait,
        _seed_list(args),
        velocity=walk.velocity,
        policy=args.policy,
        offset=walk.offset,
        cycles=args.cycles,
        options=opt,
        first=first,
        plan=plan,
    )


def _figures(
    robot: Robot,
    args: argparse.Namespace,
    walk: Walk,
    opt: ModelOptions,
    plans: dict[str, WalkPlan],
    name: str,
) -> Figures:
    plans[name] = plan_walk(
        robot,
        walk.gait,
        velocity=walk.velocity,
        policy=args.policy,
        offset=walk.offset,
        cycles=args.cycles,
        dt_s=opt.timestep_s / 2,
    )
    return figures(
        robot,
        walk.gait,
        velocity=walk.velocity,
        policy=args.policy,
        offset=walk.offset,
        cycles=args.cycles,
        options=opt,
        seed=args.seed,
        plan=plans[name],
    )


def _outputs(robot: Robot, args: argparse.Namespace, fig: Figures, outputs: Outputs) -> None:
    if args.export:
        outputs.write("--export", sim_csv(fig.run))
    if args.record:
        try:  # lazily, as `antleg hexapod` serves: only a recording needs viser
            from app.viewer.hexapod.simrecording import record_sim
        except ImportError as exc:
            raise UsageError(f"--record is not available in this build ({exc})") from None
        outputs.write("--record", record_sim(robot, fig.run))


def _walks(
    robot: Robot,
    args: argparse.Namespace,
    walks: dict[str, Walk],
    opt: ModelOptions,
    outputs: Outputs,
    *,
    recorder: Recorder | None,
    end: RunEnd,
    plans: dict[str, WalkPlan],
) -> dict[str, Figures]:
    """Each walk's figures (each walk's plan kept in `plans`); with one walk its exports and its
    log (or stream)."""
    results = {name: _figures(robot, args, w, opt, plans, name) for name, w in walks.items()}
    if args.export or args.record:
        (fig,) = results.values()
        _outputs(robot, args, fig, outputs)
    if records_run(args):
        (fig,) = results.values()
        _log(robot, args, fig.run, outputs, recorder=recorder, end=end)
    return results


def _simulated(compute: Callable[[], T]) -> T:
    """`compute()`, with a simulation that diverges or a bad value one line."""
    try:
        return compute()
    except SimulationDiverged as exc:
        raise UsageError(str(exc)) from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _log(
    robot: Robot,
    args: argparse.Namespace,
    run: Run,
    outputs: Outputs,
    *,
    recorder: Recorder | None,
    end: RunEnd,
) -> None:
    """The simulated walk as a flight log: each tick's commands and the simulated body, feet,
    contact forces, servo torques and saturation, stamped at their simulated time from now
    (`recorder`: one already open, ended by the caller; None: opened and ended here)."""
    if recorder is not None:
        _log_into(recorder, run, end)
        return
    rate_hz = 1.0 / (run.samples[1].t - run.samples[0].t) if len(run.samples) > 1 else 50.0
    recorder = open_log(args, hexapod_info(robot, rate_hz=rate_hz), outputs=outputs)
    with logged_run(recorder) as own_end:
        assert recorder is not None
        _log_into(recorder, run, own_end)


def _log_into(recorder: Recorder, run: Run, end: RunEnd) -> None:
    """Each sample as a tick and a physics step, due at its simulated time from now."""
    start = recorder.now_ns()
    for s in run.samples:
        at = start + round((s.t - run.samples[0].t) * 1e9)
        recorder.tick(
            t_s=s.t, inputs_rad=s.inputs, foot_m=s.commanded_feet, pose=s.commanded.values(), at_ns=at
        )
        recorder.physics(
            t_s=s.t,
            body_position_m=(s.pose.x, s.pose.y, s.pose.z),
            body_orientation_xyzw=quaternion_xyzw(s.pose.matrix()[:3, :3]),
            contact_force_n=s.forces,
            torque_nm=s.torques.reshape(-1),
            saturated=s.saturated.reshape(-1),
            at_ns=at,
        )
    end.how = f"simulated walk ended: {'fell (' + run.fell_reason + ')' if run.fell else 'standing'}"


def _sweep(robot: Robot, args: argparse.Namespace, walks: dict[str, Walk], opt: ModelOptions) -> int:
    find = body_mass_limit if args.sweep == "body-mass" else torque_limit
    results: dict[str, SweepResult] = {
        name: find(robot, w.gait, options=opt, seeds=_seed_list(args)) for name, w in walks.items()
    }
    out = {
        "robot": robot.name,
        "sweep": args.sweep,
        "steps": SWEEP_STEPS,
        "criterion": "travel >= 90 % of commanded and no fall, on every seed",
        "seeds": list(_seed_list(args)),
        "dt_s": opt.timestep_s,
        "gaits": {name: r.to_dict() for name, r in results.items()},
    }
    if args.sweep == "torque":
        torque = float(robot.legs[0].torque.max())
        for d in out["gaits"].values():
            d["torque_nm"] = None if d["walks_at"] is None else d["walks_at"] * torque
    if args.json:
        print(dumps(tidy(out)))
        return 0
    what = "heaviest body that walks" if args.sweep == "body-mass" else "weakest servo that walks"
    print(
        f"{robot.name}: {what} ({SWEEP_STEPS} bisection steps, travel >= 90 % and no fall "
        f"on every one of {args.seeds} seed{'s' if args.seeds > 1 else ''})"
    )
    for name, r in results.items():
        print(f"  {name:<7} {r.text()}; {r.runs} runs")
    return 0


def _text(name: str, f: Figures, seeds: Seeds) -> str:
    d = f.to_dict()
    ratio = seeds.figure("progress_ratio")
    values = " / ".join(f"{v:.1%}" for v in ratio.values)
    what = "travel" if f.run.commanded_travel_m > STILL_M else "turn"
    over = (
        f"  {f'over {len(seeds.runs)} seeds':<17}{what} {values}: mean {ratio.mean:.1%}, "
        f"lowest {ratio.min:.1%}, spread {ratio.spread:.1%}; walks on {seeds.walks_on} of {len(seeds.runs)}"
    )
    verdict = (
        f"FELL at t = {d['fell_t_s']:.2f} s: {d['fell_reason']}"
        if d["fell"]
        else ("walks" if d["walks"] else "falls short")
    )
    half = d["half_step"]
    converged = "converged" if d["converged"] else "NOT converged"
    moves = f.run.commanded_travel_m > STILL_M
    travel = (
        f"  travel           {d['travel_mm']:.1f} of {d['commanded_travel_mm']:.1f} mm "
        f"= {d['travel_ratio']:.1%}, {d['lateral_mm']:+.1f} mm to its left"
        f" (dt/2: {half['travel_mm']:.1f} mm; {converged})"
        if moves
        else f"  travel           none commanded; moved {d['travel_mm']:+.1f} mm, "
        f"{d['lateral_mm']:+.1f} mm left"
    )
    turn = (
        [
            f"  turn             {d['yaw_deg']:.1f} of {d['commanded_yaw_deg']:.1f} deg "
            f"= {d['yaw_ratio']:.1%}" + ("" if moves else f" (dt/2: {half['yaw_deg']:.1f} deg; {converged})")
        ]
        if math.isfinite(d["yaw_ratio"])
        else []
    )
    return "\n".join(
        [
            f"\n{name}:",
            travel,
            *turn,
            f"  body height      mean {d['body_height_mean_mm']:.2f} mm, "
            f"lowest {d['body_height_min_mm']:.2f} mm",
            f"  attitude         roll up to {d['max_roll_deg']:.2f} deg, "
            f"pitch up to {d['max_pitch_deg']:.2f} deg",
            f"  servos           at their torque limit in {d['saturated_fraction']:.1%} of the steps",
            f"  stance slip      {d['stance_slip_mm']:.2f} mm; loop gap {d['loop_gap_mm'] * 1e3:.2f} um",
            f"  margins          static min {d['min_static_margin_mm']:.2f} mm, dynamic min "
            f"{d['min_dynamic_margin_mm']:.2f} mm",
            f"  speed            {d['realtime_factor']:.1f}x real time at dt = {d['dt_s']:g} s",
            f"  verdict          {verdict} (seed {seeds.seeds[0]})",
            over,
        ]
    )
