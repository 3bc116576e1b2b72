"""The keys a study may vary, their own ranges, and a point's leg file, robot file and walk.

A point is a dict `key -> value`. Its keys name what they change as the files name it:

- a leg-file key: `geometry.femur_mm` … `geometry.knee_neutral_deg`, `limits.stroke_deg`,
  `limits.torque_nm`, `limits.slew_us_per_s`, `servo.stiffness_nm_per_deg`,
  `servo.top_speed_deg_s`, `servo.deadband_us`, `mass_g` (the leg's);
- a robot-file key: `body.mass_g`, `body.length_mm`, `stance.height_mm`, `stance.foot_x_mm` and
  `stance.foot_y_mm` (the two numbers of `stance.foot_mm`), `mounts.scale` (every leg's
  `position_mm` times this);
- a walk setting by its `--set` name (`stride_mm`, `period_s`, `vx_mm_s`, … ; `SETTINGS`);
- `gait`, `policy` (θ3), `torque_scale`, `friction`, `seed`;
- `scale`: every length of leg, robot and gait times one factor, the leg's and body's masses
  times `scale ** mass_exponent` and every servo's torque (and stiffness) times
  `scale ** torque_exponent` — both exponents stated in the study file (`Scaling`).

`build` makes a point's files the way a person would write them: the base file's TOML table
with the point's values put in, written out as TOML and read back by the leg and robot files'
own parsers, so every check those files have applies to every point.

Example:
    >>> base = Base.default()
    >>> p = build(base, {"geometry.femur_mm": 30.0, "body.mass_g": 12.0, "stride_mm": 10.0})
    >>> p.leg.geometry.femur_mm, p.robot.body_mass_kg, p.walk.gait.stride_mm
    (30.0, 0.012, 10.0)
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import tomlkit

from app.hexapod.gait import GAITS
from app.hexapod.robot import Robot
from app.hexapod.robotfile import RobotFile, Stance, default_robot_path, load_robot, parse_robot, with_leg
from app.hexapod.settings import SETTINGS, Walk, apply_settings
from app.hexapod.theta3 import POLICIES
from app.kinematics import Leg
from app.legfile import MAX_BYTES, RANGES, LegFile, LegFileError, default_leg_path, parse_leg
from app.physics.mjcf import FRICTION_RANGE, TORQUE_SCALE_RANGE, ModelOptions
from app.textfile import TextFileError, read_text, shown

__all__ = [
    "CHOICE_KEYS",
    "LEG_KEYS",
    "NUMBER_KEYS",
    "ROBOT_KEYS",
    "Base",
    "Point",
    "Scaling",
    "build",
    "key_range",
]

LEG_KEYS = (
    "geometry.femur_mm",
    "geometry.tibia_mm",
    "geometry.crank_mm",
    "geometry.femur_neutral_deg",
    "geometry.knee_neutral_deg",
    "limits.stroke_deg",
    "limits.torque_nm",
    "limits.slew_us_per_s",
    "servo.stiffness_nm_per_deg",
    "servo.top_speed_deg_s",
    "servo.deadband_us",
    "mass_g",
)
"""Leg-file keys (as the leg file names them); each one's own range is the leg file's `RANGES`."""

ROBOT_KEYS: dict[str, tuple[float, float]] = {
    "body.mass_g": (0.0, 1e5),
    "body.length_mm": (1e-3, 1000.0),
    "stance.height_mm": (1e-3, 1000.0),
    "stance.foot_x_mm": (-1000.0, 1000.0),
    "stance.foot_y_mm": (-1000.0, 1000.0),
    "mounts.scale": (0.05, 20.0),
}
"""Robot-file keys and the range a study may ask of them (the robot file checks each point too)."""

OPTION_KEYS: dict[str, tuple[float, float]] = {
    "torque_scale": TORQUE_SCALE_RANGE,
    "friction": FRICTION_RANGE,
    "scale": (0.05, 20.0),
    "seed": (0, 2**63 - 1),
}
"""The physics' own options, the size factor and the seed."""

CHOICE_KEYS: dict[str, tuple[str, ...]] = {"gait": tuple(GAITS), "policy": POLICIES}
"""Keys whose values are names."""

NUMBER_KEYS: tuple[str, ...] = (*LEG_KEYS, *ROBOT_KEYS, *SETTINGS, *OPTION_KEYS)
"""Every numeric key, in the order the help lists them."""

_LENGTHS = ("geometry.femur_mm", "geometry.tibia_mm", "geometry.crank_mm")
_SCALED_SETTINGS = ("stride_mm", "step_height_mm")
"""The gait's lengths: with `scale`, their defaults are the gait's own times the factor."""


def key_range(key: str) -> tuple[float, float] | None:
    """A numeric key's own range (inclusive), or None for an unknown key or a name key.

    Example:
        >>> key_range("geometry.femur_mm"), key_range("stride_mm"), key_range("nope")
        ((0.1, 10000.0), (0.0, 100.0), None)
    """
    if key in LEG_KEYS:
        lo, hi, _ = RANGES[key.rpartition(".")[2]]
        return (lo, hi)
    if key in ROBOT_KEYS:
        return ROBOT_KEYS[key]
    if key in SETTINGS:
        lo, hi, _ = SETTINGS[key]
        return (lo, hi)
    if key in OPTION_KEYS:
        lo, hi = OPTION_KEYS[key]
        return (float(lo), float(hi))
    return None


class Scaling(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """How mass and torque follow the size factor `scale`: stated in the study file, not assumed."""

    mass_exponent: float
    """Masses times scale ** this (3: the same materials, every dimension scaled)."""
    torque_exponent: float
    """Servo torque and stiffness times scale ** this (3: torque grows with the motor's volume)."""

    def __post_init__(self) -> None:
        for key in ("mass_exponent", "torque_exponent"):
            value = getattr(self, key)
            if not (math.isfinite(value) and -6.0 <= value <= 6.0):
                raise ValueError(f"`{key}` must be a finite number within -6..6, got {value}")


@dataclasses.dataclass(frozen=True)
class Base:
    """What every point starts from: the leg and robot files' text (plain data a worker can take)."""

    leg_text: str
    leg_source: str
    robot_text: str
    robot_source: str

    @classmethod
    def default(cls) -> Base:
        """The built-in leg and robot."""
        return cls.from_files(None, None)

    @classmethod
    def from_files(cls, leg: Path | None, robot: Path | None) -> Base:
        """The base of a study: `leg` (every leg of the robot) and `robot`; None: the built-ins.

        With no `leg` the robot's own shared leg file is the base leg.

        Raises:
            LegFileError: a file that cannot be read or is invalid (one line); a robot whose
                legs have leg files of their own (a study varies one leg for all six).
        """
        robot_path = default_robot_path() if robot is None else robot
        robot_spec = load_robot(robot_path)
        own = [m for m in robot_spec.leg if m.leg_file is not None]
        if own:
            raise LegFileError(
                f"{robot_spec.source}: [leg] leg_file: a study builds all six legs from one leg file; "
                "give it as the robot's shared leg_file or as the study's `leg`"
            )
        if leg is None:
            shared = robot_spec.legs[0]
            leg_path = Path(shared.source) if robot_spec.leg_file is not None else default_leg_path()
        else:
            leg_path = leg
        leg_text = _read(leg_path)
        parse_leg(leg_text, source=str(leg_path))  # the leg file's own checks, once, with its name
        return cls(
            leg_text=leg_text,
            leg_source=str(leg_path),
            robot_text=_read(robot_path),
            robot_source=str(robot_path),
        )


def _read(path: Path) -> str:
    try:
        return read_text(path, limit_bytes=MAX_BYTES)
    except TextFileError as exc:
        raise LegFileError(f"{shown(path)}: cannot read: {exc}") from None


@dataclasses.dataclass(frozen=True)
class Point:
    """One point built: its leg file, robot, walk and physics options."""

    leg: LegFile
    robot: Robot
    walk: Walk
    policy: str
    options: ModelOptions
    seed: int


def build(base: Base, values: Mapping[str, Any], *, scaling: Scaling | None = None) -> Point:
    """A point's leg file, robot and walk, each checked by its own file's or setting's rules.

    Raises:
        ValueError: a value a file or a setting refuses (one line naming the key).
    """
    unknown = [k for k in values if k not in NUMBER_KEYS and k not in CHOICE_KEYS]
    if unknown:
        raise ValueError(f"unknown key `{unknown[0]}`")
    scale = float(values.get("scale", 1.0))
    if "scale" in values and scaling is None:
        raise ValueError("`scale` needs [scaling] mass_exponent and torque_exponent in the study file")
    mass_k = scale ** (scaling.mass_exponent if scaling else 0.0)
    torque_k = scale ** (scaling.torque_exponent if scaling else 0.0)

    leg_raw = tomllib.loads(base.leg_text)
    if scale != 1.0:
        _scale_leg(leg_raw, base, scale=scale, mass_k=mass_k, torque_k=torque_k)
    for key in LEG_KEYS:
        if key in values:
            _put(leg_raw, key, float(values[key]))
    leg = parse_leg(tomlkit.dumps(leg_raw), source=f"{base.leg_source} (this point)")

    robot_raw = tomllib.loads(base.robot_text)
    # The leg comes from the point: the robot file's leg_file is the base leg, already read.
    robot_raw.pop("leg_file", None)
    if scale != 1.0:
        _scale_robot(robot_raw, scale=scale, mass_k=mass_k)
    for key in ROBOT_KEYS:
        if key in values:
            _put_robot(robot_raw, key, float(values[key]))
    source = f"{base.robot_source} (this point)"
    robot_spec = parse_robot(tomlkit.dumps(robot_raw), source=source, base=Path(base.robot_source).parent)
    robot = Robot(with_leg(robot_spec, leg))

    gait = GAITS[str(values.get("gait", "tripod"))]
    sets = {k: float(values[k]) for k in SETTINGS if k in values}
    if scale != 1.0:
        for k in _SCALED_SETTINGS:
            sets.setdefault(k, getattr(gait, k) * scale)
    walk = apply_settings(robot, gait, sets)
    policy = str(values.get("policy", "force"))
    if policy not in POLICIES:
        raise ValueError(f"`policy` must be one of {', '.join(POLICIES)}, got {policy!r}")
    options = ModelOptions(
        torque_scale=float(values.get("torque_scale", 1.0)),
        friction=float(values.get("friction", ModelOptions.friction)),
    )
    options.check()
    seed = int(values.get("seed", 0))
    if not 0 <= seed < 2**63:
        raise ValueError(f"`seed` must be within 0..2**63-1, got {seed}")
    return Point(leg=leg, robot=robot, walk=walk, policy=policy, options=options, seed=seed)


def _put(raw: dict[str, Any], key: str, value: float) -> None:
    node = raw
    *path, last = key.split(".")
    for part in path:
        node = node.setdefault(part, {})
    node[last] = value


def _scale_leg(raw: dict[str, Any], base: Base, *, scale: float, mass_k: float, torque_k: float) -> None:
    """Lengths times `scale`, the mass times `mass_k`, torque and stiffness times `torque_k`."""
    spec = parse_leg(base.leg_text, source=base.leg_source)
    for key in _LENGTHS:
        _put(raw, key, getattr(spec.geometry, key.rpartition(".")[2]) * scale)
    _put(raw, "mass_g", spec.mass_g * mass_k)
    # The torque the leg file gives, or the one the kinematics derives when it gives none.
    torques = np.asarray(Leg(spec).torque, dtype=float) * torque_k
    raw.setdefault("limits", {})["torque_nm"] = [float(t) for t in torques]
    _put(raw, "servo.stiffness_nm_per_deg", spec.servo.stiffness_nm_per_deg * torque_k)


def _scale_robot(raw: dict[str, Any], *, scale: float, mass_k: float) -> None:
    spec = msgspec.convert({k: v for k, v in raw.items() if k != "leg_file"}, RobotFile)
    body = raw.setdefault("body", {})
    body["mass_g"] = spec.body.mass_g * mass_k
    body["com_mm"] = [c * scale for c in spec.body.com_mm]
    if spec.body.length_mm is not None:
        body["length_mm"] = spec.body.length_mm * scale
    stance = raw.setdefault("stance", {})
    stance["height_mm"] = spec.stance.height_mm * scale
    stance["foot_mm"] = [c * scale for c in spec.stance.foot_mm]
    for table, mount in zip(raw.get("leg", []), spec.leg, strict=True):
        table["position_mm"] = [c * scale for c in mount.position_mm]
        if mount.mass_g is not None:
            table["mass_g"] = mount.mass_g * mass_k
        if mount.stance_foot_mm is not None:
            table["stance_foot_mm"] = [c * scale for c in mount.stance_foot_mm]


def _put_robot(raw: dict[str, Any], key: str, value: float) -> None:
    if key == "mounts.scale":
        for table in raw.get("leg", []):
            table["position_mm"] = [c * value for c in table.get("position_mm", [0.0, 0.0, 0.0])]
        return
    if key in ("stance.foot_x_mm", "stance.foot_y_mm"):
        stance = raw.setdefault("stance", {})
        foot = list(stance.get("foot_mm", Stance().foot_mm))
        foot[0 if key == "stance.foot_x_mm" else 1] = value
        stance["foot_mm"] = foot
        return
    _put(raw, key, value)
