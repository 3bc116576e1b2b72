"""Study benchmark: what `antleg study` costs on top of its points, and what a second worker gives.

The same points (a gait check and a 3-cycle tripod walk each, about a CPU second) run three
ways in one run: one after another in this process (`run_point` alone: a point's CPU time), on
a local Dask cluster of one worker process (the study's cost per point: its wall time beyond
the points' own, as the worker measured them), and on one of two (the speed-up). Each cluster
is started and its workers have imported antleg before the clock starts, so the figures are the
study's own: scheduling, shipping each point and its row, writing the Parquet batches. The
bench's one-core pin is lifted for the clusters (their workers need a core each).
"""

from __future__ import annotations

import contextlib
import importlib
import os
import tempfile
import time
from collections.abc import Iterator

from app.bench import Figure
from app.kinematics import Leg
from app.study.engine import connect, prepare
from app.study.engine import run as run_study
from app.study.file import parse_study
from app.study.keys import Base
from app.study.measure import run_point
from app.study.plan import Plan, make_plan
from app.study.results import read_results

OVERHEAD_TARGET = 0.05
"""The study's cost per point, as a share of a one-second point."""
SPEEDUP_TARGET = 1.7
"""Two workers against one on a two-core machine."""


def _plan(n: int) -> Plan:
    seeds = ", ".join(str(s) for s in range(n))
    text = f'measure = ["check", "sim"]\n[vary]\nseed = [{seeds}]\n[settings]\ncycles = 3\n'
    return make_plan(parse_study(text, source="bench"), Base.default())


@contextlib.contextmanager
def _all_cores() -> Iterator[None]:
    try:
        before = os.sched_getaffinity(0)
    except AttributeError:  # no affinity on this platform: nothing to lift
        yield
        return
    os.sched_setaffinity(0, range(os.cpu_count() or 1))
    try:
        yield
    finally:
        os.sched_setaffinity(0, before)


def _cluster_wall(plan: Plan, workers: int) -> tuple[float, float]:
    """The study's wall time on `workers` local workers, and the sum of its points' own wall times."""
    with _all_cores(), connect(None, workers=workers) as client, tempfile.TemporaryDirectory() as folder:
        client.run(importlib.import_module, "app.study.measure")  # the workers' imports, off the clock
        store = prepare(plan, folder)
        start = time.perf_counter()
        report = run_study(plan, store, client)
        wall = time.perf_counter() - start
        points = sum(read_results(folder).column("wall_s").to_pylist())
    if report.computed != len(plan.tasks):
        raise RuntimeError(f"the study bench computed {report.computed} of {len(plan.tasks)} points")
    return wall, points


def run(leg: Leg, *, quick: bool = False) -> list[Figure]:
    """Serial points, one worker, two workers: overhead per point, speed-up, points per hour."""
    del leg  # the points use the default robot
    n = 4 if quick else 24
    plan = _plan(n)
    run_point(plan.tasks[0])  # this process's imports and caches, off the clock
    cpu0 = time.process_time()
    for task in plan.tasks:
        run_point(task)
    point_cpu = (time.process_time() - cpu0) / n
    one, one_points = _cluster_wall(plan, 1)
    two, _ = _cluster_wall(plan, 2)
    # On one worker the points run back to back: what the study adds is the rest of its wall
    # time, against the points' own time measured on the same worker (a machine's load
    # slows both alike).
    per_point = one_points / n
    overhead = (one - one_points) / n
    speedup = one / two
    return [
        Figure("study_point_cpu_s", "one point (check + 3-cycle walk), serial: CPU s", point_cpu, "s"),
        Figure(
            "study_overhead_share",
            "study cost per point on one worker, share of the point's own time",
            overhead / per_point,
            "ratio",
            f"<= {OVERHEAD_TARGET:g}",
            overhead / per_point <= OVERHEAD_TARGET,
        ),
        Figure(
            "study_speedup_2_workers",
            "two local workers against one (same points, same run)",
            speedup,
            "x",
            f">= {SPEEDUP_TARGET:g}",
            speedup >= SPEEDUP_TARGET,
        ),
        Figure("study_points_per_hour", "points per hour on two workers", n / two * 3600.0, "/h"),
    ]
