"""What `antleg serve` and `antleg hexapod` share as servers: the address options and their errors.

Both apps open their server through `app.viewer.listen.Listener`, so both refuse a taken port,
check the Origin of every websocket and want a token (on loopback too, unless `--no-token`); this
module gives them the same options, the same warnings and the same one-line errors. It imports no
viser, so `antleg hexapod check` stays light.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from collections.abc import Iterator

from app.commands.errors import UsageError
from app.viewer.tokens import NO_TOKEN, NoToken, is_loopback

__all__ = [
    "add_server_arguments",
    "add_token_arguments",
    "port_number",
    "serving_errors",
    "warn_beyond_loopback",
    "warn_no_token",
]


def port_number(text: str) -> int:
    """`--port`'s type: a TCP port, 0..65535 (0: any free one).

    >>> port_number("8080")
    8080
    """
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a port number 0..65535, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"must be 0..65535, got {port}")
    return port


def add_server_arguments(parser: argparse.ArgumentParser) -> None:
    """`--host`, `--port`, `--any-port`, `--allow-origin`, `--token`."""
    parser.add_argument("--host", default="127.0.0.1", help="interface to bind (default: loopback only)")
    parser.add_argument(
        "--port",
        type=port_number,
        default=8080,
        help="port (default 8080; taken means exit 2; 0 picks a free one)",
    )
    parser.add_argument("--any-port", action="store_true", help="if --port is taken, serve on a free one")
    parser.add_argument(
        "--allow-origin",
        metavar="ORIGIN",
        action="append",
        default=[],
        help="also accept the websocket from pages of ORIGIN (http[s]://host[:port]); repeatable",
    )
    add_token_arguments(parser)


def add_token_arguments(parser: argparse.ArgumentParser, *, default: object = None) -> None:
    """`--token` and `--no-token` (also on the commands whose only server is `--foxglove`'s; on a
    sub-command `default=argparse.SUPPRESS` keeps what was given before it)."""
    parser.add_argument(
        "--token",
        default=os.environ.get("ANTLEG_TOKEN") if default is None else default,
        help="the URL token (?token=...) every request must carry (or $ANTLEG_TOKEN, which other "
        "users cannot see in the process list); a new one by default",
    )
    parser.add_argument(
        "--no-token",
        action="store_const",
        const=NO_TOKEN,
        dest="token",
        default=argparse.SUPPRESS,
        help="no token on loopback (then any program on this machine can drive a connected board "
        "or watch the run)",
    )


def warn_no_token(prog: str, token: str | NoToken | None, what: str) -> None:
    """With `--no-token`: one warning line that any local program can drive `what`."""
    if token is NO_TOKEN:
        print(
            f"{prog}: warning: --no-token: any program on this machine can open the app and drive {what}",
            file=sys.stderr,
        )


def warn_beyond_loopback(prog: str, host: str, what: str) -> None:
    """One warning line on stderr when `host` reaches other machines (`what` is what they reach)."""
    if not is_loopback(host):
        print(
            f"{prog}: warning: binding {host} lets other machines reach {what}; "
            "they need the token in the URL below",
            file=sys.stderr,
        )


@contextlib.contextmanager
def serving_errors(args: argparse.Namespace) -> Iterator[None]:
    """A bad port, origin or token, a taken port or a host not of this machine: one line each."""
    try:
        yield
    except ValueError as exc:  # AccessError: a bad --allow-origin or --token
        raise UsageError(str(exc)) from None
    except OSError as exc:  # PortBusyError says which port; else e.g. a host that is not this machine's
        if exc.strerror is None and str(exc):
            raise UsageError(str(exc)) from None
        raise UsageError(f"cannot serve on {args.host}:{args.port}: {exc.strerror or exc}") from None
