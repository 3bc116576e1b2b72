"""What the Study view shows: a results folder's rows, their numeric columns, and the study file.

`StudyData.load` reads the folder (`app.study.results.read_results`) and, when it can find it,
the study file that made it: `--study`, or `NAME.toml` beside a folder `NAME-results` (where
`antleg study NAME.toml` writes by default). Without a study file the scatter and the rows are
shown, not the points' legs (their base files and fixed values are the study file's).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from app.legfile import LegFileError
from app.study.file import StudyFile, StudyFileError, load_study
from app.study.keys import Base
from app.study.measure import BOOKKEEPING as RESULT_BOOKKEEPING
from app.study.points import study_base
from app.study.results import PREFIX, read_results
from app.textfile import shown

__all__ = ["BOOKKEEPING", "COST", "StudyData", "StudyViewError", "default_study_file"]

COST = ("wall_s", "cpu_s")
"""What a point cost: numbers that may be plotted, but are no metric of the leg."""
BOOKKEEPING = tuple(c for c in RESULT_BOOKKEEPING if c not in COST)
"""Columns that are not a point's values or measurements (the timestep is a setting of the run)."""


class StudyViewError(ValueError):
    """A results folder or study file that cannot be shown (one line)."""


def default_study_file(results: Path) -> Path | None:
    """`NAME.toml` beside a results folder `NAME-results`, if there is one."""
    name = results.resolve().name
    if not name.endswith("-results"):
        return None
    candidate = results.resolve().with_name(name.removesuffix("-results") + ".toml")
    return candidate if candidate.is_file() else None


def _numeric(field: pa.Field) -> bool:
    return (
        pa.types.is_floating(field.type) or pa.types.is_integer(field.type)
    ) and field.name not in BOOKKEEPING


@dataclasses.dataclass(frozen=True)
class StudyData:
    """A results table as the view uses it."""

    folder: Path
    rows: tuple[dict[str, Any], ...]
    """One dict per point, ordered by the varied keys' values."""
    columns: tuple[str, ...]
    numeric: tuple[str, ...]
    """Columns that can be an axis (numbers; not flags or text)."""
    varied: tuple[str, ...]
    """The study's varied keys (columns), when the study file is known."""
    spec: StudyFile | None
    base: Base | None

    def values(self, column: str) -> np.ndarray:
        """One numeric column as floats (None → NaN)."""
        return np.array([np.nan if r[column] is None else float(r[column]) for r in self.rows], dtype=float)

    @classmethod
    def load(cls, folder: str | Path, *, study: str | Path | None = None) -> StudyData:
        """Read a results folder and its study file (given, or found beside it).

        Raises:
            StudyViewError: no such folder, no results in it, unreadable Parquet, or a study file
                that cannot be read or is not this folder's (one line).
        """
        path = Path(folder)
        if not path.is_dir():
            raise StudyViewError(f"{shown(path)}: no such results folder")
        try:
            table = read_results(path)
        except (OSError, pa.ArrowException) as exc:
            raise StudyViewError(f"{shown(path)}: cannot read the results: {_line(exc)}") from None
        if table.num_rows == 0:
            raise StudyViewError(f"{shown(path)}: holds no study results ({PREFIX}*.parquet files with rows)")
        spec = base = None
        study_path = Path(study) if study is not None else default_study_file(path)
        if study_path is not None:
            try:
                spec = load_study(study_path)
                base = study_base(spec)
            except (StudyFileError, LegFileError) as exc:
                raise StudyViewError(str(exc)) from None
            missing = [k for k in spec.vary if k not in table.column_names]
            if missing:
                raise StudyViewError(
                    f"{shown(study_path)} varies `{missing[0]}`, which {shown(path)} has no column of: "
                    "the results are another study's"
                )
        varied = tuple(spec.vary) if spec is not None else ()
        if varied:
            table = table.sort_by([(k, "ascending") for k in varied])
        numeric = tuple(f.name for f in table.schema if _numeric(f))
        return cls(
            folder=path,
            rows=tuple(table.to_pylist()),
            columns=tuple(table.column_names),
            numeric=numeric,
            varied=varied,
            spec=spec,
            base=base,
        )


def _line(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:300] or type(exc).__name__
