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


SCALES = (0.5, 0.75)

SCALE_STUDY = """
name = "size"
measure = ["workspace"]
[vary]
scale = [0.5, 0.75]
[scaling]
mass_exponent = 3
torque_exponent = 3
"""


def write_scale_study(folder: Path) -> Path:
    """`size.toml`, which varies `scale` (and so the robot), and its two rows; the folder."""
    (folder / "size.toml").write_text(SCALE_STUDY)
    store = Store(folder / "size-results", schema({"scale": pa.float64()}, ("workspace",)))
    rows = [
        {
            "key": f"s{i}",
            "antleg_version": __version__,
            "status": "ok",
            "error": None,
            "wall_s": 0.5,
            "cpu_s": 0.5,
            "scale": scale,
            # V grows as size³ (the study's own figures: 2.92 and 9.86 × 10³ mm³).
            "workspace.v_fixed_mm3": 1.59e4 * scale**3,
            "workspace.v_free_mm3": 2.34e4 * scale**3,
            "workspace.ratio": 1.47,
        }
        for i, scale in enumerate(SCALES)
    ]
    store.write(rows)
    return folder / "size-results"
