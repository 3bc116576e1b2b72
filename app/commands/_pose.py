"""Shared output of `antleg fk` and `antleg ik`: one pose, in millimetres, degrees and µs."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence

import numpy as np

from app.kinematics import Leg, Reason


def finite_numbers(values: Sequence[float], names: Sequence[str]) -> list[float]:
    """The values as floats, or a UsageError naming the first that is not finite."""
    from app.cli import UsageError

    for value, name in zip(values, names, strict=True):
        if not math.isfinite(value):
            raise UsageError(f"{name} must be a finite number, got {value}")
    return [float(v) for v in values]


def report(
    leg: Leg,
    inputs_rad: np.ndarray,
    *,
    reason: Reason,
    as_json: bool,
) -> int:
    """Print the pose of `inputs_rad`; raise UsageError (exit status 2) if it is not reachable."""
    ok = reason is Reason.OK
    if np.all(np.isfinite(inputs_rad)):
        st = leg.fk(inputs_rad)
        foot_mm = (st.foot * 1e3).tolist()
        theta3_deg = math.degrees(float(st.theta3))
        virtual_deg = np.degrees(st.virtual).tolist()
        pulses = leg.pulses_us(inputs_rad).tolist()
        inputs_deg = np.degrees(inputs_rad).tolist()
    else:
        foot_mm = theta3_deg = virtual_deg = pulses = inputs_deg = None
    record = {
        "foot_mm": foot_mm,
        "theta3_deg": theta3_deg,
        "virtual_deg": virtual_deg,
        "inputs_deg": inputs_deg,
        "pulses_us": pulses,
        "reachable": ok,
        "reason": reason.message,
    }
    if as_json:
        print(json.dumps(record))
    elif foot_mm is not None:
        assert virtual_deg is not None and inputs_deg is not None and pulses is not None
        print(f"foot        {_row(foot_mm, '.4f')}  mm")
        print(f"theta3      {theta3_deg:.4f}  deg")
        legend = "theta1 pitch, theta2 abduction, theta3 roll, theta4 knee"
        print(f"virtual     {_row(virtual_deg, '.4f')}  deg ({legend})")
        print(f"inputs      {_row(inputs_deg, '.4f')}  deg (channels 1..4)")
        print(f"pulses      {_row(pulses, '.1f')}  us")
        print(f"reachable   {'yes' if ok else 'no: ' + reason.message}")
    if not ok:
        from app.cli import UsageError

        raise UsageError(reason.message)
    return 0


def _row(values: Sequence[float], fmt: str) -> str:
    return "  ".join(f"{v:{fmt}}".rjust(10) for v in values)
