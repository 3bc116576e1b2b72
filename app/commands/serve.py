"""`antleg [serve]`: start the browser app (default http://127.0.0.1:8080).

`--log FILE.mcap` writes a flight log of what goes to the hardware bridge while the app runs:
every command the browser sends it (as the run's ticks), every frame, the board's replies and
the events (connect, arm, E-STOP, FAULT), until the server stops.
"""

from __future__ import annotations

import argparse

from app.commands._files import add_force_argument, plan_outputs
from app.commands._flightlog import add_log_argument, leg_info, log_output, logged_run, open_log
from app.commands._serving import add_server_arguments, serving_errors, warn_beyond_loopback, warn_no_token
from app.commands.errors import UsageError
from app.flightlog.recorder import Recorder
from app.hardware import PROTOCOL_NAMES, HardwareError
from app.kinematics import Leg
from app.legfile import load_leg
from app.viewer.controller import POLICIES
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
    add_force_argument(parser)


def run(args: argparse.Namespace) -> int:
    """Build the app and serve until Ctrl-C."""
    outputs = plan_outputs([log_output(args)], inputs=[args.leg], force=args.force)
    spec = load_leg(args.leg)
    leg = Leg(spec)
    with outputs.people_on_stderr():
        recorder = open_log(args, leg_info(leg, rate_hz=50.0), outputs=outputs, ticks_from_commands=True)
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
    # Warned once the server runs: a host that cannot be bound is one line, not a warning and an error.
    warn_beyond_loopback("antleg serve", args.host, "this leg (and its hardware)")
    warn_no_token("antleg serve", args.token, "a connected board")
    print(f"antleg: serving {name} at {app.server.url()}  (Ctrl-C to stop)", flush=True)
    app.wait()
    return 0
