"""`antleg hexapod`: the six-legged robot, in the browser or at the command line.

    antleg hexapod [--robot FILE] [--host H] [--port P]     # the viewer
    antleg hexapod check [--gait G] [--set NAME=VALUE] [--json]
    antleg hexapod play [--gait G] [--duration S] [--set ...] [--export FILE.csv]
    antleg hexapod sim [--gait G] [--sweep body-mass|torque] [--json] [--export FILE.csv]
    antleg hexapod describe [--json]

`check` walks each gait (or the one named) from standing and prints its figures; a gait that
is not reachable everywhere or not statically stable everywhere ends with one line on stderr
and exit status 2. `play` walks a gait and exports it; it refuses, before anything is sampled,
a gait that fails the check. `--leg FILE` gives every leg that leg file instead of the robot
file's.

`--foxglove [HOST:]PORT` (on `play`, `sim` and the viewer) streams the same messages live to
Foxglove, each when it is due. `--log FILE.mcap` (on `play` and the viewer) writes a flight
log (`app.flightlog`): `play` logs
the walk's ticks (inputs, feet, body pose) due from the start of the walk and, with boards,
everything each bridge and board said; the viewer logs every tick of its gait clock, each
start, stop and refusal of the walk, and everything the boards of its Hardware folder said.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from app.commands import _hexboards, _hexsim
from app.commands._files import Output, Outputs, add_force_argument, plan_outputs
from app.commands._flightlog import (
    add_log_argument,
    hexapod_info,
    log_output,
    log_walk,
    logged_run,
    open_log,
)
from app.commands._foxglove import add_foxglove_argument
from app.commands._output import dumps, tidy
from app.commands._serving import add_server_arguments, serving_errors, warn_beyond_loopback, warn_no_token
from app.commands._settings import output_file, parse_sets
from app.commands.errors import UsageError
from app.flightlog.recorder import Recorder
from app.hexapod.bodyik import PoseRefused, pose_ranges
from app.hexapod.check import GaitReport, check_gait
from app.hexapod.gait import GAITS
from app.hexapod.play import Recording, record, tick_count, write_csv
from app.hexapod.robot import Robot
from app.hexapod.robotfile import load_robot, with_leg_file
from app.hexapod.settings import SETTINGS, Walk, apply_settings
from app.hexapod.theta3 import POLICIES
from app.hexapod.walker import Walker

USES_LEG = True  # --leg gives every leg that leg file instead of the robot file's

_SUPPRESS = argparse.SUPPRESS


def _robot_option(parser: argparse.ArgumentParser, *, default: object) -> None:
    parser.add_argument(
        "--robot", metavar="FILE", default=default, help="robot file (default: the built-in hexapod)"
    )
    if default is _SUPPRESS:
        # `antleg hexapod` itself has `--leg` (every command has); the actions take it too.
        parser.add_argument(
            "--leg", metavar="FILE", default=_SUPPRESS, help="give every leg this leg file instead"
        )


def _walk_options(parser: argparse.ArgumentParser, *, all_gaits: bool) -> None:
    what = "the gait (default: every gait)" if all_gaits else "the gait (default tripod)"
    parser.add_argument("--gait", choices=tuple(GAITS), default=None if all_gaits else "tripod", help=what)
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a gait parameter, the velocity or the body pose, e.g. --set stride_mm=10 (repeatable; "
        "see describe)",
    )
    parser.add_argument(
        "--policy", choices=POLICIES, default="force", help="how each leg chooses theta3 (default force)"
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """`--robot`, `--host`, `--port`, and the sub-commands check, play, describe."""
    _robot_option(parser, default=None)
    add_server_arguments(parser)
    add_log_argument(parser)
    add_foxglove_argument(parser)
    add_force_argument(parser)
    sub = parser.add_subparsers(dest="action", metavar="ACTION", parser_class=type(parser))

    check = sub.add_parser("check", help="walk each gait from standing and print its figures")
    _robot_option(check, default=_SUPPRESS)
    _walk_options(check, all_gaits=True)
    _rate_option(
        check,
        "ticks per second the gait is sampled at (default 100; play checks at its own --rate)",
        default=100.0,
    )
    check.add_argument("--json", action="store_true", help="print one JSON object")
    _names_itself(check)

    play = sub.add_parser("play", help="walk a gait; export it as CSV")
    _robot_option(play, default=_SUPPRESS)
    _walk_options(play, all_gaits=False)
    play.add_argument("--duration", type=float, default=None, metavar="S", help="seconds (default: 2 cycles)")
    _rate_option(play, "ticks per second (default 50; 5..200 with --serial)")
    play.add_argument("--export", type=output_file, metavar="FILE.csv", help="write every tick as CSV")
    add_log_argument(play, default=_SUPPRESS)
    add_foxglove_argument(play, default=_SUPPRESS, token_options=True)
    add_force_argument(play, default=_SUPPRESS)
    _hexboards.add_arguments(play)
    _names_itself(play)

    sim = sub.add_parser("sim", help="walk each gait in MuJoCo: travel, sag, servo limits, falls")
    _robot_option(sim, default=_SUPPRESS)
    _walk_options(sim, all_gaits=True)
    _hexsim.add_arguments(sim)
    add_foxglove_argument(sim, default=_SUPPRESS, token_options=True)
    _names_itself(sim)

    describe = sub.add_parser("describe", help="the robot: mounts, legs, masses, channels, pose ranges")
    _robot_option(describe, default=_SUPPRESS)
    describe.add_argument("--json", action="store_true", help="print one JSON object")
    _names_itself(describe)


def _names_itself(action: argparse.ArgumentParser) -> None:
    # A sub-command's defaults win over its parent's, so its errors read `antleg hexapod check:`.
    action.set_defaults(_prog=action.prog, _parser=action)


def run(args: argparse.Namespace) -> int:
    """Dispatch to the sub-command (no sub-command: the viewer)."""
    robot = load(args)
    action = getattr(args, "action", None)
    for option in ("log", "foxglove"):
        if action in ("check", "describe") and getattr(args, option, None):
            raise UsageError(f"--{option} records a run: {action} runs none (use it with play or the viewer)")
    if action == "check":
        return _check(robot, args)
    if action == "play":
        return _play(robot, args)
    if action == "describe":
        return _describe(robot, args)
    if action == "sim":
        names = [args.gait] if args.gait else list(GAITS)
        return _hexsim.run(robot, args, {name: _walk(robot, args, name) for name in names})
    return _serve(robot, args)


def load(args: argparse.Namespace) -> Robot:
    """The robot that `--robot` (and `--leg`) name."""
    spec = load_robot(args.robot)
    if getattr(args, "leg", None):
        spec = with_leg_file(spec, args.leg)
    return Robot(spec)


def _rate_option(parser: argparse.ArgumentParser, text: str, *, default: float = 50.0) -> None:
    # check and play take the same rates, and play checks the walk at the rate it plays it.
    parser.add_argument("--rate", type=float, default=default, metavar="HZ", help=text)


def _walk(robot: Robot, args: argparse.Namespace, gait_name: str) -> Walk:
    sets = parse_sets(args.set)
    try:
        return apply_settings(robot, GAITS[gait_name], sets)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def _check(robot: Robot, args: argparse.Namespace) -> int:
    names = [args.gait] if args.gait else list(GAITS)
    reports: dict[str, GaitReport] = {}
    for name in names:
        walk = _walk(robot, args, name)
        try:
            tick_count(walk.gait.period_s, args.rate)  # the rates play takes
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        reports[name] = check_gait(
            robot,
            walk.gait,
            velocity=walk.velocity,
            policy=args.policy,
            offset=walk.offset,
            rate_hz=args.rate,
        )
    if args.json:
        out = {
            "robot": robot.name,
            "policy": args.policy,
            "total_mass_g": robot.total_mass_kg * 1e3,
            "body_mass_g": robot.body_mass_kg * 1e3,
            "ok": all(r.ok for r in reports.values()),
            "carries": all(r.carries for r in reports.values()),
            "gaits": {name: r.to_dict() for name, r in reports.items()},
        }
        print(dumps(tidy(out)))
    else:
        print(
            f"{robot.name}: {robot.total_mass_kg * 1e3:.1f} g ({robot.body_mass_kg * 1e3:.1f} g body), "
            f"theta3 policy {args.policy}"
        )
        for report in reports.values():
            print(_report_text(robot, report))
    failed = [(name, r) for name, r in reports.items() if not r.ok]
    if failed:
        name, report = failed[0]
        raise UsageError(f"{name}: {'; '.join(report.failures())}")
    return 0


def _report_text(robot: Robot, r: GaitReport) -> str:
    g = r.gait
    carries = "carries" if r.carries else "CANNOT carry"
    reach = f"every tick ({r.samples} over {r.duration_s:.2f} s)" if r.all_reachable else f"NO: {r.fault}"
    lines = [
        f"\n{g.name}: duty {g.duty_factor:.3f}, stride {g.stride_mm:g} mm, step {g.step_height_mm:g} mm, "
        f"period {g.period_s:g} s",
        f"  speed            {r.speed_mm_s:.1f} mm/s = {r.body_lengths_per_s:.3f} body lengths/s"
        + (f", turning {r.yaw_rate_deg_s:.1f} deg/s" if abs(r.yaw_rate_deg_s) > 0.05 else ""),
        f"  stability margin min {r.min_margin_mm:.2f} mm (t = {r.min_margin_t_s:.2f} s)",
        f"  stroke margin    worst {r.worst_stroke_margin_deg:.2f} deg (leg {r.worst_stroke_leg})",
        f"  servo torque     worst {r.worst_torque_nm * 1e3:.3f} mN·m = {r.worst_torque_ratio:.0%} of "
        f"torque_nm (leg {r.worst_torque_leg} channel {r.worst_torque_channel}): {carries}",
        f"  body mass limit  {r.body_mass_limit_g:.1f} g (this body {robot.body_mass_kg * 1e3:.1f} g); "
        f"largest foot load {r.max_leg_load_n:.3f} N",
        f"  reachable        {reach}",
    ]
    if r.notice:
        lines.append(f"  note             {r.notice}")
    lines.append(f"  verdict          {'passes' if r.ok else 'FAILS: ' + '; '.join(r.failures())}")
    return "\n".join(lines)


def outputs_of(args: argparse.Namespace, *more: Output) -> Outputs:
    """The files a hexapod action writes (`--log` and `more`), checked before anything runs;
    the robot and leg files are its inputs."""
    return plan_outputs(
        [*more, log_output(args)],
        inputs=[getattr(args, "robot", None), getattr(args, "leg", None)],
        force=bool(getattr(args, "force", False)),
    )


def _play(robot: Robot, args: argparse.Namespace) -> int:
    outputs = outputs_of(args, Output("--export", args.export, binary=False))
    with outputs.people_on_stderr():
        return _play_to(robot, args, outputs)


def _play_to(robot: Robot, args: argparse.Namespace, outputs: Outputs) -> int:
    walk = _walk(robot, args, args.gait)
    duration = 2.0 * walk.gait.period_s if args.duration is None else args.duration
    _hexboards.check_rate(args)
    try:
        tick_count(duration, args.rate)  # before the check, which samples the gait itself
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    report = check_gait(
        robot, walk.gait, velocity=walk.velocity, policy=args.policy, offset=walk.offset, rate_hz=args.rate
    )
    if not report.ok:
        raise UsageError(f"{walk.gait.name} refused: {'; '.join(report.failures())}")
    walker = Walker(robot, walk.gait, velocity=walk.velocity, policy=args.policy, offset=walk.offset)
    try:
        recording = record(walker, duration_s=duration, rate_hz=args.rate)
    except (PoseRefused, ValueError) as exc:
        raise UsageError(str(exc)) from None
    if args.export:
        outputs.write("--export", write_csv(recording))
    recorder = open_log(args, hexapod_info(robot, rate_hz=args.rate), outputs=outputs)
    with logged_run(recorder) as end:
        exported = outputs.name("--export") if args.export else None
        code = play_recording(robot, recording, args, recorder=recorder, exported=exported)
        end.how = (
            "walked to the end" if not _hexboards.wants_boards(args) or args.arm else "connected, not armed"
        )
    return code


def play_recording(
    robot: Robot,
    recording: Recording,
    args: argparse.Namespace,
    *,
    recorder: Recorder | None = None,
    exported: str | None = None,
) -> int:
    """What `play` does with a checked, sampled walk: the summary (the hook for the boards:
    `app.hexapod.play.pulse_frames(robot, recording.ticks)` gives each tick's 24 pulses)."""
    p0, p1 = recording.pose[0], recording.pose[-1]
    dist = float(((p1[:2] - p0[:2]) ** 2).sum() ** 0.5) * 1e3
    swings = int((recording.contact[1:] & ~recording.contact[:-1]).sum())
    print(
        f"{robot.name}, {args.gait}: {len(recording.t)} ticks over "
        f"{recording.t[-1]:.2f} s, body moved {dist:.1f} mm, {swings} steps"
        + (f"; wrote {exported}" if exported else "")
    )
    if _hexboards.wants_boards(args):
        return _hexboards.mirror(robot, recording, args, recorder=recorder)
    log_walk(recorder, recording)
    return 0


def _describe(robot: Robot, args: argparse.Namespace) -> int:
    out = robot.describe()
    ranges = pose_ranges(robot)
    out["pose_ranges"] = {
        axis: {
            "low": lo,
            "high": hi,
            "unit": "mm" if axis in ("x", "y", "z") else "deg",
            "low_limit": r.low_reason,
            "high_limit": r.high_reason,
        }
        for axis, r in ranges.items()
        for lo, hi in [r.in_units()]
    }
    out["gaits"] = {
        name: {
            "lift_phase": list(g.lift_phase),
            "duty_factor": g.duty_factor,
            "step_height_mm": g.step_height_mm,
            "stride_mm": g.stride_mm,
            "period_s": g.period_s,
            "speed_mm_s": g.speed_mm_s,
            "label": g.label,
        }
        for name, g in GAITS.items()
    }
    out["policies"] = list(POLICIES)
    out["settings"] = {k: {"low": lo, "high": hi, "meaning": m} for k, (lo, hi, m) in SETTINGS.items()}
    if args.json:
        print(dumps(tidy(out)))
        return 0
    print(
        f"{out['name']} ({out['source']}): {out['total_mass_g']:.1f} g, body {out['body']['mass_g']:g} g, "
        f"length {out['body']['length_mm']:.1f} mm, standing {out['body']['standing_height_mm']:g} mm high"
    )
    for leg in out["legs"]:
        x, y, z = leg["position_mm"]
        print(
            f"  leg {leg['k']} {leg['name']:<13} at ({x:g}, {y:g}, {z:g}) mm, yaw {leg['yaw_deg']:g} deg"
            f"{', mirrored' if leg['mirrored'] else ''}, {leg['mass_g']:g} g"
        )
    b = out["boards"]
    print(f"  boards: {b['protocol']}, {ports_text(b['ports'])}")
    print("  body pose range from standing (others held):")
    for axis, r in out["pose_ranges"].items():
        print(f"    {axis:<5} {r['low']:+7.2f} .. {r['high']:+7.2f} {r['unit']}")
    return 0


def _serve(robot: Robot, args: argparse.Namespace) -> int:
    try:  # lazily: viser is only for the viewer, and `check`/`play`/`describe` must not load it
        from app.viewer.hexapod import start
    except ImportError as exc:
        raise UsageError(f"the hexapod viewer is not available in this build ({exc})") from None
    outputs = outputs_of(args)
    with outputs.people_on_stderr():
        recorder = open_log(args, hexapod_info(robot, rate_hz=50.0), outputs=outputs)
        return _serve_logged(robot, args, recorder, start)


def _serve_logged(
    robot: Robot, args: argparse.Namespace, recorder: Recorder | None, start: Callable[..., Any]
) -> int:
    with logged_run(recorder) as end:
        with serving_errors(args):
            app = start(
                robot,
                host=args.host,
                port=args.port,
                any_port=args.any_port,
                allow_origins=tuple(args.allow_origin),
                token=args.token,
                board_observers=None if recorder is None else [recorder.board(n) for n in robot.names],
            )
        if recorder is not None:
            # A live stream starts with the robot as it stands (a log only with what happens).
            live = getattr(args, "foxglove", None) is not None
            app.controller.subscribe(frame_logger(recorder), replay=live)
        warn_beyond_loopback("antleg hexapod", args.host, "this robot (and its hardware)")
        warn_no_token("antleg hexapod", args.token, "its connected boards")
        print(f"antleg hexapod: serving {robot.name} at {app.server.url()}  (Ctrl-C to stop)", flush=True)
        app.wait()
        end.how = "the server stopped"
    return 0


def frame_logger(recorder: Recorder) -> Callable[[Any], None]:
    """A listener of the viewer's controller that logs each tick and each change of the walk."""

    def log(frame: Any) -> None:
        tick = frame.tick
        recorder.tick(
            t_s=tick.t,
            inputs_rad=tick.solution.inputs,
            foot_m=tick.solution.feet_world,
            pose=tick.pose.values(),
        )
        if frame.source != "tick":
            recorder.event("INFO", f"walk: {frame.source}", source="viewer")
        if frame.refusal and frame.source in ("tick", "stop", "pose"):
            recorder.event("WARN", f"refused: {frame.refusal}", source="viewer")

    return log


def ports_text(ports: list[str]) -> str:
    """The boards' ports as `describe` prints them: "given on the command line" said once.

    Example:
        >>> ports_text(["", "", ""])
        'every port given on the command line (--serial)'
        >>> ports_text(["/dev/ttyUSB0", ""])
        'ports /dev/ttyUSB0, leg 2 given on the command line (--serial)'
    """
    if not any(ports):
        return "every port given on the command line (--serial)"
    given = [p for p in ports if p]
    left = [str(k + 1) for k, p in enumerate(ports) if not p]
    text = f"ports {', '.join(given)}"
    if left:
        text += f", leg{'s' if len(left) > 1 else ''} {', '.join(left)} given on the command line (--serial)"
    return text
