"""The Pareto front of a study's points (app.study.pareto), as properties over random tables."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from app.study.pareto import dominates, pareto_front

# Few distinct values, so that ties and equal points are common (the cases a sweep gets wrong).
_VALUE = st.one_of(st.sampled_from([0.0, 1.0, 2.0, -1.5]), st.floats(-1e6, 1e6), st.just(np.nan))


@st.composite
def tables(draw: st.DrawFn) -> tuple[np.ndarray, tuple[bool, ...]]:
    n = draw(st.integers(0, 40))
    m = draw(st.integers(1, 3))
    values = draw(hnp.arrays(float, (n, m), elements=_VALUE))
    maximise = tuple(draw(st.lists(st.booleans(), min_size=m, max_size=m)))
    return values, maximise


@settings(max_examples=300, deadline=None)
@given(tables())
def test_no_front_point_is_dominated_and_every_other_point_is(
    case: tuple[np.ndarray, tuple[bool, ...]],
) -> None:
    values, maximise = case
    front = pareto_front(values, maximise=maximise)
    finite = np.all(np.isfinite(values), axis=1)
    assert front.shape == (len(values),)
    assert not front[~finite].any(), "a point with a NaN metric is on no front"
    for i in np.flatnonzero(front):
        assert not any(dominates(values[j], values[i], maximise) for j in np.flatnonzero(finite))
    for i in np.flatnonzero(finite & ~front):
        assert any(dominates(values[j], values[i], maximise) for j in np.flatnonzero(front))


@settings(max_examples=100, deadline=None)
@given(tables())
def test_flipping_a_direction_is_negating_its_column(case: tuple[np.ndarray, tuple[bool, ...]]) -> None:
    values, maximise = case
    flipped = values.copy()
    flipped[:, 0] *= -1.0
    other = (not maximise[0], *maximise[1:])
    assert np.array_equal(pareto_front(values, maximise=maximise), pareto_front(flipped, maximise=other))


def test_a_known_front() -> None:
    # Maximise x, minimise y: (3, 1) beats everything but the equal (3, 1) and the lone (4, 5).
    values = np.array([[3.0, 1.0], [2.0, 2.0], [3.0, 1.0], [4.0, 5.0], [1.0, 1.0], [np.nan, 0.0]])
    assert pareto_front(values, maximise=(True, False)).tolist() == [True, False, True, True, False, False]
