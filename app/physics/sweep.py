"""The paper's open question in the physics: how heavy a body, how weak a servo, still walks.

A robot *walks* a gait when it covers at least 90 % of the commanded travel without falling
(`Run.walks`), on every seed asked (each servo rests somewhere else in its dead band). Both
sweeps bisect on that test, a few runs each, from a bracket that is checked first, and report
the bracket with how many seeds walk at each end:

- `body_mass_limit`: the heaviest body (g) each gait carries walking;
- `torque_limit`: the weakest servo (the smallest `torque_nm` scale) that walks the robot.

Example:
    >>> round(bisect(lambda x: x < 0.3, 0.0, 1.0, steps=10), 2)
    0.3
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import msgspec

from app.hexapod.frames import BodyPose
from app.hexapod.gait import Gait
from app.hexapod.robot import Robot
from app.hexapod.walker import Velocity
from app.physics.mjcf import ModelOptions
from app.physics.walk import plan_walk, simulate

__all__ = ["SWEEP_STEPS", "SweepResult", "bisect", "body_mass_limit", "torque_limit", "with_body_mass"]

SWEEP_STEPS = 6
"""Bisection steps of a sweep: the bracket shrinks 64-fold."""
BODY_MASS_RANGE_G = (1.0, 400.0)
"""The bracket of the body-mass sweep."""
TORQUE_SCALE_RANGE = (0.05, 4.0)
"""The bracket of the torque sweep (times each servo's `torque_nm`), bisected on a log scale."""
SWEEP_CYCLES = 2.0
"""Gait cycles of each run in a sweep."""


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """The edge a sweep found: the last value that walks on every seed and the first that does not.

    A value *walks* when every seed walks it; the bracket says on how many seeds each end walked
    ("walks at 13.5 g on 3 of 3 seeds, fails at 19.7 g, where 1 of 3 walk").
    """

    gait: str
    walks_at: float | None
    """The limit (None: not even the easiest end of the bracket walks)."""
    fails_at: float | None
    """The nearest value that fails (None: the whole bracket walks)."""
    runs: int
    unit: str
    seeds: tuple[int, ...] = (0,)
    walks_on_at_fail: int | None = None
    """How many of the seeds still walk at `fails_at`."""

    def to_dict(self) -> dict:
        """JSON-ready."""
        out = dataclasses.asdict(self)
        out["seeds"] = list(self.seeds)
        return out

    def text(self) -> str:
        """The bracket in words."""
        n = len(self.seeds)
        if self.walks_at is None:
            return f"walks nowhere in the range: fails at {self.fails_at:.3g} {self.unit} ({self._fail_on()})"
        head = f"walks at {self.walks_at:.3g} {self.unit} on {n} of {n} seed{'s' if n > 1 else ''}"
        if self.fails_at is None:
            return head + ", the whole range"
        return f"{head}, fails at {self.fails_at:.3g} {self.unit} ({self._fail_on()})"

    def _fail_on(self) -> str:
        k = self.walks_on_at_fail or 0
        return f"{k} of {len(self.seeds)} seeds walk there"


def bisect(walks: Callable[[float], bool], good: float, bad: float, *, steps: int = SWEEP_STEPS) -> float:
    """The last value between `good` (walks) and `bad` (does not) that walks, after `steps` halvings."""
    for _ in range(steps):
        mid = 0.5 * (good + bad)
        if walks(mid):
            good = mid
        else:
            bad = mid
    return good


def with_body_mass(robot: Robot, mass_g: float) -> Robot:
    """The same robot with a body of `mass_g` grams (validated like the robot file's).

    Raises:
        ValueError: a mass outside the robot file's range (one line).
    """
    spec = robot.spec
    body = type(spec.body)(**{**msgspec.structs.asdict(spec.body), "mass_g": float(mass_g)})
    return Robot(msgspec.structs.replace(spec, body=body))


class _Seeded:
    """A value walks when every seed walks it; remembers on how many seeds each value walked."""

    def __init__(self, walk: Callable[[float, int], bool], seeds: tuple[int, ...]) -> None:
        self.walk = walk
        self.seeds = seeds
        self.runs = 0
        self.walking: dict[float, int] = {}

    def __call__(self, x: float) -> bool:
        ok = 0
        for seed in self.seeds:
            self.runs += 1
            ok += self.walk(x, seed)
        self.walking[x] = ok
        return ok == len(self.seeds)


def body_mass_limit(
    robot: Robot,
    gait: Gait,
    *,
    options: ModelOptions | None = None,
    steps: int = SWEEP_STEPS,
    seed: int = 0,
    seeds: tuple[int, ...] | None = None,
    velocity: Velocity | None = None,
    policy: str = "force",
    offset: BodyPose | None = None,
) -> SweepResult:
    """The heaviest body (g) with which `robot` walks `gait` on every seed (default: `seed` alone).

    `velocity`, `policy` and `offset` are `simulate`'s (a study's point walks its own command).
    """

    def walk(mass_g: float, s: int) -> bool:
        heavier = with_body_mass(robot, mass_g)
        run = simulate(
            heavier,
            gait,
            velocity=velocity,
            policy=policy,
            offset=offset,
            cycles=SWEEP_CYCLES,
            options=options,
            seed=s,
        )
        return run.walks

    walks = _Seeded(walk, seeds or (seed,))
    lo, hi = BODY_MASS_RANGE_G
    return _edge(gait.name, walks, lo, hi, steps=steps, unit="g")


def torque_limit(
    robot: Robot,
    gait: Gait,
    *,
    options: ModelOptions | None = None,
    steps: int = SWEEP_STEPS,
    seed: int = 0,
    seeds: tuple[int, ...] | None = None,
) -> SweepResult:
    """The smallest `torque_nm` scale with which `robot` walks `gait` on every seed (weak fails)."""
    opt = options or ModelOptions()
    plan = plan_walk(robot, gait, cycles=SWEEP_CYCLES, dt_s=opt.timestep_s)  # the same walk at every torque

    def walk(log_scale: float, s: int) -> bool:
        scaled = dataclasses.replace(opt, torque_scale=math.exp(log_scale))
        return simulate(robot, gait, cycles=SWEEP_CYCLES, options=scaled, seed=s, plan=plan).walks

    walks = _Seeded(walk, seeds or (seed,))
    lo, hi = (math.log(s) for s in TORQUE_SCALE_RANGE)
    # Strong walks: bisect from the strong end toward the weak one.
    edge = _edge(gait.name, walks, hi, lo, steps=steps, unit="x torque_nm")
    return dataclasses.replace(
        edge,
        walks_at=None if edge.walks_at is None else math.exp(edge.walks_at),
        fails_at=None if edge.fails_at is None else math.exp(edge.fails_at),
    )


def _edge(gait: str, walks: _Seeded, good: float, bad: float, *, steps: int, unit: str) -> SweepResult:
    """Bisect between `good` and `bad` after checking that they bracket the edge."""

    def result(walks_at: float | None, fails_at: float | None) -> SweepResult:
        on = None if fails_at is None else walks.walking.get(fails_at)
        return SweepResult(gait, walks_at, fails_at, walks.runs, unit, walks.seeds, on)

    if not walks(good):
        return result(None, good)
    if walks(bad):
        return result(bad, None)
    last_bad = bad

    def tracked(x: float) -> bool:
        nonlocal last_bad
        ok = walks(x)
        if not ok and abs(x - good) < abs(last_bad - good):
            last_bad = x
        return ok

    edge = bisect(tracked, good, bad, steps=steps)
    return result(edge, last_bad)
