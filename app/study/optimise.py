"""An optimisation on the same engine: Optuna's ask/tell, each batch of candidates run in parallel.

Optuna (TPE, seeded) proposes `batch` candidates at a time within the `[vary]` ranges and lists;
each candidate becomes one point per seed of `[optimise] seeds`, and the batch's points run on
the cluster like a sample's (written to the same Parquet table, so a rerun computes nothing it
has: Optuna, told the same values, asks the same candidates again). A candidate's objective is
the mean over its seeds; it is feasible when every constraint holds on every seed, and a point
its computation refuses makes it infeasible. The best feasible candidate is then run at dt/2 on
`recheck_seeds` seeds before it is reported: the answer is that re-run, not the search's figure.

Example:
    >>> violation([0.95, 0.91], ">=", 0.9), violation([0.95, 0.85], ">=", 0.9) > 0
    (-0.01, True)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import msgspec
import optuna

from app.study.engine import run as run_points
from app.study.file import Range, StudyFile
from app.study.keys import Base
from app.study.plan import Plan, Task, make_task
from app.study.results import Store, read_results

__all__ = ["Candidate", "Optimum", "optimise", "violation"]


@dataclasses.dataclass(frozen=True)
class Candidate:
    """One candidate and what its points measured."""

    values: dict[str, Any]
    objective: float
    """The mean of the metric over the seeds (NaN: a point was refused)."""
    violation: float
    """The worst constraint's excess over its bound (≤ 0: feasible)."""
    seeds: int

    @property
    def feasible(self) -> bool:
        """Every constraint held on every seed and no point was refused."""
        return math.isfinite(self.objective) and self.violation <= 0.0


@dataclasses.dataclass(frozen=True)
class Optimum:
    """The search and its answer."""

    metric: str
    direction: str
    candidates: tuple[Candidate, ...]
    best: Candidate | None
    recheck: Candidate | None
    """The best candidate at dt/2 on `recheck_seeds` seeds (None: nothing feasible)."""
    recheck_dt_s: float
    failed: int


def violation(values: list[float], op: str, bound: float) -> float:
    """How far the worst seed's value lies past `bound` (≤ 0: the constraint holds on every seed)."""
    if op == ">=":
        return round(bound - min(values), 12)
    return round(max(values) - bound, 12)


def optimise(
    spec: StudyFile,
    base: Base,
    store: Store,
    client: Any,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> Optimum:
    """Search `spec`'s `[optimise]` on `client`'s cluster, writing every point to `store`."""
    opt = spec.optimise
    assert opt is not None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=opt.seed)
    direction = "maximize" if opt.maximise is not None else "minimize"
    search = optuna.create_study(direction=direction, sampler=sampler)
    candidates: list[Candidate] = []
    failed = 0
    done = 0
    while done < opt.trials:
        trials = [search.ask() for _ in range(min(opt.batch, opt.trials - done))]
        proposals = [_values(trial, spec) for trial in trials]
        measured, lost = _evaluate(spec, base, store, client, proposals, opt.seeds)
        failed += lost
        for trial, candidate in zip(trials, measured, strict=True):
            candidates.append(candidate)
            excess = candidate.violation if math.isfinite(candidate.violation) else 1e9
            trial.set_constraint("violation", excess)  # ≤ 0: feasible
            if math.isfinite(candidate.objective):
                search.tell(trial, candidate.objective)
            else:
                search.tell(trial, state=optuna.trial.TrialState.FAIL)
        done += len(trials)
        if progress:
            progress(done, opt.trials)
    feasible = [c for c in candidates if c.feasible]
    sign = 1.0 if direction == "maximize" else -1.0
    best = max(feasible, key=lambda c: sign * c.objective) if feasible else None
    half_dt = spec.settings.dt_s / 2
    recheck = None
    if best is not None:
        seeds = tuple(range(opt.recheck_seeds))
        settings = {**_settings(spec), "dt_s": half_dt}
        (recheck,), lost = _evaluate(spec, base, store, client, [best.values], seeds, settings=settings)
        failed += lost
    return Optimum(
        metric=opt.metric,
        direction=direction,
        candidates=tuple(candidates),
        best=best,
        recheck=recheck,
        recheck_dt_s=half_dt,
        failed=failed,
    )


def _settings(spec: StudyFile) -> dict[str, Any]:
    return msgspec.structs.asdict(spec.settings)


def _values(trial: optuna.trial.Trial, spec: StudyFile) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, v in spec.vary.items():
        if isinstance(v, Range):
            out[key] = trial.suggest_float(key, v.low, v.high, log=v.log) if v.low < v.high else v.low
        else:
            out[key] = trial.suggest_categorical(key, list(v))
    return out


def _evaluate(
    spec: StudyFile,
    base: Base,
    store: Store,
    client: Any,
    proposals: list[dict[str, Any]],
    seeds: tuple[int, ...],
    *,
    settings: dict[str, Any] | None = None,
) -> tuple[list[Candidate], int]:
    """Each proposal's points on every seed (the missing ones computed), aggregated."""
    opt = spec.optimise
    assert opt is not None
    tasks: dict[int, list[Task]] = {}
    refused: set[int] = set()
    for i, values in enumerate(proposals):
        try:
            tasks[i] = [make_task(spec, base, {**values, "seed": s}, settings=settings) for s in seeds]
        except ValueError:  # a candidate the files refuse is infeasible, not an error of the study
            refused.add(i)
    todo = [t for ts in tasks.values() for t in ts]
    plan = Plan(name=spec.name, keys=(*spec.vary, "seed"), tasks=tuple(todo), measure=spec.measure)
    report = run_points(plan, store, client)
    rows = {r["key"]: r for r in read_results(store.folder).to_pylist()}
    out = []
    for i, values in enumerate(proposals):
        got = [rows.get(t.key) for t in tasks.get(i, [])]
        if i in refused or not got or any(r is None or r["status"] != "ok" for r in got):
            out.append(Candidate(values, math.nan, math.inf, len(seeds)))
            continue
        metric = [float(r[opt.metric]) for r in got]  # type: ignore[index]
        worst = max(
            (violation([float(r[c]) for r in got], op, bound) for c, op, bound in opt.constraints()),  # type: ignore[index]
            default=0.0,
        )
        out.append(Candidate(values, sum(metric) / len(metric), worst, len(seeds)))
    return out, report.failed
