"""The study file: what a study starts from, what it varies, how it picks points, what it measures.

```toml
name = "stroke and size"
leg = "my_leg.toml"            # optional, relative to this file (default: the robot's, or the built-in)
robot = "my_robot.toml"        # optional (default: the built-in hexapod)
measure = ["workspace", "force", "check", "sim"]

[sample]
method = "grid"                # grid | sobol | lhs
# n = 64                       # sobol and lhs: how many points (sobol: a power of two)
# seed = 0                     # the sample's own seed

[vary]                         # each key: a list of values, or a range
"limits.stroke_deg" = [30, 34, 40]
"body.mass_g" = { low = 5, high = 30, steps = 6 }     # steps: the grid's; sobol/lhs draw within
scale = [0.5, 1.0]
seed = [0, 1, 2]

[fixed]                        # keys held at one value at every point
gait = "tripod"

[scaling]                      # needed when `scale` is a key: how mass and torque follow size
mass_exponent = 3
torque_exponent = 3

[settings]                     # how each measurement runs
cycles = 2.0                   # sim: gait cycles per walk
dt_s = 0.0005                  # sim: physics step
workspace_step_mm = 1.0        # workspace: grid spacing
check_rate_hz = 100.0          # check: ticks per second
# sweep_steps = 6              # payload: bisection steps of the body-mass sweep
```

`parse_study` checks the file's own shape (types, unknown keys, empty ranges, a range outside
its key's own range) with one-line errors naming the file and the key; `app.study.plan` then
builds and checks every point before the first one runs.

Example:
    >>> spec = parse_study('measure = ["force"]\\n[vary]\\n"geometry.femur_mm" = [20, 25]')
    >>> spec.measure, spec.vary["geometry.femur_mm"]
    (('force',), [20, 25])
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import msgspec

from app.legfile import MAX_BYTES, check_name
from app.study.keys import CHOICE_KEYS, NUMBER_KEYS, Scaling, key_range
from app.textfile import TextFileError, read_text, shown
from app.tomlfile import decode_toml

__all__ = [
    "MEASURES",
    "METHODS",
    "METRIC_COLUMNS",
    "Optimise",
    "Range",
    "Sample",
    "Scaling",
    "Settings",
    "StudyFile",
    "StudyFileError",
    "load_study",
    "parse_study",
]

MEASURES = ("workspace", "force", "check", "sim", "payload")
"""What a point can measure: the workspace volumes, the foot force at neutral, `hexapod check`,
`hexapod sim`, and the walking payload of `hexapod sim --sweep body-mass`."""
METHODS = ("grid", "sobol", "lhs")
"""How points are chosen."""
METRIC_COLUMNS: dict[str, tuple[str, ...]] = {
    "workspace": ("workspace.v_fixed_mm3", "workspace.v_free_mm3", "workspace.ratio"),
    "force": ("force.neutral_n",),
    "check": (
        "check.ok",
        "check.carries",
        "check.speed_mm_s",
        "check.yaw_rate_deg_s",
        "check.min_margin_mm",
        "check.worst_stroke_margin_deg",
        "check.worst_torque_ratio",
        "check.body_mass_limit_g",
        "check.max_leg_load_n",
    ),
    "sim": (
        "sim.travel_ratio",
        "sim.travel_mm",
        "sim.lateral_mm",
        "sim.yaw_ratio",
        "sim.speed_mm_s",
        "sim.walks",
        "sim.fell",
        "sim.saturated_fraction",
        "sim.body_height_min_mm",
        "sim.min_static_margin_mm",
        "sim.min_dynamic_margin_mm",
        "sim.stance_slip_mm",
        "sim.loop_gap_mm",
    ),
    "payload": ("payload.walks_at_g", "payload.fails_at_g", "payload.runs"),
}
"""The columns each measurement fills (`app.study.measure` gives their types)."""
MAX_SAMPLE = 1 << 20
"""The most points one sample may ask for (the command's own cap is far lower)."""


class StudyFileError(ValueError):
    """A study file that cannot be used; one line naming the file, the key and the problem."""


Value = float | int | str


class Range(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A key's range: `low` to `high` inclusive; a grid takes `steps` values (log: evenly in log)."""

    low: float
    high: float
    steps: int | None = None
    log: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high)):
            raise ValueError(f"`low` and `high` must be finite numbers, got {self.low} and {self.high}")
        if self.low > self.high:
            raise ValueError(f"the range is empty: low {self.low:g} > high {self.high:g}")
        if self.steps is not None and not 1 <= self.steps <= 10_000:
            raise ValueError(f"`steps` must be within 1..10000, got {self.steps}")
        if self.log and not self.low > 0:
            raise ValueError(f"a log range needs low > 0, got {self.low:g}")


class Sample(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """How points are chosen."""

    method: str = "grid"
    n: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"`method` must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.method == "grid":
            if self.n is not None:
                raise ValueError("`n` belongs to sobol and lhs; a grid has the product of its keys' values")
        else:
            if self.n is None or not 1 <= self.n <= MAX_SAMPLE:
                raise ValueError(f"{self.method} needs `n` within 1..{MAX_SAMPLE}, got {self.n}")
            if self.method == "sobol" and self.n & (self.n - 1):
                raise ValueError(f"sobol needs `n` a power of two (its balance), got {self.n}")
        if not 0 <= self.seed < 2**63:
            raise ValueError(f"`seed` must be within 0..2**63-1, got {self.seed}")


class Settings(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """How each measurement runs (the same options the serial commands take)."""

    cycles: float = 2.0
    """`hexapod sim --cycles`."""
    dt_s: float = 0.0005
    """`hexapod sim --dt`."""
    workspace_step_mm: float = 1.0
    """`workspace --step`."""
    reading: str = "theta3"
    """`workspace --reading` (theta3 or channel3)."""
    check_rate_hz: float = 100.0
    """`hexapod check --rate`."""
    sweep_steps: int | None = None
    """payload: bisection steps of the body-mass sweep (None: `hexapod sim --sweep`'s own, 6)."""

    def __post_init__(self) -> None:
        checks = (
            ("cycles", self.cycles, 1e-3, 50.0),
            ("dt_s", self.dt_s, 1e-5, 0.002),
            ("workspace_step_mm", self.workspace_step_mm, 0.05, 20.0),
            ("check_rate_hz", self.check_rate_hz, 1.0, 1000.0),
        )
        for key, value, lo, hi in checks:
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"`{key}` must be a finite number within {lo:g}..{hi:g}, got {value}")
        if self.sweep_steps is not None and not 1 <= self.sweep_steps <= 20:
            raise ValueError(f"`sweep_steps` must be within 1..20, got {self.sweep_steps}")
        if self.reading not in ("theta3", "channel3"):
            raise ValueError(f"`reading` must be theta3 or channel3, got {self.reading!r}")


CONSTRAINT = re.compile(r"^\s*([\w.]+)\s*(>=|<=)\s*([-+0-9.eE]+)\s*$")
"""`metric >= number` or `metric <= number`."""


class Optimise(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """An optimisation instead of a sample: Optuna's ask/tell, candidates in parallel batches.

    Each candidate runs on every one of `seeds`; its objective is the mean over them, and every
    constraint must hold on every seed. The best feasible candidate is run again at dt/2 on
    `recheck_seeds` seeds before it is reported.
    """

    maximise: str | None = None
    minimise: str | None = None
    subject_to: tuple[str, ...] = ()
    trials: int = 32
    batch: int = 4
    seeds: tuple[int, ...] = (0,)
    seed: int = 0
    recheck_seeds: int = 5

    def __post_init__(self) -> None:
        if (self.maximise is None) == (self.minimise is None):
            raise ValueError("give one of `maximise` and `minimise` (a measurement's column)")
        if not 1 <= self.trials <= 100_000:
            raise ValueError(f"`trials` must be within 1..100000, got {self.trials}")
        if not 1 <= self.batch <= 1024:
            raise ValueError(f"`batch` must be within 1..1024, got {self.batch}")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds) or len(self.seeds) > 64:
            raise ValueError("`seeds` must list 1..64 different seeds")
        for value in (*self.seeds, self.seed):
            if not 0 <= value < 2**63:
                raise ValueError(f"a seed must be within 0..2**63-1, got {value}")
        if not 1 <= self.recheck_seeds <= 64:
            raise ValueError(f"`recheck_seeds` must be within 1..64, got {self.recheck_seeds}")
        for text in self.subject_to:
            if CONSTRAINT.match(text) is None:
                raise ValueError(f"`subject_to` takes 'metric >= number' or 'metric <= number', got {text!r}")
            float(CONSTRAINT.match(text).group(3))  # type: ignore[union-attr]

    @property
    def metric(self) -> str:
        """The column optimised."""
        return self.maximise if self.maximise is not None else str(self.minimise)

    def constraints(self) -> list[tuple[str, str, float]]:
        """(metric, '>=' or '<=', bound) of each constraint."""
        out = []
        for text in self.subject_to:
            m = CONSTRAINT.match(text)
            assert m is not None  # checked on load
            out.append((m.group(1), m.group(2), float(m.group(3))))
        return out


class StudyFile(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """A whole study file. `source` is where it came from."""

    name: str = "study"
    leg: str | None = None
    robot: str | None = None
    measure: tuple[str, ...] = ("workspace", "force", "check", "sim")
    sample: Sample = msgspec.field(default_factory=Sample)
    vary: dict[str, list[Value] | Range] = msgspec.field(default_factory=dict)
    fixed: dict[str, Value] = msgspec.field(default_factory=dict)
    scaling: Scaling | None = None
    settings: Settings = msgspec.field(default_factory=Settings)
    optimise: Optimise | None = None
    source: str = ""

    def __post_init__(self) -> None:
        check_name(self.name, "`name`")
        for path in (self.leg, self.robot):
            if path is not None and not (0 < len(path) <= 4096 and "\0" not in path):
                raise ValueError("`leg` and `robot` must be file paths (1..4096 characters, no NUL)")
        if not self.measure or len(set(self.measure)) != len(self.measure):
            raise ValueError(f"`measure` must name one or more of {', '.join(MEASURES)}, each once")
        for m in self.measure:
            if m not in MEASURES:
                raise ValueError(f"`measure` must name one or more of {', '.join(MEASURES)}, got {m!r}")
        method = "optimise" if self.optimise is not None else self.sample.method
        for key, value in self.vary.items():
            _check_vary(key, value, method)
        if self.optimise is not None:
            _check_optimise(self.optimise, self)
        for key, value in self.fixed.items():
            if key in self.vary:
                raise ValueError(f"[fixed] `{key}` is varied too: give it in one table")
            _check_values(f"[fixed] {key}", key, [value])
        if "payload" in self.measure and ("body.mass_g" in self.vary or "body.mass_g" in self.fixed):
            raise ValueError("`payload` sweeps the body's mass itself: leave `body.mass_g` out of the study")
        if ("scale" in self.vary or "scale" in self.fixed) and self.scaling is None:
            raise ValueError(
                "`scale` needs a [scaling] table: mass_exponent and torque_exponent "
                "(how mass and servo torque follow size; 3 and 3 for the same materials and motors)"
            )

    def path(self, name: str) -> Path:
        """A file the study names, relative to the study file's folder."""
        p = Path(name)
        return p if p.is_absolute() or not self.source else Path(self.source).parent / p


def _check_optimise(opt: Optimise, spec: StudyFile) -> None:
    columns = {c for m in spec.measure for c in METRIC_COLUMNS[m]}
    for name in (opt.metric, *(c for c, _, _ in opt.constraints())):
        if name not in columns:
            raise ValueError(
                f"[optimise] `{name}` is not a column of the measurements {', '.join(spec.measure)} "
                f"({', '.join(sorted(columns))})"
            )
    if "seed" in spec.vary or "seed" in spec.fixed:
        raise ValueError("[optimise] runs every candidate on its `seeds`: `seed` is not a key to vary here")
    if spec.sample != Sample():
        raise ValueError("[optimise] chooses its own candidates: leave out [sample]")
    if not spec.vary:
        raise ValueError("[optimise] needs at least one key in [vary]")


def _check_vary(key: str, value: list[Value] | Range, method: str) -> None:
    where = f"[vary] {key}"
    if isinstance(value, Range):
        if key in CHOICE_KEYS or key == "seed":
            raise ValueError(f"{where}: takes a list of values, not a range")
        if method == "optimise" and value.steps is not None:
            raise ValueError(f"{where}: `steps` belongs to a grid; an optimisation searches low..high")
        if method == "grid" and value.steps is None:
            raise ValueError(f"{where}: a grid needs `steps` (how many values from low to high)")
        if method in ("sobol", "lhs") and value.steps is not None:
            raise ValueError(f"{where}: `steps` belongs to a grid; {method} draws within low..high")
        _check_values(where, key, [value.low, value.high])
        return
    if not value:
        raise ValueError(f"{where}: the list is empty")
    if len(value) > 10_000:
        raise ValueError(f"{where}: more than 10000 values")
    _check_values(where, key, value)


def _check_values(where: str, key: str, values: list[Value]) -> None:
    if key in CHOICE_KEYS:
        for v in values:
            if v not in CHOICE_KEYS[key]:
                raise ValueError(f"{where}: must be one of {', '.join(CHOICE_KEYS[key])}, got {v!r}")
        return
    if key not in NUMBER_KEYS:
        known = ", ".join((*NUMBER_KEYS, *CHOICE_KEYS))
        raise ValueError(f"{where}: unknown key (a study varies {known})")
    lo, hi = key_range(key) or (-math.inf, math.inf)
    for v in values:
        if isinstance(v, (str, bool)) or not isinstance(v, (int, float)):
            raise ValueError(f"{where}: must be a number, got {v!r}")
        if key == "seed" and not isinstance(v, int):
            raise ValueError(f"{where}: a seed is a whole number, got {v!r}")
        if not (math.isfinite(v) and lo <= v <= hi):
            raise ValueError(f"{where}: {v!r} is outside the key's own range {lo:g}..{hi:g}")


def parse_study(text: str, *, source: str = "<string>") -> StudyFile:
    """Parse and check a study file's text.

    Raises:
        StudyFileError: one line naming `source`, the key and what is wrong.
    """
    spec = decode_toml(text, StudyFile, source=source, error=StudyFileError, reserved=("source",))
    return msgspec.structs.replace(spec, source=source)


def load_study(path: str | Path) -> StudyFile:
    """Read a study file (a regular file of at most a leg file's size).

    Raises:
        StudyFileError: missing, unreadable or invalid (one line).
    """
    try:
        text = read_text(Path(path), limit_bytes=MAX_BYTES)
    except TextFileError as exc:
        raise StudyFileError(f"{shown(path)}: cannot read study file: {exc}") from None
    return parse_study(text, source=str(path))
