"""`antleg urdf`: write the leg's URDF and meshes from a leg file.

`antleg urdf --out .` in a checkout regenerates the committed `urdf/antleg.urdf` and `assets/`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from app.commands.errors import UsageError
from app.kinematics import Leg
from app.legfile import load_leg
from app.model import write_model
from app.textfile import shown

USES_LEG = True


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """`--out DIR`: the folder that gets `urdf/` and `assets/`."""
    parser.add_argument(
        "--out",
        metavar="DIR",
        required=True,
        type=Path,
        help="folder to write urdf/antleg.urdf and assets/*.stl into (created if missing)",
    )


def run(args: argparse.Namespace) -> int:
    """Generate the model of `--leg` (default: the built-in leg) into `--out`."""
    out: Path = args.out
    if str(out) == "-":  # `-` is standard output everywhere, never a file or folder named `-`
        raise UsageError("--out -: a model is a folder of files, not one stream; name a folder")
    try:
        if out.exists() and not out.is_dir():
            raise UsageError(f"--out {shown(out)}: exists and is not a folder")
    except (OSError, ValueError) as exc:  # ENAMETOOLONG, EACCES, an embedded NUL …
        raise UsageError(f"--out {shown(out)}: {getattr(exc, 'strerror', None) or exc}") from None
    leg = Leg(load_leg(args.leg))
    try:
        files = write_model(leg, out)
    except OSError as exc:
        where = shown(exc.filename or out)
        raise UsageError(f"--out {shown(out)}: cannot write {where}: {exc.strerror or exc}") from None
    except ValueError as exc:  # an embedded NUL byte
        raise UsageError(f"--out {shown(out)}: {exc}") from None
    print(
        f"{files.urdf} and {len(files.meshes)} meshes in {files.meshes[0].parent} "
        f"({files.total_bytes / 1024:.0f} KiB) from {leg.spec.name!r}"
    )
    return 0
