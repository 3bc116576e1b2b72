"""A small study's results folder written straight through `app.study.results.Store` (no Dask run)."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from app import __version__
from app.study.measure import schema
from app.study.results import Store

FEMURS_MM = (18.0, 22.0, 30.0)
SEEDS = (0, 1)

STUDY = """
name = "femur and seed"
measure = ["workspace", "force"]
[vary]
"geometry.femur_mm" = [18.0, 22.0, 30.0]
seed = [0, 1]
[fixed]
stride_mm = 10.0
"""


def write_study(folder: Path) -> Path:
    """`femur.toml` and its results folder `femur-results` (six rows) under `folder`; the folder."""
    (folder / "femur.toml").write_text(STUDY)
    store = Store(
        folder / "femur-results",
        schema({"geometry.femur_mm": pa.float64(), "seed": pa.int64()}, ("workspace", "force")),
    )
    rows = []
    for i, femur in enumerate(FEMURS_MM):
        for seed in SEEDS:
            rows.append(
                {
                    "key": f"{i}{seed}",
                    "antleg_version": __version__,
                    "status": "ok",
                    "error": None,
                    "wall_s": 0.5,
                    "cpu_s": 0.5,
                    "geometry.femur_mm": femur,
                    "seed": seed,
                    # A trade-off: a longer femur reaches more and pushes less.
                    "workspace.v_fixed_mm3": 1000.0 * femur + 10.0 * seed,
                    "workspace.v_free_mm3": 1500.0 * femur - 30.0 * seed,
                    "workspace.ratio": 1.5,
                    "force.neutral_n": 15.0 / femur + 0.01 * seed,
                }
            )
    store.write(rows[:3])
    store.write(rows[3:])
    return folder / "femur-results"
