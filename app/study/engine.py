"""A study run on Dask: the points that are missing, mapped on a cluster, written as they finish.

- `connect`: an existing scheduler (`tcp://HOST:8786`), or an in-process `LocalCluster` of
  one single-threaded worker process per core (MuJoCo and numpy hold the GIL for parts of a
  step: processes, not threads). A scheduler that does not answer within `CONNECT_TIMEOUT_S`
  is a one-line `EngineError`.
- `run`: `client.map(run_point, tasks, retries=2, pure=False)`; `as_completed(...).batches()`
  hands back what has finished, and each batch is written at once (`app.study.results`).
  A worker that dies costs only its running points (Dask runs them again elsewhere); a point
  that kills every worker it touches ends as `KilledWorker` after the scheduler's allowed
  failures and is reported as failed (not written, so a rerun tries it again).

Example:
    >>> import tempfile
    >>> from app.study.file import parse_study
    >>> from app.study.keys import Base
    >>> from app.study.plan import make_plan
    >>> plan = make_plan(parse_study('measure = ["force"]'), Base.default())
    >>> report = run_serial(plan, tempfile.mkdtemp())
    >>> report.computed, report.skipped, report.failed
    (1, 0, 0)
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pyarrow as pa
from distributed import Client, LocalCluster, as_completed

from app.study.measure import run_point, schema
from app.study.plan import Plan, Task
from app.study.results import Store

__all__ = ["CONNECT_TIMEOUT_S", "EngineError", "Report", "connect", "prepare", "run", "run_serial"]

CONNECT_TIMEOUT_S = 5.0
"""How long a scheduler has to answer."""
RETRIES = 2
"""Times Dask runs a point again after its worker died."""
MANIFEST = "study.json"
"""The results folder's note of which study's columns it holds."""


class EngineError(RuntimeError):
    """The cluster cannot be used, or the results folder holds another study (one line)."""


@dataclasses.dataclass(frozen=True)
class Report:
    """What a run did."""

    total: int
    skipped: int
    """Points already in the results (a resumed study)."""
    computed: int
    failed: int
    """Points whose every try killed its worker (not written: a rerun tries them again)."""
    refused: int
    """Points whose computation refused them (written, with the reason)."""
    failures: tuple[str, ...]
    wall_s: float
    dashboard: str


Progress = Callable[[int, int], None]
"""Told (finished, to do) after every batch."""


def _column_types(plan: Plan) -> dict[str, pa.DataType]:
    out: dict[str, pa.DataType] = {}
    for key in plan.keys:
        if key in ("gait", "policy"):
            out[key] = pa.string()
        elif key == "seed":
            out[key] = pa.int64()
        else:
            out[key] = pa.float64()
    return out


def prepare(plan: Plan, folder: str | Path) -> Store:
    """The results folder of `plan`, checked to hold this study's columns (or nothing yet).

    Raises:
        EngineError: the folder holds another study's results, or cannot be written.
    """
    table_schema = schema(_column_types(plan), plan.measure)
    folder = Path(folder)
    try:
        store = Store(folder, table_schema)
    except OSError as exc:
        raise EngineError(f"--out {folder}: {exc.strerror or exc}") from None
    manifest = folder / MANIFEST
    columns = list(table_schema.names)
    if manifest.exists():
        try:
            note = json.loads(manifest.read_text())
        except (OSError, ValueError):
            raise EngineError(
                f"--out {folder}: {MANIFEST} is not a study's note: choose another folder"
            ) from None
        if note.get("columns") != columns:
            raise EngineError(
                f"--out {folder} holds the results of another study ({note.get('name')!r}, other columns): "
                "choose another folder"
            )
    elif store.files():
        raise EngineError(f"--out {folder} holds results without a {MANIFEST}: choose another folder")
    else:
        tmp = folder / f".{MANIFEST}.tmp"
        tmp.write_text(json.dumps({"name": plan.name, "columns": columns}, indent=1))
        os.replace(tmp, manifest)
    return store


@contextlib.contextmanager
def connect(scheduler: str | None, *, workers: int | None = None) -> Iterator[Any]:
    """A Dask client: of the scheduler at `scheduler`, or of a local cluster (`workers` processes).

    Raises:
        EngineError: the scheduler did not answer within `CONNECT_TIMEOUT_S` (one line).
    """
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            raise EngineError(
                f"the scheduler at {scheduler} did not answer within {CONNECT_TIMEOUT_S:g} s "
                f"({_first_line(exc)})"
            ) from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    with (
        LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40
        ) as cluster,
        Client(cluster) as client,
    ):
        yield client


def _first_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text[:200]


def run(
    plan: Plan,
    store: Store,
    client: Any,
    *,
    progress: Progress | None = None,
    function: Callable[[Task], dict[str, Any]] = run_point,
) -> Report:
    """Run the points of `plan` not yet in `store` on `client`'s cluster, writing each batch.

    `function` measures one point (`run_point`; a test gives one that kills its worker).
    """
    start = time.perf_counter()
    done = store.done()
    todo = [t for t in plan.tasks if t.key not in done]
    skipped = len(plan.tasks) - len(todo)
    computed = refused = 0
    failures: list[str] = []
    finished = 0
    if progress:
        progress(0, len(todo))
    if todo:
        futures = client.map(function, todo, retries=RETRIES, pure=False)
        task_of = {f.key: t for f, t in zip(futures, todo, strict=True)}
        for batch in as_completed(futures, with_results=False).batches():
            rows = []
            for future in batch:
                try:
                    row = future.result()
                except Exception as exc:  # KilledWorker, or a bug inside one point's computation
                    what = f"{type(exc).__name__}: {_first_line(exc)}"
                    failures.append(f"{_values_text(task_of[future.key])}: {what}")
                    continue
                rows.append(row)
                refused += row["status"] != "ok"
            store.write(rows)
            computed += len(rows)
            finished += len(batch)
            if progress:
                progress(finished, len(todo))
            for future in batch:
                future.release()
    return Report(
        total=len(plan.tasks),
        skipped=skipped,
        computed=computed,
        failed=len(failures),
        refused=refused,
        failures=tuple(failures),
        wall_s=time.perf_counter() - start,
        dashboard=str(getattr(client, "dashboard_link", "") or ""),
    )


def run_serial(plan: Plan, folder: str | Path) -> Report:
    """The same study in this process, one point after another (no cluster; for tests and benches)."""
    start = time.perf_counter()
    store = prepare(plan, folder)
    done = store.done()
    todo = [t for t in plan.tasks if t.key not in done]
    rows = [run_point(t) for t in todo]
    store.write(rows)
    return Report(
        total=len(plan.tasks),
        skipped=len(plan.tasks) - len(todo),
        computed=len(rows),
        failed=0,
        refused=sum(r["status"] != "ok" for r in rows),
        failures=(),
        wall_s=time.perf_counter() - start,
        dashboard="",
    )


def _values_text(task: Task) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in task.values.items()) or "the base point"
