"""Choosing the redundant θ3 for a foot point: the paper's "force transmission optimisation".

θ3 rolls the leg plane about the femur without moving the foot, so at a fixed foot point it is
free for a secondary objective. Both objectives here are evaluated on a θ3 grid in one
vectorised IK call, then refined by a parabola through the best sample and its neighbours.

Example:
    >>> from app.kinematics import Leg
    >>> leg = Leg()
    >>> foot = np.array([0.012, 0.004, -0.041])
    >>> best = best_theta3(leg, foot, objective="force")
    >>> best.value > float(leg.force_capability(leg.ik(foot, 0.0).inputs))   # beats θ3 = 0
    True
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
import numpy.typing as npt

from app.kinematics.leg import Leg

__all__ = ["Objective", "Theta3Choice", "best_theta3", "objective_values"]

Objective = Literal["force", "margin"]
"""`force`: the largest downward foot force; `margin`: the largest smallest stroke margin."""


@dataclasses.dataclass(frozen=True)
class Theta3Choice:
    """The chosen θ3 (rad), the objective there (N or rad), and whether any θ3 reaches the foot."""

    theta3: float
    value: float
    found: bool


def objective_values(
    leg: Leg, foot: npt.ArrayLike, theta3: npt.ArrayLike, *, objective: Objective
) -> tuple[np.ndarray, np.ndarray]:
    """The objective at each θ3 (−inf where unreachable) and the IK inputs (…, 4)."""
    theta3 = np.asarray(theta3, dtype=float)
    sol = leg.ik(np.broadcast_to(np.asarray(foot, dtype=float), (*theta3.shape, 3)), theta3)
    q = np.where(sol.reachable[..., None], sol.inputs, 0.0)
    if objective == "force":
        value = leg.force_capability(q)
    elif objective == "margin":
        value = np.min(leg.margins(q).stroke, axis=-1)
    else:
        raise ValueError(f"unknown objective {objective!r}: use 'force' or 'margin'")
    return np.where(sol.reachable, value, -np.inf), sol.inputs


def best_theta3(
    leg: Leg,
    foot: npt.ArrayLike,
    *,
    objective: Objective,
    span: float = math.radians(90.0),
    samples: int = 181,
) -> Theta3Choice:
    """The θ3 in [−span, span] that maximises `objective` at `foot` (m)."""
    grid = np.linspace(-span, span, samples)
    values, _ = objective_values(leg, foot, grid, objective=objective)
    i = int(np.argmax(values))
    if not np.isfinite(values[i]):
        return Theta3Choice(theta3=math.nan, value=-math.inf, found=False)
    best, best_value = float(grid[i]), float(values[i])
    if 0 < i < samples - 1 and np.isfinite(values[i - 1]) and np.isfinite(values[i + 1]):
        # Vertex of the parabola through the three samples, kept only if it really is better.
        y0, y1, y2 = values[i - 1], values[i], values[i + 1]
        denom = y0 - 2.0 * y1 + y2
        if denom < 0.0:
            step = grid[1] - grid[0]
            candidate = best + 0.5 * step * (y0 - y2) / denom
            cand_value, _ = objective_values(leg, foot, np.array([candidate]), objective=objective)
            if cand_value[0] > best_value:
                best, best_value = float(candidate), float(cand_value[0])
    return Theta3Choice(theta3=best, value=best_value, found=True)
