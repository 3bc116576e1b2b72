"""A study's points: chosen (a grid, or a Sobol / Latin-hypercube sample), keyed, every one checked.

`make_plan` turns a study file into its list of `Task`s — plain data a worker can take: the
point's values, the base files' text, the measurements and their settings, and the point's
key, a hash of all of that with antleg's version (so a result is never reused across versions
or base files). Every point is built (`app.study.keys.build`: the leg and robot files' own
validators) before any runs; the first one refused ends the plan with one line.

Example:
    >>> from app.study.file import parse_study
    >>> spec = parse_study('measure = ["force"]\\n[vary]\\n"geometry.femur_mm" = [20, 25]\\nseed = [0, 1]')
    >>> plan = make_plan(spec, Base.default())
    >>> [t.values for t in plan.tasks][:2], len({t.key for t in plan.tasks})
    ([{'geometry.femur_mm': 20, 'seed': 0}, {'geometry.femur_mm': 20, 'seed': 1}], 4)
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
from typing import Any

import msgspec
import numpy as np
from scipy.stats import qmc

from app import __version__
from app.study.file import Range, StudyFile, StudyFileError
from app.study.keys import Base, build

__all__ = ["DEFAULT_MAX_POINTS", "Plan", "Task", "make_plan", "make_task", "point_key"]

DEFAULT_MAX_POINTS = 1000
"""More points than this need `--max-points`: a typo in a grid should not start a week's run."""


@dataclasses.dataclass(frozen=True)
class Task:
    """One point as a worker gets it (plain data only)."""

    key: str
    values: dict[str, Any]
    """The varied keys' values (as the study file names them)."""
    fixed: dict[str, Any]
    base: Base
    measure: tuple[str, ...]
    settings: dict[str, Any]
    scaling: dict[str, float] | None

    def all_values(self) -> dict[str, Any]:
        """Varied and fixed values together."""
        return {**self.fixed, **self.values}


@dataclasses.dataclass(frozen=True)
class Plan:
    """Every task of a study and the names of its varied keys (the results' columns)."""

    name: str
    keys: tuple[str, ...]
    tasks: tuple[Task, ...]
    measure: tuple[str, ...]


def point_key(record: dict[str, Any]) -> str:
    """The hash of a point's canonical JSON (sorted keys, floats as repr) and antleg's version.

    Example:
        >>> point_key({"a": 1.0}) == point_key({"a": 1.0}), point_key({"a": 1.0}) == point_key({"a": 1})
        (True, False)
    """
    text = json.dumps({"antleg": __version__, **record}, sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def make_plan(spec: StudyFile, base: Base, *, max_points: int = DEFAULT_MAX_POINTS) -> Plan:
    """Every point of `spec`, each built and checked.

    Raises:
        StudyFileError: more than `max_points` points, or a point a file or setting refuses
            (one line naming the point).
    """
    keys = tuple(spec.vary)
    count = _count(spec)
    if count > max_points:
        raise StudyFileError(
            f"{spec.source}: {count} points is more than {max_points}: pass --max-points {count} to run them"
        )
    rows = _grid(spec) if spec.sample.method == "grid" else _sample(spec)
    tasks = []
    seen: set[str] = set()
    for values in rows:
        try:
            task = make_task(spec, base, values)
        except ValueError as exc:
            raise StudyFileError(f"{spec.source}: the point {_shown(values)}: {exc}") from None
        if task.key in seen:  # a list with a value twice, or a sample that drew one twice
            continue
        seen.add(task.key)
        tasks.append(task)
    return Plan(name=spec.name, keys=keys, tasks=tuple(tasks), measure=spec.measure)


def make_task(
    spec: StudyFile, base: Base, values: dict[str, Any], *, settings: dict[str, Any] | None = None
) -> Task:
    """One point of `spec` (its `[fixed]` keys and `values`), built and checked, with its key.

    Raises:
        ValueError: a value the point's files or settings refuse (one line).
    """
    scaling = None if spec.scaling is None else msgspec.structs.asdict(spec.scaling)
    settings = settings or msgspec.structs.asdict(spec.settings)
    task_values = {**spec.fixed, **values}
    build(base, task_values, scaling=spec.scaling)
    record = {
        "values": task_values,
        "leg": base.leg_text,
        "robot": base.robot_text,
        "measure": sorted(spec.measure),
        "settings": settings,
        "scaling": scaling,
    }
    return Task(
        key=point_key(record),
        values=dict(values),
        fixed=dict(spec.fixed),
        base=base,
        measure=spec.measure,
        settings=settings,
        scaling=scaling,
    )


def _count(spec: StudyFile) -> int:
    if spec.sample.method != "grid":
        return int(spec.sample.n or 0)
    return math.prod(len(v) if isinstance(v, list) else int(v.steps or 1) for v in spec.vary.values())


def _grid(spec: StudyFile) -> list[dict[str, Any]]:
    axes = [_values(v) for v in spec.vary.values()]
    return [dict(zip(spec.vary, combo, strict=True)) for combo in itertools.product(*axes)]


def _values(v: list[Any] | Range) -> list[Any]:
    if isinstance(v, list):
        return list(v)
    n = int(v.steps or 1)
    if n == 1:
        return [v.low]
    if v.log:
        return [float(x) for x in np.geomspace(v.low, v.high, n)]
    return [float(x) for x in np.linspace(v.low, v.high, n)]


def _sample(spec: StudyFile) -> list[dict[str, Any]]:
    """Sobol or Latin hypercube in the unit cube, one dimension per key, mapped onto each key."""
    d = len(spec.vary)
    n = int(spec.sample.n or 0)
    if d == 0:
        return [{} for _ in range(min(n, 1))]
    if spec.sample.method == "sobol":
        engine: qmc.QMCEngine = qmc.Sobol(d, scramble=True, seed=spec.sample.seed)
    else:
        engine = qmc.LatinHypercube(d, seed=spec.sample.seed)
    unit = engine.random(n)
    rows = []
    for u in unit:
        row = {}
        for x, (key, v) in zip(u, spec.vary.items(), strict=True):
            row[key] = _at(v, float(x))
        rows.append(row)
    return rows


def _at(v: list[Any] | Range, x: float) -> Any:
    """The value at `x` in [0, 1) along a key: a list's item, or a point of the range."""
    if isinstance(v, list):
        return v[min(len(v) - 1, int(x * len(v)))]
    if v.log:
        return float(math.exp(math.log(v.low) + x * (math.log(v.high) - math.log(v.low))))
    return float(v.low + x * (v.high - v.low))


def _shown(values: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in values.items()) or "(the base)"
