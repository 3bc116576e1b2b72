"""`--log FILE.mcap` for the commands that run something: open the log, end it, report it.

`logged_run(recorder)` wraps a run: however the run ends (done, stopped with one line, Ctrl-C,
a crash) the log is closed with how it ended. A log that could not be written whole (a full
disk) is reported in one line and, if the run itself went well, ends the command with exit 2:
the run happened, its record did not.

The log is one of the command's outputs (`app.commands._files`): checked with the others before
the run and created new at its name (so that a run killed outright leaves it readable up to its
last complete chunk). `--log -` writes the log to standard output (a pipe, not a terminal).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import sys
from collections.abc import Iterator
from typing import BinaryIO, TextIO

import numpy as np

from app.commands._files import Output, Outputs, plan_outputs
from app.commands._foxglove import open_live
from app.commands._settings import output_file
from app.commands.errors import UsageError
from app.flightlog.description import hexapod_urdf, with_mesh_uris
from app.flightlog.live import LiveServer
from app.flightlog.recorder import LogReport, Recorder
from app.flightlog.robot import LogError, RobotInfo
from app.hexapod.play import Recording
from app.hexapod.robot import Robot
from app.kinematics import Leg
from app.model import resolve_urdf
from app.textfile import shown

__all__ = [
    "RunEnd",
    "add_log_argument",
    "hexapod_info",
    "leg_info",
    "log_output",
    "log_walk",
    "logged_run",
    "open_log",
]


def add_log_argument(parser: argparse.ArgumentParser, *, default: object = None) -> None:
    """`--log FILE.mcap` (on a sub-command, `default=argparse.SUPPRESS`, so that the option given
    before the sub-command is not overwritten by the sub-command's own default)."""
    parser.add_argument(
        "--log",
        type=output_file,
        metavar="FILE.mcap",
        default=default,
        help="write a flight log of the run (MCAP, ROS 2 messages: Foxglove, PlotJuggler; antleg log FILE)",
    )


def log_output(args: argparse.Namespace) -> Output:
    """`--log` as one of the command's outputs (`app.commands._files.plan_outputs`)."""
    return Output("--log", getattr(args, "log", None) or None, binary=True, what="an MCAP log")


class _StdoutLog(Recorder):
    """A recorder writing standard output (`--log -`): its report names it and counts its bytes."""

    def __init__(self, stream: BinaryIO, robot: RobotInfo, **kwargs: object) -> None:
        self._counted = stream
        try:
            super().__init__(stream, robot, **kwargs)  # type: ignore[arg-type]
        except LogError as exc:
            raise UsageError(str(exc).replace("<stream>", "-", 1)) from None

    def close(self, *, how: str) -> LogReport:
        """Close the log (see `Recorder.close`)."""
        report = super().close(how=how)
        return dataclasses.replace(report, path="standard output", bytes=self._counted.tell())


def open_log(
    args: argparse.Namespace,
    robot: RobotInfo,
    *,
    outputs: Outputs | None = None,
    ticks_from_commands: bool = False,
) -> Recorder | None:
    """The recorder `--log` and `--foxglove` ask for (None without either; with `--foxglove` alone, a
    recorder with no file); UsageError in one line if the log cannot be written or the stream served.

    `outputs`: the command's checked outputs, `--log` among them (None: the log is the only one).
    """
    has_log = bool(getattr(args, "log", None))
    if has_log and outputs is None:  # the file is checked before a stream is opened
        outputs = plan_outputs([log_output(args)], force=bool(getattr(args, "force", False)))
    live = open_live(args, robot)
    if not has_log and live is None:
        return None
    command = getattr(args, "_prog", "antleg").removeprefix("antleg ")
    sinks = () if live is None else (live,)
    kwargs = {"command": command, "ticks_from_commands": ticks_from_commands, "sinks": sinks}
    try:
        if not has_log:
            return Recorder(None, robot, **kwargs)
        assert outputs is not None
        if outputs.to_stdout("--log"):
            return _StdoutLog(outputs.stdout_stream(), robot, **kwargs)
        path = outputs.create("--log")
        try:
            recorder = Recorder(path, robot, **kwargs)
        except LogError as exc:
            with contextlib.suppress(OSError):
                os.unlink(path)  # created above, empty: nothing of the user's
            raise UsageError(str(exc).replace(shown(path), shown(args.log), 1)) from None
    except BaseException:
        if live is not None:
            live.close()
        raise
    recorder.path = args.log  # the name as given, in its report
    return recorder


def _description(leg: Leg) -> tuple[str, dict[str, str]]:
    """The URDF the viewer shows for `leg`, its meshes as file:// URIs, and its joint names."""
    files = resolve_urdf(leg.spec)
    return with_mesh_uris(files.urdf.read_text(), base=files.urdf.parent), dict(files.joints)


def leg_info(leg: Leg, *, rate_hz: float) -> RobotInfo:
    """What a single leg's log says it drives, with the URDF a viewer draws."""
    urdf, joints = _description(leg)
    return RobotInfo.one_leg(leg, rate_hz=rate_hz, urdf=urdf, joint_map=joints)


def hexapod_info(robot: Robot, *, rate_hz: float) -> RobotInfo:
    """What a hexapod's log says it drives, with one URDF of the body and its six legs."""
    described = [_description(leg) for leg in robot.legs]
    yaws = [float(np.radians(m.yaw_deg)) for m in robot.spec.leg]
    urdf = hexapod_urdf(
        [text for text, _ in described],
        positions_m=robot.mount_position.tolist(),
        yaws_rad=yaws,
        name=robot.name,
    )
    joints = described[0][1]
    return RobotInfo(
        "hexapod", robot.name, tuple(robot.legs), tuple(robot.names), float(rate_hz), urdf, joints
    )


def log_walk(recorder: Recorder | None, recording: Recording) -> None:
    """Log a sampled walk's ticks, each stamped when it is due from now (its time in the walk)."""
    if recorder is None:
        return
    start = recorder.now_ns()
    for i, t in enumerate(recording.t):
        recorder.tick(
            t_s=float(t),
            inputs_rad=recording.inputs[i],
            foot_m=recording.feet[i],
            pose=recording.pose[i],
            at_ns=start + round(float(t - recording.t[0]) * 1e9),
        )


class RunEnd:
    """How the run ended, as the run says it (`how`), for the log's last event."""

    def __init__(self) -> None:
        self.how = "ended"


@contextlib.contextmanager
def logged_run(recorder: Recorder | None) -> Iterator[RunEnd]:
    """Close `recorder` with how the run ended; see the module docstring."""
    end = RunEnd()
    if recorder is None:
        yield end
        return
    try:
        yield end
    except KeyboardInterrupt:
        _report(recorder, recorder.close(how="interrupted (Ctrl-C)"), file=sys.stderr)
        raise
    except UsageError as exc:
        _report(recorder, recorder.close(how=f"stopped: {exc}"), file=sys.stderr)
        raise
    except BaseException as exc:
        _report(recorder, recorder.close(how=f"crashed: {type(exc).__name__}: {exc}"), file=sys.stderr)
        raise
    report = recorder.close(how=end.how)
    if report.error is not None:
        _end_live(recorder, wait=False, file=sys.stderr)
        raise UsageError(report.line)
    _report(recorder, report, file=sys.stdout, wait=True)


def _report(recorder: Recorder, report: LogReport, *, file: TextIO, wait: bool = False) -> None:
    if recorder.has_file:
        print(report.line, file=file, flush=True)
    _end_live(recorder, wait=wait, file=file)


def _end_live(recorder: Recorder, *, wait: bool, file: TextIO) -> None:
    """The live stream, after the recorder: what is still due is sent (a run that went well), then
    it stops and says what it sent."""
    for sink in recorder.sinks:
        if isinstance(sink, LiveServer):
            print((sink.end() if wait else sink.close()).line, file=file, flush=True)
