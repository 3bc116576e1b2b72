"""`--foxglove [HOST:]PORT`: the run's live stream for Foxglove (`app.flightlog.live`).

The stream carries the flight log's messages (the recorder encodes each once, for the file and
for the stream), so `--foxglove` without `--log` still runs the recorder, with no file. It is
served by the app's own rules: loopback unless HOST says otherwise, a token on every connection
(`?token=` in the URL printed at start; `--no-token` on loopback only, `--token`/`$ANTLEG_TOKEN`
to choose it: the same token as the app's server on `serve` and `hexapod`), a warning line
beyond loopback, a taken port or a bad address in one line with exit status 2.
"""

from __future__ import annotations

import argparse
import sys

from app.commands._serving import add_token_arguments, warn_beyond_loopback
from app.commands.errors import UsageError
from app.flightlog.live import LiveError, LiveServer, live_description
from app.flightlog.robot import RobotInfo
from app.viewer.tokens import NO_TOKEN, AccessError, query_token, required_token, same_token

__all__ = ["add_foxglove_argument", "foxglove_address", "open_live", "records_run"]

DEFAULT_HOST = "127.0.0.1"


def foxglove_address(text: str) -> tuple[str, int]:
    """`--foxglove`'s type: `PORT`, `HOST:PORT` or `[IPv6]:PORT` (port 1..65535, 0: any free one).

    Example:
        >>> foxglove_address("8765"), foxglove_address("0.0.0.0:9000"), foxglove_address("[::1]:8765")
        (('127.0.0.1', 8765), ('0.0.0.0', 9000), ('::1', 8765))
    """
    host, sep, port_text = text.strip().rpartition(":")
    if not sep:
        host = DEFAULT_HOST
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if sep and (not host or "[" in host or "]" in host or (":" in host and not text.startswith("["))):
        raise argparse.ArgumentTypeError(f"want [HOST:]PORT (an IPv6 host in brackets), got {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"want [HOST:]PORT with a port number, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"the port must be 0..65535, got {port}")
    return host, port


def add_foxglove_argument(
    parser: argparse.ArgumentParser, *, default: object = None, token_options: bool = False
) -> None:
    """`--foxglove [HOST:]PORT`, and with `token_options` `--token`/`--no-token` (a command with no
    server of its own); `default=argparse.SUPPRESS` on a sub-command, as for `--log`."""
    parser.add_argument(
        "--foxglove",
        type=foxglove_address,
        metavar="[HOST:]PORT",
        default=default,
        help="stream the run live to Foxglove (WebSocket; loopback unless HOST is given; the URL "
        "with its token is printed at start)",
    )
    if token_options:
        add_token_arguments(parser, default=default)


def records_run(args: argparse.Namespace) -> bool:
    """The run is recorded: to a file (`--log`), to the live stream (`--foxglove`), or both."""
    return bool(getattr(args, "log", None) or getattr(args, "foxglove", None))


def open_live(args: argparse.Namespace, robot: RobotInfo) -> LiveServer | None:
    """The live stream `--foxglove` asks for, serving (None without it); UsageError in one line.

    Without `--token` a new token is made and kept in `args.token`, so the app's own server (on
    `serve` and `hexapod`) asks for the same one."""
    address = getattr(args, "foxglove", None)
    if address is None:
        return None
    host, port = address
    prog = getattr(args, "_prog", "antleg")
    try:
        token = required_token(host, getattr(args, "token", None))
    except AccessError as exc:
        raise UsageError(f"--foxglove: {exc}") from None
    if getattr(args, "token", None) is not NO_TOKEN:
        args.token = token

    def admit(path: str) -> str | None:
        if token is None or same_token(query_token(path), token):
            return None
        return "a wrong token" if query_token(path) is not None else "no token in the URL (?token=...)"

    description, assets = live_description(robot.urdf) if robot.urdf is not None else (None, None)
    try:
        live = LiveServer(
            host=host,
            port=port,
            admit=admit,
            name=f"antleg {robot.name}",
            description=description,
            assets=assets,
        )
    except LiveError as exc:
        raise UsageError(str(exc)) from None
    warn_beyond_loopback(prog, host, "the live stream of this run")
    query = f"/?token={token}" if token else ""
    print(f"foxglove: {live.address}{query}  (Foxglove: Open connection, Foxglove WebSocket)", flush=True)
    if token is None:
        print(f"{prog}: warning: --no-token: any program on this machine can watch the run", file=sys.stderr)
    return live
