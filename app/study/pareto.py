"""The Pareto front of a study's points: those no other point beats on every chosen metric.

A point *dominates* another when it is at least as good on every metric and better on one
(better: larger for a metric to maximise, smaller for one to minimise). The front is every
point that no other point dominates; two equal points are both on it. A point with a NaN in
any chosen metric (a refused point, a measurement not taken) is on no front and dominates
nothing.

Example:
    >>> import numpy as np
    >>> values = np.array([[1.0, 5.0], [2.0, 4.0], [1.5, 3.0], [np.nan, 9.0]])
    >>> pareto_front(values, maximise=(True, True)).tolist()
    [True, True, False, False]
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

__all__ = ["dominates", "pareto_front"]


def _oriented(values: npt.ArrayLike, maximise: Sequence[bool]) -> np.ndarray:
    """The values as (N, M) floats with every metric turned into one to maximise."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 2:
        raise ValueError(f"values must be (points, metrics), got shape {v.shape}")
    if len(maximise) != v.shape[1]:
        raise ValueError(f"one direction per metric: {v.shape[1]} metrics, {len(maximise)} directions")
    sign = np.where(np.asarray(maximise, dtype=bool), 1.0, -1.0)
    return v * sign


def dominates(a: npt.ArrayLike, b: npt.ArrayLike, maximise: Sequence[bool]) -> bool:
    """Whether point `a` dominates point `b` (both finite; one value per metric).

    >>> dominates([2, 1], [1, 1], (True, True)), dominates([1, 1], [1, 1], (True, True))
    (True, False)
    """
    v = _oriented(np.stack([np.asarray(a, dtype=float), np.asarray(b, dtype=float)]), maximise)
    return bool(np.all(v[0] >= v[1]) and np.any(v[0] > v[1]))


def pareto_front(values: npt.ArrayLike, *, maximise: Sequence[bool]) -> np.ndarray:
    """(N,) bool: which of the N points (rows of `values`, one column per metric) are on the front.

    O(N² M) in numpy, one row at a time: a study's table (a thousand points by default) takes
    milliseconds.
    """
    v = _oriented(values, maximise)
    finite = np.all(np.isfinite(v), axis=1)
    front = finite.copy()
    candidates = v[finite]
    index = np.flatnonzero(finite)
    for i, row in zip(index, candidates, strict=True):
        beaten = np.all(candidates >= row, axis=1) & np.any(candidates > row, axis=1)
        front[i] = not beaten.any()
    return front
