"""One point measured: a plain function of plain data, run on a Dask worker (or in process).

Each measurement is an existing antleg computation, called as its command calls it:

- `workspace`: `app.workspace.compute` at `workspace_step_mm` (`antleg workspace --step`):
  `workspace.v_fixed_mm3`, `workspace.v_free_mm3`, `workspace.ratio`;
- `force`: `Leg.force_capability` at the neutral pose, straight down: `force.neutral_n`;
- `check`: `app.hexapod.check.check_gait` (`antleg hexapod check`): `check.*`;
- `sim`: `app.physics.walk.simulate` at `dt_s` for `cycles` (`antleg hexapod sim`, its run at
  dt): `sim.*`;
- `payload`: `app.physics.sweep.body_mass_limit` at `dt_s` on the point's seed, `sweep_steps`
  bisection steps (`antleg hexapod sim --sweep body-mass`): the heaviest body that walks
  (`payload.walks_at_g`, NaN when not even 1 g does), the nearest that fails
  (`payload.fails_at_g`, NaN when 400 g still walks) and the runs it took (`payload.runs`).

A point whose computation refuses it (a walk past the caps, a gait the legs cannot reach, a
simulation that diverged) is a result too: `status` "refused" and the one-line `error`.

Example:
    >>> from app.study.file import parse_study
    >>> from app.study.plan import make_plan
    >>> from app.study.keys import Base
    >>> plan = make_plan(parse_study('measure = ["force"]'), Base.default())
    >>> row = run_point(plan.tasks[0])
    >>> row["status"], round(row["force.neutral_n"], 6)
    ('ok', 0.5)
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import pyarrow as pa

from app import __version__
from app import workspace as W
from app.hexapod.check import check_gait
from app.kinematics import Leg
from app.physics.sim import SimulationDiverged
from app.physics.sweep import SWEEP_STEPS, body_mass_limit
from app.physics.walk import simulate
from app.study.file import METRIC_COLUMNS
from app.study.keys import Scaling, build
from app.study.plan import Task

__all__ = ["METRICS", "run_point", "schema"]

_BOOLEAN = {"check.ok", "check.carries", "sim.walks", "sim.fell"}
METRICS: dict[str, dict[str, pa.DataType]] = {
    m: {c: pa.bool_() if c in _BOOLEAN else pa.float64() for c in columns}
    for m, columns in METRIC_COLUMNS.items()
}
"""The columns each measurement fills (people's units, as the commands print them)."""

BOOKKEEPING: dict[str, pa.DataType] = {
    "key": pa.string(),
    "antleg_version": pa.string(),
    "status": pa.string(),
    "error": pa.string(),
    "dt_s": pa.float64(),
    "wall_s": pa.float64(),
    "cpu_s": pa.float64(),
}


def schema(keys: dict[str, pa.DataType], measure: tuple[str, ...]) -> pa.Schema:
    """The results table's columns: bookkeeping, the varied keys, then each measurement's."""
    fields = [*BOOKKEEPING.items(), *keys.items()]
    for m in measure:
        fields += list(METRICS[m].items())
    return pa.schema(fields)


def run_point(task: Task) -> dict[str, Any]:
    """Measure one point; the row of the results table (a refused point says why)."""
    wall, cpu = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {
        "key": task.key,
        "antleg_version": __version__,
        "dt_s": task.settings["dt_s"],  # the physics step (an optimum's re-check runs at half)
        **task.values,
    }
    try:
        row.update(_measure(task))
        row["status"], row["error"] = "ok", None
    except (ValueError, SimulationDiverged) as exc:
        row["status"], row["error"] = "refused", " ".join(str(exc).split())[:500]
    row["wall_s"] = time.perf_counter() - wall
    row["cpu_s"] = time.process_time() - cpu
    return row


def _measure(task: Task) -> dict[str, Any]:
    scaling = None if task.scaling is None else Scaling(**task.scaling)
    point = build(task.base, task.all_values(), scaling=scaling)
    s = task.settings
    out: dict[str, Any] = {}
    if "workspace" in task.measure:
        ws = W.compute(Leg(point.leg), step=s["workspace_step_mm"] * 1e-3, reading=s["reading"])
        out["workspace.v_fixed_mm3"] = ws.v_fixed_mm3
        out["workspace.v_free_mm3"] = ws.v_free_mm3
        out["workspace.ratio"] = ws.ratio
    if "force" in task.measure:
        out["force.neutral_n"] = float(Leg(point.leg).force_capability(np.zeros(4)))
    walk = point.walk
    if "check" in task.measure:
        r = check_gait(
            point.robot,
            walk.gait,
            velocity=walk.velocity,
            policy=point.policy,
            offset=walk.offset,
            rate_hz=s["check_rate_hz"],
        )
        out.update(
            {
                "check.ok": r.ok,
                "check.carries": r.carries,
                "check.speed_mm_s": r.speed_mm_s,
                "check.yaw_rate_deg_s": r.yaw_rate_deg_s,
                "check.min_margin_mm": r.min_margin_mm,
                "check.worst_stroke_margin_deg": r.worst_stroke_margin_deg,
                "check.worst_torque_ratio": r.worst_torque_ratio,
                "check.body_mass_limit_g": r.body_mass_limit_g,
                "check.max_leg_load_n": r.max_leg_load_n,
            }
        )
    opt = point.options
    opt = type(opt)(timestep_s=s["dt_s"], torque_scale=opt.torque_scale, friction=opt.friction)
    if "sim" in task.measure:
        run = simulate(
            point.robot,
            walk.gait,
            velocity=walk.velocity,
            policy=point.policy,
            offset=walk.offset,
            cycles=s["cycles"],
            options=opt,
            seed=point.seed,
        )
        out.update(
            {
                "sim.travel_ratio": run.travel_ratio,
                "sim.travel_mm": run.travel_m * 1e3,
                "sim.lateral_mm": run.lateral_m * 1e3,
                "sim.yaw_ratio": run.yaw_ratio,
                "sim.speed_mm_s": run.travel_m / run.sim_s * 1e3 if run.sim_s > 0 else math.nan,
                "sim.walks": run.walks,
                "sim.fell": run.fell,
                "sim.saturated_fraction": run.saturated_fraction,
                "sim.body_height_min_mm": run.body_height_min_m * 1e3,
                "sim.min_static_margin_mm": run.min_static_margin_m * 1e3,
                "sim.min_dynamic_margin_mm": run.min_dynamic_margin_m * 1e3,
                "sim.stance_slip_mm": run.stance_slip_m * 1e3,
                "sim.loop_gap_mm": run.loop_gap_m * 1e3,
            }
        )
    if "payload" in task.measure:
        edge = body_mass_limit(
            point.robot,
            walk.gait,
            velocity=walk.velocity,
            policy=point.policy,
            offset=walk.offset,
            options=opt,
            steps=s["sweep_steps"] or SWEEP_STEPS,
            seed=point.seed,
        )
        out.update(
            {
                "payload.walks_at_g": math.nan if edge.walks_at is None else edge.walks_at,
                "payload.fails_at_g": math.nan if edge.fails_at is None else edge.fails_at,
                "payload.runs": float(edge.runs),
            }
        )
    return out
