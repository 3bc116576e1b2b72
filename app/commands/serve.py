"""`antleg [serve]`: start the browser app (default http://127.0.0.1:8080).

`--log FILE.mcap` writes a flight log of what goes to the hardware bridge while the app runs:
every command the browser sends it (as the run's ticks), every frame, the board's replies and
the events (connect, arm, E-STOP, FAULT), until the server stops. `--foxglove [HOST:]PORT`
streams the same messages live to Foxglove (with the app's token); then the run's ticks are the
leg as the app shows it (every pose the browser makes, hardware or not), in the log too, and the
bridge's commands stay on their own topic.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

from app.commands._files import add_force_argument, plan_outputs
from app.commands._flightlog import add_log_argument, leg_info, log_output, logged_run, open_log
from app.commands._foxglove import add_foxglove_argument
from app.commands._serving import add_server_arguments, serving_errors, warn_beyond_loopback, warn_no_token
from app.commands.errors import UsageError
from app.flightlog.recorder import Recorder
from app.hardware import PROTOCOL_NAMES, HardwareError
from app.kinematics import Leg
from app.legfile import load_leg
from app.viewer.controller import POLICIES, Pose
from app.viewer.serve import start

USES_LEG = True


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Host, port, access, θ3 policy and an optional serial connection at start."""
    add_server_arguments(parser)
    parser.add_argument(
        "--policy",
        default="manual",
        choices=tuple(POLICIES),
        help="initial theta3 policy",
    )
    parser.add_argument(
        "--serial",
        metavar="PORT",
        default=None,
        help="connect the hardware bridge at start (device path or pyserial URL)",
    )
    parser.add_argument(
        "--protocol",
        default="native",
        choices=PROTOCOL_NAMES,
        help="board protocol for --serial",
    )
    add_log_argument(parser)
    add_foxglove_argument(parser)
    add_force_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Build the app and serve until Ctrl-C."""
    outputs = plan_outputs([log_output(args)], inputs=[args.leg], force=args.force)
    spec = load_leg(args.leg)
    leg = Leg(spec)
    live = getattr(args, "foxglove", None) is not None
    with outputs.people_on_stderr():
        recorder = open_log(args, leg_info(leg, rate_hz=50.0), outputs=outputs, ticks_from_commands=not live)
        with logged_run(recorder) as end:
            code = _serve(args, spec.name, leg, recorder)
            end.how = "the server stopped"
    return code


def _serve(args: argparse.Namespace, name: str, leg: Leg, recorder: Recorder | None) -> int:
    with serving_errors(args):
        try:
            app = start(
                leg,
                host=args.host,
                port=args.port,
                any_port=args.any_port,
                allow_origins=tuple(args.allow_origin),
                token=args.token,
                policy=args.policy,
                serial=args.serial,
                protocol=args.protocol,
                bridge_observer=None if recorder is None else recorder.board("leg"),
            )
        except HardwareError as exc:
            raise UsageError(f"--serial: {exc}") from None
    if recorder is not None and not recorder.ticks_from_commands:
        app.controller.subscribe(pose_logger(recorder), replay=True)
    # Warned once the server runs: a host that cannot be bound is one line, not a warning and an error.
    warn_beyond_loopback("antleg serve", args.host, "this leg (and its hardware)")
    warn_no_token("antleg serve", args.token, "a connected board")
    print(f"antleg: serving {name} at {app.server.url()}  (Ctrl-C to stop)", flush=True)
    app.wait()
    return 0


def pose_logger(recorder: Recorder) -> Callable[[Pose], None]:
    """A listener of the app's controller that makes each pose it publishes a tick."""
    start_ns = recorder.now_ns()

    def log(pose: Pose) -> None:
        recorder.tick(t_s=(recorder.now_ns() - start_ns) / 1e9, inputs_rad=[pose.inputs], foot_m=[pose.foot])

    return log
