"""The paper's experiments as demos, and motions people teach: all sampled into a `Trajectory`.

A demo maps time t (s) to the four input angles (rad). Two kinds of motion produce them:

- **input motions** give the inputs directly (`PhasePattern`: the paper's four sinusoid phase
  patterns); the foot and θ3 follow by forward kinematics;
- **foot motions** give a foot point and θ3 (`Circle`, `Line`, `Replay` of taught poses); the
  inputs follow by inverse kinematics, tracking one branch (`Leg.ik_one(..., near=previous)`).

`sample` turns either into a `Trajectory` (a frozen value the player, the viewer and the CSV
format share) and flags the first sample that leaves the workspace, with the IK's reason.
`DEMOS` is the registry of one-click demos with their labels and default parameters; every
default demo is entirely reachable for the default leg.

The package holds `trajectory` (`Trajectory`, `Problem`, `from_inputs`), `motions`
(`PhasePattern`, `Circle`, `Line` and their protocols), `sampling` (`sample`, `sample_times`),
`replay` (`Pose`, `Replay`), `registry` (`DEMOS`, `DemoSpec`, `Param`) and `csvfile` (the CSV
format); everything public is re-exported here.

Example:
    >>> from app.kinematics import Leg
    >>> leg = Leg()
    >>> traj = DEMOS["circle-xz"].trajectory(leg)
    >>> len(traj), traj.first_problem is None, round(traj.duration_s, 3)
    (201, True, 4.0)
    >>> text = to_csv(traj, leg)
    >>> text.splitlines()[0] == CSV_HEADER
    True
    >>> to_csv(parse_csv(text, leg), leg) == text
    True
"""

from __future__ import annotations

from app.demos.csvfile import CSV_COLUMNS, CSV_HEADER, CsvError, parse_csv, read_csv, to_csv, write_csv
from app.demos.motions import Circle, FootMotion, InputMotion, Line, PhasePattern
from app.demos.registry import DEMOS, DemoSpec, Param, default_centre
from app.demos.replay import Interpolation as Interpolation
from app.demos.replay import Pose, Replay
from app.demos.sampling import DEFAULT_RATE_HZ as DEFAULT_RATE_HZ
from app.demos.sampling import sample, sample_times
from app.demos.trajectory import Array as Array
from app.demos.trajectory import Problem, Trajectory, from_inputs

__all__ = [
    "CSV_COLUMNS",
    "CSV_HEADER",
    "DEMOS",
    "Circle",
    "CsvError",
    "DemoSpec",
    "FootMotion",
    "InputMotion",
    "Line",
    "Param",
    "PhasePattern",
    "Pose",
    "Problem",
    "Replay",
    "Trajectory",
    "default_centre",
    "from_inputs",
    "parse_csv",
    "read_csv",
    "sample",
    "sample_times",
    "to_csv",
    "write_csv",
]
