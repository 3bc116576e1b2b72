"""The walker's plan ticks are the same to the bit as those of the commit `plan_ticks.npz` was
made from (tests/data/plan_ticks.py says how): a faster plan must not change a single result."""

from __future__ import annotations

import numpy as np
import pytest

from tests.data import plan_ticks

SAVED = np.load(plan_ticks.OUT)
NOW = plan_ticks.arrays()


def test_the_file_holds_every_walk_and_field() -> None:
    want = {f"{w}/{f}" for w in plan_ticks.WALKS for f in plan_ticks.FIELDS}
    assert set(SAVED.files) - {"commit"} == want
    assert all(len(SAVED[f"{w}/t"]) > 50 for w in plan_ticks.WALKS)


@pytest.mark.parametrize("walk", list(plan_ticks.WALKS))
@pytest.mark.parametrize("field", plan_ticks.FIELDS)
def test_plan_ticks_are_bit_identical(walk: str, field: str) -> None:
    key = f"{walk}/{field}"
    saved, now = SAVED[key], NOW[key]
    assert saved.shape == now.shape and saved.dtype == now.dtype
    # np.array_equal: equal to the bit (no NaN in a walked plan).
    assert np.array_equal(saved, now), f"{key} differs (commit {SAVED['commit']})"
