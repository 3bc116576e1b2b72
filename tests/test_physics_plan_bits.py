"""The walker's plan ticks are the same to the bit as those of the commit `plan_ticks.npz` was
made from (tests/data/plan_ticks.py says how): a faster plan must not change a single result."""

from __future__ import annotations

import numpy as np
import pytest

from tests.data import plan_ticks

SAVED = np.load(plan_ticks.OUT)
SAME_BUILD = str(SAVED["made_with"]) == plan_ticks.made_with()
"""The numpy, machine and SIMD targets the file was made with: only there are the bits promised
(another numpy release, or the same one on a CPU with other vector units, may sum in another
order); elsewhere the ticks must agree to 1e-12 of their scale."""


@pytest.fixture(scope="module")
def now() -> dict[str, np.ndarray]:
    return plan_ticks.arrays()


def test_the_file_holds_every_walk_and_field() -> None:
    want = {f"{w}/{f}" for w in plan_ticks.WALKS for f in plan_ticks.FIELDS}
    assert set(SAVED.files) - {"commit", "made_with"} == want
    assert all(len(SAVED[f"{w}/t"]) > 50 for w in plan_ticks.WALKS)


@pytest.mark.parametrize("walk", list(plan_ticks.WALKS))
@pytest.mark.parametrize("field", plan_ticks.FIELDS)
def test_plan_ticks_are_bit_identical(now: dict[str, np.ndarray], walk: str, field: str) -> None:
    key = f"{walk}/{field}"
    saved, ticks = SAVED[key], now[key]
    assert saved.shape == ticks.shape and saved.dtype == ticks.dtype
    where = f"{key} differs (commit {SAVED['commit']}, {SAVED['made_with']}; here {plan_ticks.made_with()})"
    if SAME_BUILD or saved.dtype == bool:
        # np.array_equal: equal to the bit (no NaN in a walked plan).
        assert np.array_equal(saved, ticks), where
    else:
        scale = float(np.max(np.abs(saved))) or 1.0
        assert np.allclose(ticks, saved, rtol=0.0, atol=1e-12 * scale), where
