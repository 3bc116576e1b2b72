"""A finished point back from its results row: its leg, robot and walk, rebuilt by the study's code.

The results table holds a point's varied values (one column per varied key, named as in the
study file); its fixed values, scaling and base files are the study file's. `point_of` puts
them together exactly as a worker did (`app.study.measure`: `build(base, fixed + values,
scaling)`), so what a viewer shows is the leg that was measured.

Example:
    >>> from app.study.file import parse_study
    >>> spec = parse_study('measure = ["force"]\\n[vary]\\n"geometry.femur_mm" = [20, 30]')
    >>> point = point_of(spec, study_base(spec), {"geometry.femur_mm": 30.0, "force.neutral_n": 0.4})
    >>> point.leg.geometry.femur_mm
    30.0
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from app.study.file import StudyFile
from app.study.keys import Base, Point, build

__all__ = ["point_of", "study_base", "varied_values"]


def study_base(spec: StudyFile) -> Base:
    """The base leg and robot a study file names (the built-ins for those it does not).

    Raises:
        LegFileError: a base file that cannot be read or is invalid (one line).
    """
    return Base.from_files(
        None if spec.leg is None else spec.path(spec.leg),
        None if spec.robot is None else spec.path(spec.robot),
    )


def varied_values(spec: StudyFile, row: Mapping[str, Any]) -> dict[str, Any]:
    """The study's varied keys' values in a results row (the other columns left out).

    Raises:
        ValueError: the row lacks a varied key (the results are another study's).
    """
    missing = [k for k in spec.vary if k not in row]
    if missing:
        raise ValueError(f"the results have no column `{missing[0]}`: they are not of this study file")
    return {k: row[k] for k in spec.vary}


def point_of(spec: StudyFile, base: Base, row: Mapping[str, Any]) -> Point:
    """The point of a results row, built as its worker built it.

    Raises:
        ValueError: the row is not of this study file, or a value its files refuse (one line).
    """
    return build(base, {**spec.fixed, **varied_values(spec, row)}, scaling=spec.scaling)
