"""Each leg's θ3, chosen by a policy: the redundant roll spent on force, stroke or stability.

θ3 rolls a leg's plane about its femur without moving the foot, so with the feet planted each
leg still has one free choice. The policies:

- `hold`: keep the θ3 given (the previous tick's, or 0).
- `force`: the largest downward foot force within the servo torques (the paper's force
  transmission), `app.kinematics.redundancy`'s objective.
- `margin`: the largest smallest stroke margin, the same module's other objective.
- `stability`: the largest static stability margin. θ3 moves each leg's links, and so the
  robot's centre of mass (the mass model); each leg's θ3 is chosen for the margin of the whole
  robot's centre of mass with the other legs as they were (one coordinate-ascent step per
  call, exact for each leg on its own).

Each optimising policy searches a window of θ3 around the starting value (all six legs in one
vectorised IK call per leg file), then refines the best sample by a parabola; a leg with no
reachable sample in its window searches the whole span. The window keeps θ3 continuous from
tick to tick: the optimum is tracked, never jumped to across the span.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Literal

import numpy as np
import numpy.typing as npt

from app.kinematics import Reason
from app.kinematics.redundancy import objective_values

__all__ = ["POLICIES", "Policy", "Theta3Result", "choose_theta3"]

Array = npt.NDArray[np.float64]
_OK = int(Reason.OK)
"""`Reason.OK` as a plain int: comparing arrays with an IntEnum costs an enum lookup each time."""

Policy = Literal["hold", "force", "margin", "stability"]
POLICIES: tuple[str, ...] = ("hold", "force", "margin", "stability")
"""Every θ3 policy, in the order the interfaces list them."""

WINDOW = math.radians(12.0)
"""Half-width of the θ3 window searched around the starting value."""
SAMPLES = 9
"""Samples across the window (odd, so that the starting θ3 itself is one)."""
DEADBAND = math.radians(0.05)
"""A refinement of θ3 smaller than this keeps the best sample as it is."""
SPAN = math.radians(90.0)
"""The whole range searched when the window has no reachable sample."""
SPAN_SAMPLES = 73
_OFFSETS = np.linspace(-WINDOW, WINDOW, SAMPLES)
_SPAN_GRID = np.linspace(-SPAN, SPAN, SPAN_SAMPLES)
_OUT_OF_REACH = int(Reason.OUT_OF_REACH)
_ROWS = np.arange(6)


@dataclasses.dataclass(frozen=True)
class Theta3Result:
    """θ3 (6,), the inputs (6, 4) there, and a `Reason` code (6,) per leg."""

    theta3: Array
    inputs: Array
    reason: npt.NDArray[np.uint8]
    jacobian: Array | None = dataclasses.field(default=None, repr=False, compare=False)
    """(6, 3, 4) each leg's foot Jacobian at `inputs`, when the search has it (the `force`
    policy with every leg at one of its samples); else None."""


def choose_theta3(
    groups,
    feet_leg: npt.ArrayLike,
    policy: str,
    *,
    start: npt.ArrayLike,
    stability: Callable[[npt.NDArray[np.intp], Array], Array] | None = None,
) -> Theta3Result:
    """θ3 for six legs whose feet (6, 3) are given in their own frames.

    Args:
        groups: `Robot.groups`: each distinct `Leg` with the indices of its legs.
        feet_leg: the feet in each leg's frame (m).
        policy: one of `POLICIES`.
        start: (6,) the θ3 to hold, or to search around.
        stability: for `stability`: `f(legs, inputs)` gives the robot's static margin (n, K)
            with legs `legs` (n,) at candidate inputs (n, K, 4), the others as they are.
            Without it `stability` holds.

    Raises:
        ValueError: an unknown policy.
    """
    if policy not in POLICIES:
        raise ValueError(f"unknown theta3 policy {policy!r}: use one of {', '.join(POLICIES)}")
    feet = np.asarray(feet_leg, dtype=float)
    th0 = np.empty(6)
    th0[:] = start  # a scalar or one per leg
    theta3 = th0.copy()
    inputs = np.empty((6, 4))
    reason = np.empty(6, dtype=np.uint8)
    if policy == "stability" and stability is None:
        policy = "hold"
    rows = feet.tolist()
    # The force policy evaluates the Jacobian at every sample: the load analysis can reuse
    # the chosen samples' when no leg moved off its sample (the common case when walking).
    jacobian: Array | None = np.empty((6, 3, 4)) if policy == "force" else None
    for leg, idx in groups:
        if policy == "hold":
            inputs[idx], reason[idx] = _solve_each(leg, rows, idx, th0)
            continue
        grid = th0[idx, None] + _OFFSETS
        values, q, jac = _values(leg, idx, feet, grid, policy, stability)
        found = np.isfinite(values.max(axis=-1))
        if np.count_nonzero(found) == found.size:  # (a third of what `all` costs)
            best = _refine(leg, idx, rows, grid, values, q)
            _store(theta3, inputs, reason, idx, best)
            if jacobian is not None and best[3] is not None and jac is not None:
                jacobian[idx] = jac[_ROWS[: len(idx)], best[3]]
            else:
                jacobian = None
        else:
            lost = ~found
            jacobian = None
            wide = np.broadcast_to(_SPAN_GRID, (int(lost.sum()), SPAN_SAMPLES))
            v2, q2, _ = _values(leg, idx[lost], feet, wide, policy, stability)
            _store(theta3, inputs, reason, idx[lost], _refine(leg, idx[lost], rows, wide, v2, q2))
            keep = ~lost
            if keep.any():
                best = _refine(leg, idx[keep], rows, grid[keep], values[keep], q[keep])
                _store(theta3, inputs, reason, idx[keep], best)
        bad = reason[idx] != _OK
        if np.count_nonzero(bad):
            failed = idx[bad]
            jacobian = None
            # Nothing reaches: report the verdict at the starting θ3.
            theta3[failed] = th0[failed]
            inputs[failed], reason[failed] = _solve_each(leg, rows, failed, th0)
    return Theta3Result(theta3=theta3, inputs=inputs, reason=reason, jacobian=jacobian)


def _solve_each(leg, rows: list, idx: npt.NDArray[np.intp], theta3: Array) -> tuple[Array, list[int]]:
    """The IK of legs `idx` one by one (`Leg.ik_one`, the same answer as `Leg.ik`): for six
    points numpy's per-call cost is many times the arithmetic."""
    points = [leg.ik_one(rows[k], th) for k, th in zip(idx.tolist(), theta3[idx].tolist(), strict=True)]
    return np.array([p.inputs for p in points]).reshape(-1, 4), [int(p.reason) for p in points]


def _values(leg, idx, feet, grid, policy, stability) -> tuple[Array, Array, Array | None]:
    """The objective on a θ3 grid (n, K) for legs `idx` (−inf where unreachable), the inputs
    (n, K, 4), and for `force` the Jacobian (n, K, 3, 4) there."""
    foot = feet[idx][:, None, :]
    if policy == "margin":
        return *objective_values(leg, foot, grid, objective=policy), None
    sol = leg.ik(foot, grid)  # each foot (n, 1, 3) against its row of θ3 (n, K)
    ok = sol.reason == _OK
    q = sol.inputs if np.count_nonzero(ok) == ok.size else np.where(ok[..., None], sol.inputs, 0.0)
    if policy == "stability":
        return np.where(ok, stability(idx, q), -np.inf), sol.inputs, None
    # `Leg.force_capability` straight down (u = −e_z: Jᵀu = −J's z row), from a Jacobian
    # that is kept.
    jac = leg.jacobian(q)
    with np.errstate(divide="ignore"):
        force = (leg.torque / np.abs(jac[..., 2, :])).min(axis=-1)
    return np.where(ok, force, -np.inf), sol.inputs, jac


def _refine(
    leg, idx, rows: list, grid: Array, values: Array, q: Array
) -> tuple[Array, Array, list[int], npt.NDArray[np.intp] | None]:
    """The best sample per leg, moved to the vertex of the parabola through its neighbours;
    the chosen sample per leg when no leg moved off it (else None).

    Row by row in plain floats: a handful of legs, where numpy would pay its per-call cost
    for every step.
    """
    k = values.shape[1]
    best = values.argmax(axis=-1)
    best_q = q[_ROWS[: len(best)], best]
    best_t = []
    reason = []
    moved = False
    table = zip(best.tolist(), values.tolist(), grid.tolist(), idx.tolist(), strict=True)
    for r, (i, y, g, leg_k) in enumerate(table):
        t, y1 = g[i], y[i]
        reason.append(_OK if math.isfinite(y1) else _OUT_OF_REACH)
        if 0 < i < k - 1 and math.isfinite(y[i - 1]) and math.isfinite(y[i + 1]):
            y0, y2 = y[i - 1], y[i + 1]
            denom = y0 - 2.0 * y1 + y2
            if denom < 0.0:
                # The vertex of a concave parabola through reachable neighbours: kept where it
                # reaches. Moves below the dead band are not worth an IK call (nor a servo's dither).
                cand = t + 0.5 * (g[i + 1] - t) * (y0 - y2) / denom
                if abs(cand - t) > DEADBAND:
                    pt = leg.ik_one(rows[leg_k], cand)
                    if pt.reachable:
                        t, best_q[r], moved = cand, pt.inputs, True
        best_t.append(t)
    return np.array(best_t), best_q, reason, None if moved else best


def _store(theta3, inputs, reason, idx, best) -> None:
    t, q, r, _ = best
    theta3[idx], inputs[idx], reason[idx] = t, q, r
