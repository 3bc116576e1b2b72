"""One module per `antleg` subcommand.

Each module defines `USES_LEG` (whether it takes `--leg`), `add_arguments(parser)` and
`run(args) -> int`, and imports what it needs at its top; `app.cli` imports only the module of
the command being run (so `antleg --help` and `antleg fk` do not pay for viser or trimesh).
"""

from __future__ import annotations

COMMANDS: dict[str, str] = {
    "serve": "start the browser app (the default command)",
    "fk": "forward kinematics: input angles (deg) -> foot (mm), theta3, pulses",
    "ik": "inverse kinematics: foot (mm) and theta3 (deg) -> input angles, pulses",
    "workspace": "workspace volume with theta3 fixed and free (mm^3), beside the paper's; PLY export",
    "urdf": "write the leg's URDF and meshes (urdf/antleg.urdf, assets/*.stl) under a folder",
    "play": "play a demo or a recorded CSV (optionally mirrored to the hardware)",
    "recording": "serve a .viser recording (antleg play --record) in viser's static client",
    "simboard": "run a simulated servo board on a pty (prints the path to connect to)",
    "ports": "list serial ports (ptys are not listed: a path or pyserial URL can always be typed)",
    "bench": "benchmarks (one core): IK, drag, the page's feel, workspace, serial bridge, body, emulator, "
    "hexapod, its page, physics, studies, flight log",
    "hexapod": "the six-legged robot: its viewer, gait checks, playback and description",
    "study": "many points of the workspace, foot force, gait check and physics, on a Dask cluster (Parquet)",
    "log": "summarise a flight log (--log FILE.mcap), as text, JSON or one topic as CSV",
}
"""Subcommand names and their one-line help, in the order `antleg --help` lists them; each is
`app.commands.<name>`."""
