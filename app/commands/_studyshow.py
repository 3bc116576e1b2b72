"""`antleg study show RESULTS [--study FILE.toml]`: a study's results in the browser.

    antleg study show RESULTS [--study FILE.toml] [--host H] [--port P] [--any-port]
                              [--allow-origin O] [--token T | --no-token]

`antleg study` takes a study file as its positional argument; `show` in that place makes it
this action, with RESULTS (a results folder) after it. The server is the other apps': loopback
by default, a token in the URL, a taken port refused.
"""

from __future__ import annotations

import argparse

from app.commands._serving import add_server_arguments, serving_errors, warn_beyond_loopback, warn_no_token
from app.commands.errors import UsageError
from app.textfile import shown
from app.viewer.study import StudyData, StudyViewError, start

__all__ = ["ACTION", "add_arguments", "run_if_show"]

ACTION = "show"
_RUN_ONLY = ("out", "scheduler", "workers", "json")
"""`antleg study FILE.toml`'s own options: they mean nothing to `show`."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """RESULTS (after `show`), `--study` and the server's options, in their own group."""
    group = parser.add_argument_group(
        f"antleg study {ACTION} RESULTS", "show a results folder in the browser"
    )
    group.add_argument(
        "results", metavar="RESULTS", nargs="?", default=None, help="(show) the results folder"
    )
    group.add_argument(
        "--study",
        metavar="FILE.toml",
        default=None,
        help="(show) the study file of RESULTS (default: NAME.toml beside a folder NAME-results)",
    )
    add_server_arguments(group)  # type: ignore[arg-type]  # an argument group takes the same calls


def run_if_show(args: argparse.Namespace) -> int | None:
    """Serve the view when the action is `show` (None otherwise: the study runs as usual)."""
    if args.file != ACTION:
        if args.results is not None:
            raise UsageError(f"unrecognized arguments: {args.results}")
        if args.study is not None:
            raise UsageError("--study belongs to `antleg study show RESULTS`")
        return None
    if args.results is None:
        raise UsageError("show needs the results folder: antleg study show RESULTS")
    parser = getattr(args, "_parser", None)
    for name in _RUN_ONLY:
        if parser is not None and getattr(args, name, None) != parser.get_default(name):
            raise UsageError(f"--{name.replace('_', '-')} belongs to a study's run, not to show")
    return _serve(args)


def _serve(args: argparse.Namespace) -> int:
    try:
        data = StudyData.load(args.results, study=args.study)
    except StudyViewError as exc:
        raise UsageError(str(exc)) from None
    with serving_errors(args):
        view = start(
            data,
            host=args.host,
            port=args.port,
            any_port=args.any_port,
            allow_origins=tuple(args.allow_origin),
            token=args.token,
        )
    warn_beyond_loopback("antleg study show", args.host, "these results")
    warn_no_token("antleg study show", args.token, "this page")
    print(
        f"antleg study show: {len(data.rows)} points of {shown(data.folder)} at {view.server.url()}  "
        "(Ctrl-C to stop)",
        flush=True,
    )
    try:
        view.server.sleep_forever()
    finally:
        view.close()
    return 0
