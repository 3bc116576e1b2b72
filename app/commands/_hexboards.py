"""`antleg hexapod play --serial ... --arm`: a checked walk mirrored to the robot's boards.

Six native boards, one per leg, or one Maestro / SSC-32 whose port the six legs' bridges share
in process (`app.hardware.sharedport`, each leg at its `channel_offset`), through one
`BoardGroup` (`app.hardware.group`): every bridge is connected and handshaken first, then all
are armed together (only with `--arm`; without it nothing moves), the walk is played on the
body's one clock, and whatever stops one board stops them all and ends the command with one
line naming the leg, what the E-STOP achieved, and exit status 2. Success is said only once
every board has confirmed the last pose, and says what was checked (`health.checked_line`).
"""

from __future__ import annotations

import argparse
import sys

from app.commands._flightlog import log_walk
from app.commands.errors import UsageError
from app.flightlog.recorder import Recorder
from app.hardware import HardwareError, maestro
from app.hardware.bridge import MAX_RATE_HZ, MIN_RATE_HZ
from app.hardware.group import BoardGroup
from app.hardware.health import RETURN_S, checked_line, stop_line
from app.hardware.sharedport import offset_leg
from app.hexapod.play import Recording
from app.hexapod.robot import Robot
from app.kinematics import Leg

__all__ = ["add_arguments", "check_rate", "mirror", "wants_boards"]


def add_arguments(play: argparse.ArgumentParser) -> None:
    """`--serial PORT` (repeatable: one per leg) and `--arm`."""
    play.add_argument(
        "--serial",
        action="append",
        metavar="PORT",
        help="mirror the walk to the boards: native, one port per leg in leg order (repeat six times); "
        "maestro or ssc32, the one board's port; omitted with --arm: the robot file's ports",
    )
    play.add_argument(
        "--arm", action="store_true", help="arm the boards and move them (without it nothing moves)"
    )


def wants_boards(args: argparse.Namespace) -> bool:
    """The walk goes to the boards: `--serial` or `--arm` was given."""
    return bool(getattr(args, "serial", None)) or bool(getattr(args, "arm", False))


def check_rate(args: argparse.Namespace) -> None:
    """With boards, `--rate` within what a bridge takes (before anything is sampled)."""
    if wants_boards(args) and not MIN_RATE_HZ <= args.rate <= MAX_RATE_HZ:
        raise UsageError(
            f"--rate: the boards take {MIN_RATE_HZ:g}..{MAX_RATE_HZ:g} Hz, got {args.rate:g} "
            "(without --serial the walk can be sampled at 1..1000 Hz)"
        )


def mirror(
    robot: Robot, recording: Recording, args: argparse.Namespace, *, recorder: Recorder | None = None
) -> int:
    """Connect every board, arm them together (`--arm`), play the recording, stop them all."""
    check_rate(args)
    protocol = robot.spec.boards.protocol
    if protocol == "native":
        ports = list(args.serial or robot.spec.ports())
        legs = list(robot.legs)
        if len(ports) != len(legs):
            raise UsageError(f"--serial: give one port per leg ({len(legs)}), got {len(ports)}")
        for k, port in enumerate(ports):
            if not port:
                raise UsageError(f"leg {k + 1} ({robot.names[k]}) has no port: give --serial or set its port")
        where = f"{len(ports)} boards"
    else:
        # One Maestro or SSC-32 for every leg: six bridges share its port, each leg at its offset.
        ports = list(args.serial or [robot.spec.boards.port])
        if len(ports) != 1 or not ports[0]:
            raise UsageError(
                f"--serial: a {protocol} board carries all six legs: give its one port, got {len(ports)}"
            )
        legs = [offset_leg(leg, m.channel_offset) for leg, m in zip(robot.legs, robot.spec.leg, strict=True)]
        where = "1 board"
    observers = [None if recorder is None else recorder.board(name) for name in robot.names]
    group = BoardGroup(legs, names=robot.names, rate_hz=args.rate, observers=observers)
    try:
        try:
            if protocol == "native":
                group.connect(ports, protocol=protocol)
            else:
                group.connect_shared(ports[0], protocol=protocol, multiple_targets=_multiple_targets(legs))
        except HardwareError as exc:
            raise UsageError(str(exc)) from None
        if not args.arm:
            print(f"{where} connected; not armed, nothing moved (add --arm to move them)")
            return 0
        try:
            group.arm(recording.inputs[0])
            log_walk(recorder, recording)
            ticks = group.play(recording.inputs, rate_hz=args.rate)
        except HardwareError as exc:
            # Every board E-STOPped; one whose port vanished gets a while to come back and take it.
            group.estop()
            left = group.unconfirmed(confirm_s=0.5, return_s=RETURN_S)
            if protocol == "native":
                names, k = list(group.names), [group.names.index(n) for n in left]
            else:  # one board carries every leg
                names, k = [f"the {protocol}"], [0] if left else []
            raise UsageError(f"{exc}; {stop_line(names, k, return_s=RETURN_S)}") from None
        except KeyboardInterrupt:
            group.estop(confirm_s=0.5)
            print("\nE-STOP: every board's outputs off", file=sys.stderr, flush=True)
            raise
        checked = checked_line(group.status().boards)
        group.disarm()
        print(f"played {len(recording.inputs)} frames in {ticks} ticks on {where}: {checked}; then disarmed")
        return 0
    finally:
        group.close()


def _multiple_targets(legs: list[Leg]) -> bool:
    """Every leg names a Mini Maestro: the shared board takes Set Multiple Targets."""
    return all(leg.spec.hardware.maestro_model in maestro.MULTIPLE_TARGETS_MODELS for leg in legs)
