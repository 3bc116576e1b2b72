"""The `antleg` command line: `antleg [serve]`, `fk`, `ik`, `workspace`, `urdf`, `play`,
`simboard`, `ports`, `bench`.

Bad input never shows a traceback: it ends with one line `antleg <command>: error: ...` on
stderr and exit status 2. argparse rather than tyro, because argparse gives exact control of
that one-line error and lets negative numbers stand as positional arguments (`antleg ik 10 0 -40`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from app import __version__
from app.commands import COMMANDS


class UsageError(Exception):
    """Bad input from the user: the message is printed as one line and the exit status is 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        # argparse prints the usage block too; one line names the problem and the way to help.
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The whole parser, one subparser per module of `app.commands`."""
    parser = _Parser(prog="antleg", description="Visualize, solve and drive the antleg parallel leg.")
    parser.add_argument("--version", action="version", version=f"antleg {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        module = importlib.import_module(f"app.commands.{name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        p.add_argument("--leg", metavar="FILE", default=None, help="leg file (default: the built-in leg)")
        module.add_arguments(p)
        p.set_defaults(_run=module.run, _prog=p.prog)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the `antleg` console script."""
    from app.legfile import LegFileError

    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    # `antleg` alone, or `antleg --port 9000`, means `antleg serve ...`.
    if not args_list or (args_list[0].startswith("-") and args_list[0] not in ("-h", "--help", "--version")):
        args_list.insert(0, "serve")
    args = parser.parse_args(args_list)
    try:
        return int(args._run(args) or 0)
    except (UsageError, LegFileError) as exc:
        print(f"{args._prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # `antleg ... | head`: the reader left; say nothing more (and not at interpreter exit).
        sys.stdout = None  # type: ignore[assignment]
        return 0


if __name__ == "__main__":
    sys.exit(main())
