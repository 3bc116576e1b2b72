"""Workspace benchmark: both volumes converged to 1 % for the leg, against a naive θ3 scan.

The naive scan tests every candidate grid point at every θ3 on a 1° grid (360 IK solves per
point). It is timed on a random subset of the points our run tested and extrapolated to all
of them; on that subset it also shows how many points it reaches that our run does not
(none expected: the refinement finds windows narrower than 1°).
"""

from __future__ import annotations

import time

import numpy as np

from app import workspace as W
from app.bench import Figure
from app.kinematics import Leg
from app.workspace.grid import _refined_candidates

__all__ = ["run"]

TARGET_S = 5.0
"""Both volumes converged to 1 % within this (one core)."""


def run(leg: Leg, *, quick: bool) -> list[Figure]:
    """Time the converged volumes, then the naive scan on a subset of the same points."""
    step = 2e-3 if quick else 1e-3
    W.clear_cache()
    began = time.perf_counter()
    conv = W.convergence(leg, step=step)
    while not conv.converged and conv.fine.step > step / 8:
        conv = W.convergence(leg, step=conv.fine.step)
    ours_s = time.perf_counter() - began
    tested = sum(_tested(leg, s) for s in (conv.coarse.step, conv.fine.step))

    # The naive scan over a subset of the points our finer level tested.
    fine = conv.fine
    candidates = _refined_candidates(conv.coarse.index_free.astype(np.int64)) * fine.step
    rng = np.random.default_rng(0)
    subset = candidates[
        rng.choice(len(candidates), min(len(candidates), 300 if quick else 2000), replace=False)
    ]
    theta3 = np.radians(np.arange(-180.0, 180.0, 1.0))
    t0 = time.perf_counter()
    reached = np.zeros(len(subset), dtype=bool)
    for i in range(0, len(subset), 250):
        reached[i : i + 250] = leg.ik(subset[i : i + 250, None, :], theta3[None, :]).reachable.any(axis=1)
    naive_s = (time.perf_counter() - t0) * tested / len(subset)
    in_cloud = {tuple(r) for r in fine.index_free.tolist()}
    missed = sum(
        1
        for r, ok in zip(np.round(subset / fine.step).astype(int).tolist(), reached, strict=True)
        if ok and tuple(r) not in in_cloud
    )
    ch3_began = time.perf_counter()
    ch3 = W.compute(leg, step=step, reading="channel3")
    ch3_s = time.perf_counter() - ch3_began
    h_mm = conv.coarse.step * 1e3
    return [
        Figure(
            "workspace_converged_s",
            f"V_fixed and V_free to 1 % ({h_mm:g} mm vs {h_mm / 2:g} mm grid)",
            ours_s,
            "s",
            f"<= {TARGET_S:g}",
            ours_s <= TARGET_S and conv.converged,
        ),
        Figure(
            "workspace_v_fixed_mm3", f"V_fixed, theta3 = 0 ({h_mm / 2:g} mm grid)", fine.v_fixed_mm3, "mm3"
        ),
        Figure("workspace_v_free_mm3", f"V_free ({h_mm / 2:g} mm grid)", fine.v_free_mm3, "mm3"),
        Figure(
            "workspace_change_fixed_pct",
            "V_fixed change h -> h/2",
            100 * conv.change_fixed,
            "%",
            "<= 1",
            abs(conv.change_fixed) <= 0.01,
        ),
        Figure(
            "workspace_change_free_pct",
            "V_free change h -> h/2",
            100 * conv.change_free,
            "%",
            "<= 1",
            abs(conv.change_free) <= 0.01,
        ),
        Figure(
            "workspace_v_fixed_channel3_mm3",
            f"V_fixed, channel 3 at neutral ({h_mm:g} mm grid)",
            ch3.v_fixed_mm3,
            "mm3",
        ),
        Figure("workspace_channel3_s", f"channel-3 reading on top ({h_mm:g} mm grid)", ch3_s, "s"),
        Figure(
            "workspace_naive_s",
            f"naive 1-deg scan, same {tested} points (timed on {len(subset)}, extrapolated)",
            naive_s,
            "s",
        ),
        Figure(
            "workspace_speedup",
            "naive scan time / ours",
            naive_s / ours_s,
            "x",
        ),
        Figure(
            "workspace_naive_points_missed",
            f"points the naive scan reaches and ours misses (of {len(subset)})",
            float(missed),
            "points",
            "= 0",
            missed == 0,
        ),
    ]


def _tested(leg: Leg, step: float) -> int:
    """Points tested at `step` (the cached result knows)."""
    return W.compute(leg, step=step).tested
