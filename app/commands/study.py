"""`antleg study FILE.toml`: many points of antleg's computations, on a Dask cluster.

    antleg study FILE.toml [--out DIR] [--scheduler tcp://HOST:8786] [--workers N]
                           [--max-points N] [--json]

The study file (`app.study.file`) names the base leg and robot, the keys to vary and how the
points are chosen; every point is built and checked before the first one runs (one line, exit
status 2). The points run on an in-process local cluster (one worker process per core), or on
the scheduler `--scheduler` names; each finished batch is written under `--out` as Parquet, so
a rerun computes only what is missing. A point whose every try killed its worker is reported
as failed (exit status 1) and tried again by the next run.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from distributed import Client
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from app.commands import _studyshow
from app.commands._output import dumps, tidy
from app.commands._settings import output_file
from app.commands.errors import UsageError
from app.legfile import LegFileError
from app.study.engine import EngineError, Report, connect, prepare
from app.study.engine import run as run_study
from app.study.file import Range, StudyFile, StudyFileError, load_study
from app.study.keys import Base
from app.study.optimise import optimise
from app.study.plan import DEFAULT_MAX_POINTS, Plan, make_plan, make_task
from app.study.results import Store
from app.textfile import shown

USES_LEG = False

MAX_WORKERS = 1024


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """FILE, `--out`, `--scheduler`, `--workers`, `--max-points`, `--json`."""
    parser.add_argument("file", metavar="FILE.toml", help="the study file")
    parser.add_argument(
        "--out",
        type=output_file,
        metavar="DIR",
        default=None,
        help="results folder (Parquet; default: FILE's name + '-results' beside it); a rerun resumes",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="an existing Dask scheduler, e.g. tcp://HOST:8786 (default: a local cluster)",
    )
    parser.add_argument(
        "--workers", type=int, default=None, metavar="N", help="local cluster: processes (default: cores)"
    )
    parser.add_argument(
        "--max-points",
        type=int,
        default=DEFAULT_MAX_POINTS,
        metavar="N",
        help=f"run at most N points (default {DEFAULT_MAX_POINTS}; more are refused before any runs)",
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object at the end")
    _studyshow.add_arguments(parser)  # `antleg study show RESULTS`: the results in the browser


def run(args: argparse.Namespace) -> int:
    """Plan, check, run and report (or `show` a results folder)."""
    shown_code = _studyshow.run_if_show(args)
    if shown_code is not None:
        return shown_code
    if args.workers is not None and not 1 <= args.workers <= MAX_WORKERS:
        raise UsageError(f"--workers must be within 1..{MAX_WORKERS}, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise UsageError("--workers sizes the local cluster; an existing scheduler has its own workers")
    if args.max_points < 1:
        raise UsageError(f"--max-points must be at least 1, got {args.max_points}")
    if args.scheduler is not None and not args.scheduler.strip():
        raise UsageError("--scheduler needs an address, e.g. tcp://HOST:8786")
    try:
        spec = load_study(args.file)
        base = Base.from_files(
            None if spec.leg is None else spec.path(spec.leg),
            None if spec.robot is None else spec.path(spec.robot),
        )
        if spec.optimise is not None:
            plan = _search_plan(spec, base, max_points=args.max_points)
        else:
            plan = make_plan(spec, base, max_points=args.max_points)
    except (StudyFileError, LegFileError) as exc:
        raise UsageError(str(exc)) from None
    out = Path(args.out) if args.out else Path(args.file).with_name(Path(args.file).stem + "-results")
    if spec.optimise is not None:
        return _optimise(spec, base, plan, out, args)
    try:
        store = prepare(plan, out)
        if not {t.key for t in plan.tasks} - store.done():  # all there: no cluster to start
            _print(run_study(plan, store, None), out, as_json=args.json)
            return 0
        with connect(args.scheduler, workers=args.workers) as client:
            if client.dashboard_link and not args.json:
                where = client.dashboard_link
                print(f"antleg study: {plan.name}: {len(plan.tasks)} points; dashboard {where}", flush=True)
            report = _run(plan, store, client, quiet=args.json)
    except EngineError as exc:
        raise UsageError(str(exc)) from None
    _print(report, out, as_json=args.json)
    if report.failed:
        for line in report.failures[:5]:
            print(f"antleg study: failed: {shown(line)}", file=sys.stderr)
        print(
            f"antleg study: error: {report.failed} of {report.total} points failed (their workers died); "
            "run again to retry them",
            file=sys.stderr,
        )
        return 1
    return 0


def _run(plan: Plan, store: Store, client: Client, *, quiet: bool) -> Report:
    console = Console(stderr=True)
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("eta"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=console, disable=quiet or not console.is_terminal) as bar:
        task = bar.add_task(plan.name, total=None)

        def progress(finished: int, todo: int) -> None:
            bar.update(task, completed=finished, total=todo)

        return run_study(plan, store, client, progress=progress)


def _print(report: Report, out: Path, *, as_json: bool) -> None:
    per_hour = report.computed / report.wall_s * 3600.0 if report.wall_s > 0 else math.nan
    if as_json:
        record = {
            "points": report.total,
            "skipped": report.skipped,
            "computed": report.computed,
            "refused": report.refused,
            "failed": report.failed,
            "results": shown(out),
            "wall_s": report.wall_s,
            "points_per_hour": per_hour if report.computed else None,
            "dashboard": report.dashboard or None,
        }
        print(dumps(tidy(record)))
        return
    refused = f", {report.refused} refused by their computation" if report.refused else ""
    print(
        f"antleg study: {report.computed} computed, {report.skipped} already in {shown(out)}{refused}, "
        f"{report.failed} failed; {report.wall_s:.1f} s"
        + (f" ({per_hour:,.0f} points per hour)" if report.computed else "")
    )


def _search_plan(spec: StudyFile, base: Base, *, max_points: int) -> Plan:
    """An optimisation's results table (its points are proposed as it runs), its size checked,
    and its first candidate built (the base with each range's low end) to check the files."""
    opt = spec.optimise
    assert opt is not None
    count = opt.trials * len(opt.seeds) + opt.recheck_seeds
    if count > max_points:
        raise StudyFileError(
            f"{spec.source}: {opt.trials} trials on {len(opt.seeds)} seeds and the re-check are {count} "
            f"points, more than {max_points}: pass --max-points {count} to run them"
        )
    first = {k: (v.low if isinstance(v, Range) else v[0]) for k, v in spec.vary.items()}
    try:
        make_task(spec, base, {**first, "seed": opt.seeds[0]})
    except ValueError as exc:
        raise StudyFileError(f"{spec.source}: the candidate {first}: {exc}") from None
    return Plan(name=spec.name, keys=(*spec.vary, "seed"), tasks=(), measure=spec.measure)


def _optimise(spec: StudyFile, base: Base, plan: Plan, out: Path, args: argparse.Namespace) -> int:
    opt = spec.optimise
    assert opt is not None
    try:
        store = prepare(plan, out)
        with connect(args.scheduler, workers=args.workers) as client:
            if client.dashboard_link and not args.json:
                where = client.dashboard_link
                print(f"antleg study: {plan.name}: {opt.trials} candidates; dashboard {where}", flush=True)
            result = optimise(spec, base, store, client)
    except EngineError as exc:
        raise UsageError(str(exc)) from None
    feasible = sum(c.feasible for c in result.candidates)
    record = {
        "metric": result.metric,
        "direction": result.direction,
        "candidates": len(result.candidates),
        "feasible": feasible,
        "failed": result.failed,
        "results": shown(out),
        "best": None
        if result.best is None
        else {"values": result.best.values, "objective": result.best.objective, "seeds": list(opt.seeds)},
        "recheck": None
        if result.recheck is None
        else {
            "dt_s": result.recheck_dt_s,
            "seeds": opt.recheck_seeds,
            "objective": result.recheck.objective,
            "feasible": result.recheck.feasible,
            "violation": result.recheck.violation,
        },
    }
    if args.json:
        print(dumps(tidy(record)))
    else:
        word = "highest" if result.direction == "maximize" else "lowest"
        n = len(result.candidates)
        print(f"antleg study: {n} candidates, {feasible} feasible; {word} {result.metric}:")
        if result.best is None:
            print("  none feasible")
        else:
            values = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}" for k, v in
                               result.best.values.items())  # fmt: skip
            print(f"  {values}: {result.best.objective:.4g} (mean of {len(opt.seeds)} seeds at dt)")
            r = result.recheck
            assert r is not None
            verdict = (
                "every constraint holds on every seed"
                if r.feasible
                else f"a constraint FAILS there (worst excess {r.violation:.4g})"
            )
            head = f"  re-run at dt = {result.recheck_dt_s:g} s on {opt.recheck_seeds} seeds"
            print(f"{head}: {r.objective:.4g}; {verdict}")
    if result.failed:
        lost = f"{result.failed} points failed (their workers died); run again"
        print(f"antleg study: error: {lost}", file=sys.stderr)
        return 1
    return 0
