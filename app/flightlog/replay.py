"""A logged single-leg run's commanded inputs as a trajectory, checked like a trajectory CSV.

The ticks (`/antleg/tick`) are the truth: their inputs at the times they were logged (the run's
clock, from the first tick). As with a CSV, the pulses logged beside them must be what this
leg's calibration makes of the inputs: a log of another leg, or of another robot, is refused
rather than replayed. Reach is checked by the caller, as for every trajectory.
"""

from __future__ import annotations

import os

import numpy as np

from app.demos import Trajectory, from_inputs
from app.demos.sampling import MAX_SAMPLES
from app.flightlog.reader import read_log
from app.flightlog.robot import LogError
from app.flightlog.schemas import Topics
from app.kinematics import Leg
from app.textfile import shown

__all__ = ["PULSE_TOLERANCE_US", "read_replay"]

PULSE_TOLERANCE_US = 0.01
"""How far a logged pulse may be from what this leg's calibration gives (the CSV's tolerance)."""


def read_replay(path: str | os.PathLike[str], leg: Leg) -> Trajectory:
    """The commanded inputs of the run logged in `path`, for `leg`.

    Raises:
        LogError: unreadable, not a flight log, a log of another robot or another leg's
            calibration, or no ticks (one line naming the file).
    """
    name = shown(path)
    log = read_log(path)
    run = log.metadata["antleg.run"]
    if run.get("kind") != "leg" or run.get("legs") != "1":
        raise LogError(
            f"{name}: a log of {run.get('kind', '?')} {run.get('robot', '?')!r} with {run.get('legs', '?')} "
            "legs: antleg play replays a single leg's run"
        )
    ticks = log.topic(Topics.TICK, "antleg_msgs/msg/Tick")
    if not ticks:
        if "antleg_msgs/msg/Tick" in log.foreign_schemas:
            raise LogError(f"{name}: its tick schema is not the one antleg writes: nothing to replay")
        cut = "" if log.complete else f" (the log is cut short: {log.cut_reason})"
        raise LogError(f"{name}: no ticks logged: nothing to replay{cut}")
    if len(ticks) > MAX_SAMPLES:
        raise LogError(
            f"{name}: {len(ticks)} ticks, more than the {MAX_SAMPLES} samples a trajectory may have"
        )
    times, inputs, pulses = [], [], []
    for m in ticks:
        t = (m.log_time_ns - ticks[0].log_time_ns) / 1e9
        if times and not t > times[-1]:
            continue  # two ticks on one clock reading: the later one is kept by the next
        q, p = m.message.inputs_deg, m.message.pulse_us
        # (The reader decodes a tick only under antleg's own schema: these are lists of floats.)
        if len(q) != 4 or len(p) != 4 or not (np.all(np.isfinite(q)) and np.all(np.isfinite(p))):
            raise LogError(
                f"{name}: tick {m.message.index} does not hold one leg's four finite inputs and pulses"
            )
        times.append(t)
        inputs.append(q)
        pulses.append(p)
    q_rad = np.radians(np.array(inputs, dtype=float))
    with np.errstate(all="ignore"):
        expected = leg.pulses_us(q_rad)
    off = np.abs(np.array(pulses, dtype=float) - expected) > PULSE_TOLERANCE_US
    if off.any():
        i, ch = (int(v) for v in np.argwhere(off)[0])
        raise LogError(
            f"{name}: tick {i}: pulse {ch + 1} {pulses[i][ch]:.3f} us does not match the inputs under this "
            f"leg's calibration ({expected[i, ch]:.3f} expected): the log is of another leg file"
        )
    return from_inputs(leg, np.array(times), q_rad, name=os.fspath(path))
