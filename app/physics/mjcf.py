"""The robot file as an MJCF model: six closed-loop legs on a free body, servos, feet, ground.

Every leg is written from the same tree as its URDF (`app.model.urdf.joint_tree`), the same
mass model (`app.model.mass`) and the same collision boxes, placed through its mount
(`p_body = position + Rz(yaw)·M·p_leg`). A mirrored leg's reflection cannot be a body
transform, so its points are reflected and its hinge axes become `det(R)·R·a`: the same joint
angles then move the mirrored leg as the mirror image of the leg file's leg, as the kinematics
assumes. Every body keeps the body frame's orientation in the neutral pose.

- **Loops**: each of a leg's three cuts is closed by `connect` constraints on the cut hinge's
  axis (`CONNECT_OFFSETS`), stiff enough for links of a fraction of a gram (`LOOP_SOLREF`,
  `LOOP_SOLIMP`; see docs/physics.md).
- **Servos**: a `position` actuator on each input shaft with the leg file's stiffness,
  `forcerange` ±`torque_nm`, critically damped, with `SHAFT_ARMATURE` as the rotor's inertia.
- **Sensors**: what a walk reads every tick, so a rollout records it in C: an `actuatorfrc`
  sensor per servo (in the servos' order: the saturation share), each foot site's position
  and the ground's net force on it (`contact`, `reduce="netforce"`, world frame), the position
  of both sites of every loop cut (the loop gap) and the count of the ground's contacts: the
  ones the feet do not account for are the belly's or a servo stack's (a fall).
- **Contact**: only the ground collides with the robot: a sphere of `FOOT_RADIUS` at each foot
  point, the belly box under the body and the servo stacks (their contact is a fall). The
  links' collision boxes are in the model (group 3) but out of contact.

Example:
    >>> from app.hexapod.robot import Robot
    >>> xml = mjcf_text(Robot.default())
    >>> xml.count("<connect "), xml.count("<position "), xml.count("<freejoint")
    (24, 24, 1)
"""

from __future__ import annotations

import dataclasses
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable

import numpy as np
import numpy.typing as npt

from app.hexapod.frames import rotation_rpy
from app.hexapod.robot import GRAVITY, Robot
from app.kinematics import Leg
from app.model.mass import MassModel
from app.model.meshes import Drawing
from app.model.urdf import CLOSURES, FOOT_LINK, ROOT_LINK, collision_boxes, joint_tree

__all__ = [
    "BELLY",
    "FOOT_RADIUS",
    "FRICTION",
    "FRICTION_RANGE",
    "GROUND_TOUCH",
    "LOOP_SOLIMP",
    "LOOP_SOLREF",
    "MIN_BODY_MASS_KG",
    "SHAFT_ARMATURE",
    "TORQUE_SCALE_RANGE",
    "ModelOptions",
    "mjcf_text",
    "name_of",
]

Array = npt.NDArray[np.float64]

LOOP_SOLREF = (0.001, 1.0)
"""Time constant (s) and damping ratio of the loop constraints: MuJoCo's default 0.02 s opens
the loops by millimetres under the 0.4 N a foot carries."""
LOOP_SOLIMP = (0.9999, 0.9999, 0.001)
"""Impedance of the loop constraints: nearly rigid at every gap."""
CONTACT_SOLREF = (0.002, 1.0)
"""Time constant (s) and damping ratio of the ground contact (twice the largest timestep)."""
CONTACT_SOLIMP = (0.95, 0.99, 0.0005)
"""Impedance of the ground contact: stiffening to 0.99 within half a millimetre."""
LOOP_AXIS_OFFSET = 0.003
"""Distance (m) between the parallelogram cut's two connect points along its hinge axis."""
CONNECT_OFFSETS = {"sfb_f": (0.0,), "sfb_c": (0.0,), "parallelogram": (0.0, LOOP_AXIS_OFFSET)}
"""Connect points of each cut along its axis. A five-bar's links all turn about the hip centre,
so one point off it on the output axis fixes that axis and leaves the cut hinge free (a second
point would only repeat it and slow the solver); the parallelogram's cut needs two."""
SHAFT_ARMATURE = 1e-6
"""Rotor inertia seen at each input shaft (kg·m²): a micro servo's motor through its gears; it
also keeps the stiff loops with their tiny link inertias stable at a 0.5 ms step."""
FOOT_RADIUS = 0.001
"""The foot's contact sphere (m), centred on the foot point."""
FRICTION = 1.0
"""Sliding friction of foot and ground (μ ≈ 1: a rubber-tipped foot on a table)."""
FRICTION_RANGE = (0.05, 5.0)
"""The sliding friction a model may take: from wet ice to a sticky rubber pad."""
TORQUE_SCALE_RANGE = (0.01, 100.0)
"""The factors `ModelOptions.torque_scale` may take."""
MIN_BODY_MASS_KG = 1e-6
"""The lightest body the model holds (1 mg): a lighter one (0 g, legs only) is simulated at this."""
BELLY = "belly"
"""The body's contact box: touching the ground with it is a fall."""
GROUND_TOUCH = "ground_touch"
"""The sensor counting every contact of the ground."""


@dataclasses.dataclass(frozen=True)
class ModelOptions:
    """The numbers of the model that the robot file does not hold."""

    timestep_s: float = 0.0005
    iterations: int = 100
    tolerance: float = 1e-10
    gravity: bool = True
    torque_scale: float = 1.0
    """Multiplies every servo's `torque_nm` (the torque sweep)."""
    friction: float = FRICTION
    """Sliding friction of foot and ground."""

    def check(self) -> None:
        """Raises ValueError (one line) for a torque scale or a friction outside its range."""
        for key, value, (lo, hi) in (
            ("torque_scale", self.torque_scale, TORQUE_SCALE_RANGE),
            ("friction", self.friction, FRICTION_RANGE),
        ):
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"`{key}` must be a finite number within {lo:g}..{hi:g}, got {value}")


def name_of(k: int, link: str) -> str:
    """The MJCF name of leg k's (0-based) link, joint or site: `leg1_femur`."""
    return f"leg{k + 1}_{link}"


def mjcf_text(robot: Robot, options: ModelOptions | None = None) -> str:
    """The MJCF document of `robot`, standing level at its height with all inputs at zero."""
    opt = options or ModelOptions()
    root = ET.Element("mujoco", model=_safe(robot.name))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(
        root,
        "option",
        timestep=_num(opt.timestep_s),
        integrator="implicitfast",
        solver="Newton",
        iterations=str(opt.iterations),
        tolerance=_num(opt.tolerance),
        gravity=_nums((0.0, 0.0, -GRAVITY if opt.gravity else 0.0)),
    )
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "equality", solref=_nums(LOOP_SOLREF), solimp=_nums(LOOP_SOLIMP))
    # The robot collides with the ground only: contype 0 never pairs two robot geoms. The
    # contact is stiff: the default 20 ms time constant lets a 20 g foot load sink 1.6 mm.
    ET.SubElement(
        default,
        "geom",
        contype="0",
        conaffinity="1",
        friction=f"{opt.friction:g} 0.005 0.0001",
        solref=_nums(CONTACT_SOLREF),
        solimp=_nums(CONTACT_SOLIMP),
    )
    # The links' boxes are the URDF's collision shapes, kept for inspection but out of contact:
    # a tilted tibia's box corner reaches below its foot, and the feet are what stand.
    link = ET.SubElement(default, "default", {"class": "link"})
    ET.SubElement(link, "geom", contype="0", conaffinity="0", group="3")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "geom", name="ground", type="plane", size="0 0 1", contype="1", conaffinity="1")
    body = ET.SubElement(world, "body", name=ROOT_LINK, pos=_nums((0.0, 0.0, robot.height + FOOT_RADIUS)))
    ET.SubElement(body, "freejoint", name=ROOT_LINK)
    centre, size = _belly(robot)
    # A body of 0 g (the robot file allows it: legs only) would be a free body without inertia,
    # which MuJoCo refuses; MIN_BODY_MASS_KG stands in for it, 1e-5 of the legs' own mass.
    mass = max(robot.body_mass_kg, MIN_BODY_MASS_KG)
    _inertial(body, mass, robot.body_com, _box_inertia(mass, size))
    ET.SubElement(body, "geom", name=BELLY, type="box", pos=_nums(centre), size=_nums(size / 2), mass="0")
    equality = ET.SubElement(root, "equality")
    actuators = ET.SubElement(root, "actuator")
    for k in range(6):
        _leg(body, equality, actuators, robot, k, opt)
    # What a tick's readings need, as sensor data: what `mujoco.rollout` records at every
    # physics step, so a walk is read from its rollout without stepping back into Python.
    sensors = ET.SubElement(root, "sensor")
    for k in range(6):
        for ch in (1, 2, 3, 4):
            name = name_of(k, f"input_{ch}")
            ET.SubElement(sensors, "actuatorfrc", name=f"{name}_torque", actuator=name)
    for k in range(6):
        foot = name_of(k, FOOT_LINK)
        ET.SubElement(sensors, "framepos", name=f"{foot}_pos", objtype="site", objname=foot)
        # How many contacts the foot has with the ground, and their net force on it (world frame).
        ET.SubElement(
            sensors,
            "contact",
            name=f"{foot}_force",
            geom1="ground",
            geom2=foot,
            data="found force",
            reduce="netforce",
        )
    for connect in equality:
        for side in ("site1", "site2"):
            site = connect.get(side, "")
            ET.SubElement(sensors, "framepos", name=f"{site}_pos", objtype="site", objname=site)
    # Every contact of the ground: besides the feet only the belly box and the servo stacks
    # collide with it, so contacts the feet do not account for are a fall.
    ET.SubElement(sensors, "contact", name=GROUND_TOUCH, geom1="ground", data="found")
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _leg(
    body: ET.Element, equality: ET.Element, actuators: ET.Element, robot: Robot, k: int, opt: ModelOptions
) -> None:
    leg: Leg = robot.legs[k]
    masses: MassModel = robot.mass_models[k]
    dr = Drawing.of(leg)
    rot = robot.mount_rotation[k]
    sign = float(np.sign(np.linalg.det(rot)))
    boxes = _boxes(leg)
    joints = joint_tree(leg, dr)
    base = ET.SubElement(body, "body", name=name_of(k, ROOT_LINK), pos=_nums(robot.mount_position[k]))
    elements = {ROOT_LINK: base}
    _link(base, k, ROOT_LINK, masses, boxes, rot)
    sites: dict[str, tuple[ET.Element, Array, Array]] = {}
    for j in joints:
        parent = elements[j.parent]
        offset = rot @ j.xyz
        if j.kind == "fixed":
            # Loop-cut frames and the foot become sites of the parent link.
            sites[j.child] = (parent, offset, rot @ _z_axis(j.rpy))
            continue
        child = ET.SubElement(parent, "body", name=name_of(k, j.child), pos=_nums(offset))
        assert j.axis is not None
        attrs = {"name": name_of(k, j.name), "type": "hinge", "axis": _nums(sign * (rot @ j.axis))}
        if j.name.startswith("input_"):
            attrs["armature"] = _num(SHAFT_ARMATURE)
        ET.SubElement(child, "joint", **attrs)
        _link(child, k, j.child, masses, boxes, rot)
        elements[j.child] = child
    parent, foot, _ = sites[FOOT_LINK]
    ET.SubElement(parent, "site", name=name_of(k, FOOT_LINK), pos=_nums(foot))
    foot_geom = {"name": name_of(k, "foot"), "type": "sphere", "size": _num(FOOT_RADIUS), "pos": _nums(foot)}
    ET.SubElement(parent, "geom", mass="0", **foot_geom)
    for loop in CLOSURES:
        offsets = CONNECT_OFFSETS[loop]
        for side in ("a", "b"):
            el, p, z = sites[f"{loop}_closure_{side}"]
            for i, s in enumerate(offsets):
                ET.SubElement(el, "site", name=name_of(k, f"{loop}_{side}{i}"), pos=_nums(p + s * z))
        for i in range(len(offsets)):
            ET.SubElement(
                equality,
                "connect",
                name=name_of(k, f"{loop}{i}"),
                site1=name_of(k, f"{loop}_a{i}"),
                site2=name_of(k, f"{loop}_b{i}"),
            )
    kp = leg.spec.servo.stiffness_nm_per_deg * 180.0 / math.pi
    for ch in (1, 2, 3, 4):
        torque = float(leg.torque[ch - 1]) * opt.torque_scale
        ET.SubElement(
            actuators,
            "position",
            name=name_of(k, f"input_{ch}"),
            joint=name_of(k, f"input_{ch}"),
            kp=_num(kp),
            dampratio="1",
            forcerange=_nums((-torque, torque)),
        )


def _link(
    el: ET.Element, k: int, name: str, masses: MassModel, boxes: dict[str, tuple[Array, Array]], rot: Array
) -> None:
    """A link's inertial and collision box, turned into the body's axes."""
    if name in masses.links:
        m = masses.links[name]
        _inertial(el, m.mass_kg, rot @ m.com, rot @ m.inertia @ rot.T)
    if name in boxes:
        centre, size = boxes[name]
        # A box symmetric about its centre: the reflection only moves its centre.
        half = np.abs(rot) @ (size / 2)
        attrs = {"name": name_of(k, name), "type": "box", "pos": _nums(rot @ centre), "size": _nums(half)}
        # The servo stack is part of the body: it touches the ground only in a fall.
        if name != ROOT_LINK:
            attrs["class"] = "link"
        ET.SubElement(el, "geom", mass="0", **attrs)


_BOXES: dict[str, dict[str, tuple[Array, Array]]] = {}
"""Collision boxes by leg-file digest: building the meshes is most of the model's cost."""


def _boxes(leg: Leg) -> dict[str, tuple[Array, Array]]:
    key = leg.spec.digest
    if not key:
        return collision_boxes(leg)
    if key not in _BOXES:
        _BOXES[key] = collision_boxes(leg)
    return _BOXES[key]


def _belly(robot: Robot) -> tuple[Array, Array]:
    """The body's box: over the mounts in x and y, as deep as the servo stacks in z."""
    xy = robot.mount_position[:, :2]
    lo_z = hi_z = 0.0
    for leg in robot.legs:
        centre, size = _boxes(leg)[ROOT_LINK]
        lo_z = min(lo_z, float(centre[2] - size[2] / 2))
        hi_z = max(hi_z, float(centre[2] + size[2] / 2))
    lo = np.array([*xy.min(axis=0), lo_z])
    hi = np.array([*xy.max(axis=0), hi_z])
    return 0.5 * (lo + hi), np.maximum(hi - lo, 1e-4)


def _box_inertia(mass: float, size: Array) -> Array:
    """A solid box's inertia about its centre (the robot file gives the body's mass, not its shape)."""
    x, y, z = size**2
    return mass / 12.0 * np.diag([y + z, x + z, x + y])


def _inertial(el: ET.Element, mass: float, com: Array, inertia: Array) -> None:
    """The inertial as principal moments and their axes.

    Diagonalised here, not by MuJoCo from `fullinertia`: its eigen solver stops at an absolute
    1e-15 kg·m², which turns the principal moments of a link a tenth of the paper's size
    (1e-16 kg·m² and less) negative.
    """
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0.0:
        axes[:, 0] = -axes[:, 0]  # a rotation, not a reflection
    ET.SubElement(
        el,
        "inertial",
        pos=_nums(com),
        mass=_num(max(mass, 1e-9)),
        diaginertia=_nums(moments),
        quat=_nums(_quaternion(axes)),
    )


def _quaternion(rot: Array) -> Array:
    """(w, x, y, z) of a rotation matrix (Shepperd's method: stable for every rotation)."""
    m = rot
    trace = float(np.trace(m))
    diag = (trace, float(m[0, 0]), float(m[1, 1]), float(m[2, 2]))
    k = int(np.argmax(diag))
    if k == 0:
        w = 0.5 * math.sqrt(1.0 + trace)
        q = (w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w))
    elif k == 1:
        x = 0.5 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / (4 * x), x, (m[0, 1] + m[1, 0]) / (4 * x), (m[0, 2] + m[2, 0]) / (4 * x))
    elif k == 2:
        y = 0.5 * math.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / (4 * y), (m[0, 1] + m[1, 0]) / (4 * y), y, (m[1, 2] + m[2, 1]) / (4 * y))
    else:
        z = 0.5 * math.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        q = ((m[1, 0] - m[0, 1]) / (4 * z), (m[0, 2] + m[2, 0]) / (4 * z), (m[1, 2] + m[2, 1]) / (4 * z), z)
    return np.asarray(q, dtype=float)


def _z_axis(rpy: tuple[float, float, float]) -> Array:
    """The z axis of a frame turned by URDF roll, pitch, yaw."""
    return rotation_rpy(*rpy)[:, 2]


def _safe(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_ " else "_" for c in text)


def _num(x: float) -> str:
    return f"{float(x):.12g}"


def _nums(values: Iterable[float]) -> str:
    return " ".join(_num(v) for v in values)
