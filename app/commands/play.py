"""`antleg play`: run a demo (or a recorded CSV) without the browser, optionally on hardware.

    antleg play --list
    antleg play circle-xz --duration 8 --set radius_mm=4
    antleg play phase1-abduction --serial /dev/ttyUSB0            # connect, check, report
    antleg play phase1-abduction --serial /dev/ttyUSB0 --arm      # ... and move the leg
    antleg play line-z --export line-z.csv --check
    antleg play take.csv --keyframes
    antleg play circle-xz --serial /dev/ttyUSB0 --arm --log run.mcap   # ... with a flight log
    antleg play run.mcap --serial /dev/ttyUSB0 --arm                   # a logged run, again

A trajectory that leaves the workspace is refused before anything moves: one line says
where (time, foot point) and why, and the exit status is 2.

On hardware (`--serial`): the bridge connects and handshakes (no answer: exit 2, one line) and
reports the board; nothing moves without `--arm`. While playing, whatever `health.trouble` names
(a lost link, a FAULT, a board that stopped following, reset, re-armed itself or came back) ends
the run with exit 2 and one line, and the board is E-STOPped (the line says whether it confirmed,
waiting up to `health.RETURN_S` for a vanished port). Success says what was checked
(`health.checked_line`). At the end the leg holds the last pose: nothing more is
sent, and the native board's watchdog failsafe (`--failsafe`, sent in CONFIG) takes over after
its hold and relax times; a Maestro or SSC-32 keeps the last pulses. Only Ctrl-C goes limp at
once: E-STOP, exit 130.

`--log FILE.mcap` writes the run's flight log (`app.flightlog`): every tick, and with `--serial`
everything the bridge and the board said. `--foxglove [HOST:]PORT` streams the same messages
live to Foxglove while the run plays. A `.mcap` given as the demo replays a logged run's
commanded inputs, checked as a CSV is (this leg's calibration, reach).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from app import demos
from app.commands._files import Output, Outputs, add_force_argument, plan_outputs
from app.commands._flightlog import add_log_argument, leg_info, log_output, logged_run, open_log
from app.commands._foxglove import add_foxglove_argument
from app.commands._settings import output_file, parse_sets
from app.commands.errors import UsageError
from app.demos.sampling import MAX_SAMPLES
from app.flightlog.recorder import Recorder
from app.flightlog.replay import read_replay
from app.flightlog.robot import LogError
from app.hardware import HardwareError
from app.hardware.bridge import MAX_RATE_HZ, MIN_RATE_HZ, Bridge
from app.hardware.health import RETURN_S, checked_line, stop_line, trouble, wait_stopped
from app.hardware.native import Failsafe
from app.kinematics import Leg
from app.model import resolve_urdf
from app.player import Player
from app.textfile import shown
from app.viewer.recording import record

USES_LEG = True
MAX_RATE = 1000.0
"""Highest player rate accepted (Hz); with --serial the bridge's own range applies."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `antleg play`."""
    parser.add_argument(
        "demo", nargs="?", metavar="DEMO", help="a demo name (see --list), a CSV file or a flight log (.mcap)"
    )
    parser.add_argument("--list", action="store_true", help="list the demos with their labels")
    parser.add_argument("--duration", type=float, metavar="S", help="seconds to play (default: one period)")
    parser.add_argument("--rate", type=float, default=50.0, metavar="HZ", help="player rate (default 50)")
    parser.add_argument("--loop", action="store_true", help="repeat until interrupted")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a demo parameter, e.g. --set amplitude_deg=10 (repeatable)",
    )
    parser.add_argument(
        "--keyframes",
        action="store_true",
        help="treat a CSV's rows as taught poses and replay them smoothly in foot space",
    )
    parser.add_argument(
        "--interpolation",
        choices=("catmull-rom", "min-jerk"),
        default="catmull-rom",
        help="how --keyframes interpolates between poses (default catmull-rom)",
    )
    parser.add_argument("--serial", metavar="PORT", help="mirror to the board on this port or URL")
    parser.add_argument(
        "--protocol",
        choices=("native", "maestro", "ssc32"),
        default="native",
        help="the board's protocol (default native)",
    )
    parser.add_argument(
        "--arm",
        action="store_true",
        help="with --serial: arm the board and play on it (without it, only connect and report)",
    )
    parser.add_argument(
        "--failsafe",
        choices=("off", "hold", "home"),
        default="off",
        help="native board: what its watchdog does once the stream stops (default off: outputs off)",
    )
    parser.add_argument(
        "--export", type=output_file, metavar="FILE.csv", help="write the sampled trajectory as CSV"
    )
    parser.add_argument(
        "--record",
        type=output_file,
        metavar="FILE.viser",
        help="write a recording that plays in a browser (antleg recording FILE)",
    )
    parser.add_argument("--check", action="store_true", help="check (and export) only; do not play")
    add_log_argument(parser)
    add_foxglove_argument(parser, token_options=True)
    add_force_argument(parser)


def _is_file(name: str) -> bool:
    try:
        return Path(name).is_file()
    except (OSError, ValueError):  # a name too long for the file system, an embedded NUL …
        return False


def _trajectory(args: argparse.Namespace, leg: Leg) -> demos.Trajectory:
    name = args.demo
    if name in demos.DEMOS:
        if args.keyframes:
            raise UsageError("--keyframes applies to a CSV file, not to a built-in demo")
        try:
            return demos.DEMOS[name].trajectory(
                leg, duration_s=args.duration, rate_hz=args.rate, **parse_sets(args.set)
            )
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    if name.lower().endswith((".csv", ".mcap")) or _is_file(name):
        if args.set:
            raise UsageError("--set applies to a built-in demo, not to a CSV file or a log")
        try:
            traj = read_replay(name, leg) if name.lower().endswith(".mcap") else demos.read_csv(name, leg)
            if args.keyframes:
                replay = demos.Replay.from_trajectory(traj, interpolation=args.interpolation)
                traj = demos.sample(leg, replay, duration_s=args.duration, rate_hz=args.rate, name=name)
            elif args.duration is not None:
                t = demos.sample_times(args.duration, args.rate)
                q = [traj.at(float(x)) for x in t]
                traj = demos.from_inputs(leg, t, q, name=name)
        except (ValueError, LogError) as exc:
            raise UsageError(str(exc)) from None
        return traj
    raise UsageError(
        f"unknown demo {shown(name[:80])!r} (antleg play --list names them; a CSV file works too)"
    )


def _summary(traj: demos.Trajectory, leg: Leg) -> str:
    f = traj.foot * 1e3
    lo, hi = f.min(axis=0), f.max(axis=0)
    span = ", ".join(f"{c} {a:.2f}..{b:.2f}" for c, a, b in zip("xyz", lo, hi, strict=True))
    peak = float(np.degrees(np.nanmax(np.abs(traj.inputs))))
    usable = float(np.degrees(np.min(np.minimum(-leg.input_min, leg.input_max))))
    return (
        f"{traj.name}: {len(traj)} samples over {traj.duration_s:.2f} s; foot {span} mm; "
        f"inputs within +/-{peak:.1f} deg (usable +/-{usable:.0f} on every channel)"
    )


def run(args: argparse.Namespace) -> int:
    """List, check, export and play."""
    if args.list:
        width = max(map(len, demos.DEMOS))
        for name, spec in demos.DEMOS.items():
            print(f"{name:<{width}}  {spec.label}")
        return 0
    if not args.demo:
        raise UsageError("name a demo (antleg play --list) or a CSV file")
    if not 1.0 <= args.rate <= MAX_RATE:
        raise UsageError(f"--rate must be within 1..{MAX_RATE:g} Hz, got {args.rate}")
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration >= 0.0):
            raise UsageError(f"--duration must be a finite number of seconds >= 0, got {args.duration}")
        if args.duration * args.rate > MAX_SAMPLES:
            raise UsageError(
                f"--duration {args.duration:g} s at {args.rate:g} Hz is more than the {MAX_SAMPLES} "
                f"samples a trajectory may have (at most {MAX_SAMPLES / args.rate:g} s)"
            )
    if args.serial:
        if not MIN_RATE_HZ <= args.rate <= MAX_RATE_HZ:
            raise UsageError(f"--rate with --serial must be within {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g} Hz")
    elif args.arm:
        raise UsageError("--arm needs --serial PORT")
    if args.check and (args.log or args.foxglove):
        raise UsageError(f"{'--log' if args.log else '--foxglove'} records a run, and --check plays none")
    outputs = _outputs(args)
    leg = Leg.from_file(args.leg) if args.leg else Leg()
    traj = _trajectory(args, leg)
    if not traj.duration_s * args.rate <= MAX_SAMPLES:  # a CSV's own times can span any length
        raise UsageError(
            f"{traj.name} lasts {traj.duration_s:g} s: at {args.rate:g} Hz that is more than the "
            f"{MAX_SAMPLES} samples a trajectory may have (at most {MAX_SAMPLES / args.rate:g} s)"
        )
    if traj.first_problem is not None:
        bad = int((~traj.reachable).sum())
        raise UsageError(
            f"{traj.name} leaves the workspace at {traj.first_problem} "
            f"({bad} of {len(traj)} samples unreachable); nothing was played"
        )
    with outputs.people_on_stderr():
        print(_summary(traj, leg))
        if args.export:
            outputs.write("--export", demos.to_csv(traj, leg))
            print(f"wrote {outputs.name('--export')} ({len(traj)} rows)")
        if args.record:
            _record(outputs, leg, traj)
        if args.check:
            return 0
        recorder = open_log(args, leg_info(leg, rate_hz=args.rate), outputs=outputs)
        with logged_run(recorder) as end:
            code = _play(args, leg, traj, recorder)
            end.how = _how(args)
        return code


def _outputs(args: argparse.Namespace) -> Outputs:
    """The files this run writes, checked before anything is computed (`app.commands._files`)."""
    replayed = args.demo if args.demo not in demos.DEMOS else None
    return plan_outputs(
        [
            Output("--export", args.export, binary=False),
            Output("--record", args.record, binary=True, what="a .viser recording"),
            log_output(args),
        ],
        inputs=[replayed, args.leg],
        force=args.force,
    )


def _how(args: argparse.Namespace) -> str:
    if args.serial and not args.arm:
        return "connected and reported; not armed, nothing moved"
    return "played to the end" + (", holding the last pose" if args.serial else "")


def _record(outputs: Outputs, leg: Leg, traj: demos.Trajectory) -> None:
    data = record(leg, resolve_urdf(leg.spec), traj)
    outputs.write("--record", data)
    name = outputs.name("--record")
    if outputs.to_stdout("--record"):
        print(f"wrote a recording to {name} ({len(data) / 1024:.0f} KiB)")
        return
    print(f"wrote {name} ({len(data) / 1024:.0f} KiB); view it with: antleg recording {name}")


def _play(args: argparse.Namespace, leg: Leg, traj: demos.Trajectory, recorder: Recorder | None) -> int:
    if args.serial:
        return _play_serial(args, leg, traj, recorder)
    if recorder is None:
        player = Player(lambda t, q: None, rate_hz=args.rate)
    else:
        player = Player(lambda t, q: recorder.tick(t_s=t, inputs_rad=[q]), rate_hz=args.rate)
    try:
        _run_player(args, player, traj, check=lambda: None)
        # Without a board the motion is only timed: say so, so nobody looks for a moving leg.
        print(_played(args, player, traj) + "; no board given (--serial PORT), so nothing moved")
        return 0
    finally:
        player.stop()


def _run_player(args: argparse.Namespace, player, traj, *, check) -> None:
    """Play `traj`, calling `check()` (which raises to stop) every 0.1 s."""
    tty = sys.stdout.isatty()
    player.play(traj, loop=args.loop)
    while not player.wait(0.1):
        check()
        if tty:
            print(f"\r  {player.position_s:6.2f} / {traj.duration_s:.2f} s", end="", flush=True)
    if tty:
        print()
    if player.error is not None:
        raise UsageError(f"playback stopped: {player.error}")
    check()


def _played(args: argparse.Namespace, player, traj) -> str:
    line = f"played {traj.duration_s:.2f} s in {player.ticks} ticks at {args.rate:g} Hz"
    if player.skipped:
        line += f" ({player.skipped} late ticks skipped)"
    return line


def _play_serial(args: argparse.Namespace, leg, traj, recorder: Recorder | None) -> int:
    """Connect, handshake, report; with --arm play on the board and hold the last pose."""
    failsafe = {"off": Failsafe.OFF, "hold": Failsafe.HOLD, "home": Failsafe.HOME}[args.failsafe]
    observer = recorder.board("leg") if recorder is not None else None
    bridge = Bridge(leg, rate_hz=args.rate, failsafe=failsafe, observer=observer)
    hold = True  # only E-STOP (Ctrl-C) switches the outputs off
    try:
        try:
            status = bridge.connect(args.serial, protocol=args.protocol)
        except HardwareError as exc:
            raise UsageError(str(exc)) from None
        print(f"board: {status.line}", flush=True)
        for warning in status.warnings:
            print(f"warning: {warning}", flush=True)
        if not args.arm:
            print("not armed: nothing moved (add --arm to play on the board)")
            return 0
        bridge.command(traj.inputs[0])
        bridge.arm()
        try:
            player = _play_armed(args, leg, traj, bridge, recorder)
        except UsageError as exc:
            # Whatever stopped the run stops the board: E-STOP, and say whether it took it.
            hold = False
            bridge.estop(by="antleg play (the run failed)")
            left = wait_stopped(lambda: [bridge.status()], confirm_s=0.5, return_s=RETURN_S)
            raise UsageError(f"{exc}; {stop_line(['the board'], left, return_s=RETURN_S)}") from None
        s = bridge.status()
        line = _played(args, player, traj) + f"; {s.frames_sent} frames sent to {args.serial}"
        print(f"{line}; {checked_line([s])}")
        print(f"holding the last pose: {_after_end(s.protocol, bridge)}")
        return 0
    except KeyboardInterrupt:
        hold = False
        bridge.estop(by="Ctrl-C")
        _wait_for(bridge, lambda s: not s.outputs_on, 0.5, None)
        print("\nE-STOP: outputs off", file=sys.stderr, flush=True)
        raise
    finally:
        bridge.close(hold=hold)


def _play_armed(
    args: argparse.Namespace, leg: Leg, traj: demos.Trajectory, bridge: Bridge, recorder: Recorder | None
) -> Player:
    """Play on the armed board until it has reported the last pose; UsageError when it cannot."""
    _wait_for(bridge, lambda s: s.state == "ACTIVE", 2.0, "the board did not arm")
    trips = bridge.status().watchdog_trips

    def check() -> None:
        _check_bridge(bridge, watchdog_trips=trips)

    if recorder is None:
        player = Player(lambda t, q: bridge.command(q), rate_hz=args.rate)
    else:

        def tick(t: float, q: np.ndarray) -> None:
            recorder.tick(t_s=t, inputs_rad=[q])
            bridge.command(q)

        player = Player(tick, rate_hz=args.rate)
    try:
        _run_player(args, player, traj, check=check)
    finally:
        player.stop()
    # The last pose must have reached the board (after slew) before we stop sending.
    slew = leg.spec.limits.slew_us_per_s
    settle_s = 2.0 + (1000.0 / slew if slew > 0 else 0.0)  # time to slew 1000 µs, and some
    try:
        failure = "the board did not confirm the last pose"
        _wait_for(bridge, lambda s: bridge.settled(), settle_s, failure, trips=trips)
    except UsageError as exc:
        why = bridge.unsettled()
        raise UsageError(f"{exc}: {why}" if why else str(exc)) from None
    return player


def _check_bridge(bridge: Bridge, *, watchdog_trips: int | None = None) -> None:
    """Raise UsageError (one line) when the board can no longer be trusted to follow."""
    why = trouble(bridge.status(), watchdog_trips=watchdog_trips)
    if why is not None:
        raise UsageError(why if why.startswith(("bridge FAULT", "link lost")) else f"playback stopped: {why}")


def _wait_for(bridge, predicate, timeout_s: float, failure: str | None, *, trips: int | None = None) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate(bridge.status()):
        if failure is not None:
            _check_bridge(bridge, watchdog_trips=trips)
        if time.monotonic() > deadline:
            if failure is None:
                return
            raise UsageError(f"{failure} ({bridge.status().line})")
        time.sleep(0.01)


def _after_end(protocol: str | None, bridge) -> str:
    if protocol == "native":
        lim = bridge.limits
        return (
            f"the board's watchdog holds for {lim.hold_ms} ms, then after {lim.relax_ms} ms more its "
            f"failsafe acts ({lim.failsafe.name.lower()})"
        )
    return f"the {protocol} keeps the last pulses (it has no watchdog); E-STOP or power off to stop"
