"""Kinematics benchmark: closed-form IK (batch and one target) against scipy's least squares."""

from __future__ import annotations

import math
import time

import numpy as np

from app.bench import Figure
from app.kinematics import Leg


def _best_of(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def baseline_solve(leg: Leg, foot: np.ndarray, theta3: float) -> np.ndarray:
    """The numerical baseline: `scipy.optimize.least_squares` on the FK, from the neutral pose.

    Residuals are the foot error (m) and the θ3 error scaled by the femur length, so both are
    lengths; the tolerances drive the foot error below 1e-9 m.
    """
    from scipy.optimize import least_squares

    def residual(q: np.ndarray) -> np.ndarray:
        st = leg.fk(q)
        return np.append(st.foot - foot, leg.femur * (float(st.theta3) - theta3))

    fit = least_squares(residual, np.zeros(4), xtol=1e-15, ftol=1e-15, gtol=1e-15, method="lm")
    return fit.x


def run(leg: Leg, *, quick: bool = False) -> list[Figure]:
    """Batch and single-target IK speed, and the same targets solved numerically."""
    rng = np.random.default_rng(7)
    n = 200_000 if quick else 1_000_000
    q = rng.uniform(-leg.stroke, leg.stroke, size=(n, 4))
    st = leg.fk(q)
    foot, theta3 = st.foot, st.theta3  # reachable targets, each with its own θ3
    t_batch = _best_of(lambda: leg.ik(foot, theta3), 3)
    t_fk = _best_of(lambda: leg.fk(q), 3)

    m = 2000
    targets = [(tuple(map(float, foot[i])), float(theta3[i])) for i in range(m)]
    t_single = _best_of(lambda: [leg.ik_one(f, t) for f, t in targets], 3) / m
    near = tuple(map(float, q[0]))
    t_near = _best_of(lambda: [leg.ik_one(f, t, near=near) for f, t in targets], 3) / m

    per_batch = t_batch / n
    figures = [
        Figure(
            "ik_batch_solves_per_s",
            f"batch IK over {n:,} targets",
            n / t_batch,
            "solves/s",
            ">= 3e6",
            n / t_batch >= 3e6,
        ),
        Figure("fk_batch_solves_per_s", f"batch FK over {n:,} poses", n / t_fk, "solves/s"),
        Figure(
            "ik_single_us", "single-target IK (ik_one)", t_single * 1e6, "us", "<= 15", t_single * 1e6 <= 15
        ),
        Figure("ik_single_near_us", "single-target IK tracking a branch (near=)", t_near * 1e6, "us"),
    ]
    try:
        import scipy.optimize  # noqa: F401
    except ImportError:
        return [
            *figures,
            Figure("baseline_not_run", "scipy baseline not run: pip install 'antleg[bench]'", math.nan, ""),
        ]

    k = 30 if quick else 150
    t0 = time.perf_counter()
    worst = 0.0
    for i in range(k):
        sol = baseline_solve(leg, foot[i], float(theta3[i]))
        worst = max(worst, float(np.linalg.norm(leg.fk(sol).foot - foot[i])))
    t_base = (time.perf_counter() - t0) / k

    return [
        *figures,
        Figure(
            "baseline_us",
            f"scipy least_squares on the FK ({k} targets, worst foot error {worst:.1e} m)",
            t_base * 1e6,
            "us",
        ),
        Figure(
            "speedup_single",
            "baseline / single-target IK",
            t_base / t_single,
            "x",
            ">= 300",
            t_base / t_single >= 300,
        ),
        Figure("speedup_batch", "baseline / batch IK per target", t_base / per_batch, "x"),
    ]
