"""`antleg bench`: benchmarks that compare against a baseline measured in the same run.

Each section is a module of this package with `run(leg, *, quick) -> list[Figure]`. Figures
carry their target so that the report says plainly whether it was met.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import math
import os
from collections.abc import Iterator

import rich

from app.kinematics import Leg

__all__ = ["SECTIONS", "Figure", "pin_one_core", "quiet_viser", "run_sections"]

SECTIONS = (
    "kinematics",
    "viewer",
    "feel",
    "workspace",
    "hardware",
    "body",
    "emulator",
    "hexapod",
    "hexview",
    "physics",
    "study",
    "logging",
    "live",
)
"""Section names in report order; each is `app.bench.<name>`."""


@dataclasses.dataclass(frozen=True)
class Figure:
    """One measured figure."""

    key: str
    """Stable machine name, e.g. `ik_batch_solves_per_s`."""
    label: str
    value: float
    unit: str
    target: str = ""
    """Human-readable target such as `>= 3e6`; empty when the figure has none."""
    met: bool | None = None

    def __post_init__(self) -> None:
        # Sections compute with numpy: a numpy bool or float here would not serialise to JSON.
        object.__setattr__(self, "value", float(self.value))
        object.__setattr__(self, "met", None if self.met is None else bool(self.met))

    @property
    def measured(self) -> bool:
        """False for a figure that could not be measured here (its value is NaN)."""
        return math.isfinite(self.value)


@contextlib.contextmanager
def quiet_viser() -> Iterator[None]:
    """Silence viser's own printing (its start banner and "Server stopped") while benchmarking.

    viser prints through rich's global console whatever `verbose` says; the report must
    be the benchmark's alone.
    """
    console = rich.get_console()
    before = console.quiet
    console.quiet = True
    try:
        yield
    finally:
        console.quiet = before


def pin_one_core() -> int | None:
    """Run on one core, as the targets are stated; returns the core or None where unsupported."""
    try:
        core = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {core})
        return core
    except (AttributeError, OSError):
        return None


def run_sections(
    leg: Leg, names: tuple[str, ...] = SECTIONS, *, quick: bool = False
) -> dict[str, list[Figure]]:
    """Run the named sections in order and return their figures."""
    with quiet_viser():
        return {name: importlib.import_module(f"app.bench.{name}").run(leg, quick=quick) for name in names}
