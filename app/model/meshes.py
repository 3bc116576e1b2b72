"""The leg's visual meshes, built from trimesh primitives in the neutral pose.

Every part is a closed solid (boxes, cylinders, annuli, revolved arcs, a sphere), so every link's
mesh, a union of such parts, is watertight. All drawing sizes are fractions of one unit, the
crank length r: the inner five-bar (SFB-C) must nest inside the crank's reach, the outer one
(SFB-F) just outside it, and the links are drawn as bars a fraction of r wide. Lengths of the
mechanism itself (femur, tibia, crank, neutral angles) come from the `Leg`.

Meshes are expressed in their link's frame. In the neutral pose every link frame has the body
frame's orientation and sits at A1, except the coupler (at B2), the tibia (at B1) and the frames
of the foot and the loop cuts; `link_origins` gives those offsets.

Example:
    >>> from app.kinematics import Leg
    >>> parts = link_meshes(Leg())
    >>> sorted(parts)[:3], all(p.mesh.is_watertight for p in parts.values())
    (['body', 'coupler', 'crank'], True)
"""

from __future__ import annotations

import dataclasses
import math

import msgspec
import numpy as np
import numpy.typing as npt
import trimesh

from app.kinematics import Leg

__all__ = [
    "COLOURS",
    "DRAWN_CRANK_M",
    "LINK_COLOURS",
    "Drawing",
    "LinkMesh",
    "Proportions",
    "link_meshes",
    "link_origins",
    "stl_bytes",
]

Array = npt.NDArray[np.float64]

COLOURS: dict[str, tuple[float, float, float, float]] = {
    "body": (0.60, 0.62, 0.66, 1.0),
    "sfb_f": (0.93, 0.55, 0.16, 1.0),
    "sfb_c": (0.20, 0.50, 0.88, 1.0),
    "leg": (0.22, 0.66, 0.42, 1.0),
}
"""One RGBA colour per subsystem: the body, each spherical five-bar and the leg's links."""

LINK_COLOURS: dict[str, str] = {
    "body": "body",
    **{
        f"{part}_{ch}": "sfb_f" if ch in (1, 2) else "sfb_c"
        for ch in (1, 2, 3, 4)
        for part in ("shaft", "distal")
    },
    **dict.fromkeys(("femur", "crank", "coupler", "tibia"), "leg"),
}
"""Every link that has a mesh → its subsystem's key in `COLOURS`."""

_ARC_STEP = math.radians(6.0)
"""Angular step of the revolved arcs: smooth enough at this size, small files."""
_SECTIONS = 16
"""Facets around every cylinder."""
DRAWN_CRANK_M = 0.006
"""The crank length every mesh is built at before it is scaled to its leg (the paper leg's: its
meshes are built as they are)."""


@dataclasses.dataclass(frozen=True, eq=False)
class LinkMesh:
    """One link's visual: its mesh in the link frame and the subsystem that colours it."""

    mesh: trimesh.Trimesh
    colour: str
    """A key of `COLOURS`."""


@dataclasses.dataclass(frozen=True)
class Proportions:
    """Drawing sizes (m), all fractions of the crank length `unit`."""

    unit: float

    def shell(self, k: int) -> float:
        """Radius of the k-th spherical shell about A1 (0..3 SFB-C, 5..8 SFB-F)."""
        # Spaced and sized to read at the app's opening zoom; SFB-C stays inside the crank
        # length (k ≤ 3 < 1 unit), SFB-F outside it.
        return self.unit * (0.4 + 0.16 * k)

    @property
    def shell_thickness(self) -> float:
        """Radial thickness of an arc."""
        return 0.09 * self.unit

    @property
    def shell_width(self) -> float:
        """Width of an arc, across its plane."""
        return 0.26 * self.unit

    def shaft(self, layer: int) -> tuple[float, float]:
        """Inner and outer radius of the layer-th coaxial shaft (0 = the central rod)."""
        return (0.0 if layer == 0 else self.unit * (0.03 + 0.06 * layer)), self.unit * (0.05 + 0.06 * layer)

    @property
    def pin(self) -> float:
        """Radius of a joint pin."""
        return 0.07 * self.unit

    @property
    def bar_width(self) -> float:
        """In-plane width of the femur, tibia, crank and coupler."""
        return 0.28 * self.unit

    @property
    def bar_thickness(self) -> float:
        """Thickness of those bars along the leg-plane normal."""
        return 0.16 * self.unit

    @property
    def layer(self) -> float:
        """Spacing of the parallelogram's layers along the leg-plane normal."""
        return 0.18 * self.unit


@dataclasses.dataclass(frozen=True, eq=False)
class Drawing:
    """The mechanism's neutral pose in the body frame (m), as the meshes and the URDF use it."""

    leg: Leg
    size: Proportions
    d1: Array
    """d1⁰, the femur direction."""
    d2: Array
    """d2⁰, the crank direction."""
    normal: Array
    """n⁰ = normalize(d1⁰ × d2⁰), the leg-plane normal and every parallelogram axis."""
    axes: dict[int, Array]
    """Channel → that branch's revolute axis w⁰ (unit, body frame)."""
    radii: dict[int, tuple[float, float]]
    """Channel → (proximal, distal) arc radius."""

    @classmethod
    def of(cls, leg: Leg) -> Drawing:
        """The drawing of one leg."""
        k, h = math.sqrt(3.0) / 2.0, 0.5
        size = Proportions(leg.crank)
        d1, d2 = leg.frame_f[0], leg.frame_c[0]
        normal = np.cross(d1, d2)
        normal /= np.linalg.norm(normal)
        # Channel map: SFB-F a = 1, b = 2; SFB-C a = 4, b = 3.
        axes = {
            1: leg.frame_f.T @ (0.0, k, h),
            2: leg.frame_f.T @ (0.0, -k, h),
            4: leg.frame_c.T @ (0.0, k, h),
            3: leg.frame_c.T @ (0.0, -k, h),
        }
        # Nested shells, inside out: SFB-C (proximal a, distal a, distal b, proximal b), a gap
        # for the crank, then SFB-F likewise. Each joint links neighbouring shells.
        s = size.shell
        radii = {4: (s(0), s(1)), 3: (s(3), s(2)), 1: (s(5), s(6)), 2: (s(8), s(7))}
        return cls(leg=leg, size=size, d1=d1, d2=d2, normal=normal, axes=axes, radii=radii)

    def output(self, channel: int) -> Array:
        """The neutral output direction of the five-bar that `channel` drives."""
        return self.d1 if channel in (1, 2) else self.d2

    @property
    def hub_radii(self) -> dict[str, tuple[float, float]]:
        """Radial extent of each output hub on its axis, from `femur` and `crank`."""
        t = self.size.shell_thickness
        return {
            "femur": (self.radii[1][1] - t, self.radii[2][1] + t),
            "crank": (self.radii[4][1] - t, self.radii[3][1] + t),
        }

    @property
    def housing(self) -> tuple[float, float]:
        """The gear housing's extent along +y."""
        y0 = self.radii[2][0] + 0.25 * self.size.unit
        return y0, y0 + self.size.unit


def link_origins(drawing: Drawing) -> dict[str, Array]:
    """Each link frame's origin in the neutral pose (body frame); absent links sit at A1."""
    leg = drawing.leg
    knee = leg.femur * drawing.d1
    return {"tibia": knee, "coupler": leg.crank * drawing.d2, "foot": knee - leg.tibia * drawing.d2}


def link_meshes(leg: Leg) -> dict[str, LinkMesh]:
    """Every link's visual mesh, in its link frame.

    Built at a crank of `DRAWN_CRANK_M` and scaled to the leg's own size: trimesh merges the
    vertices of a primitive that lie closer than its absolute tolerance (`trimesh.tol.merge`,
    1e-8 m), which at a crank of 3 mm or less breaks the thin arcs and shafts (open, partly
    inside out: negative volumes and inertias that violate the triangle inequality).
    """
    k = DRAWN_CRANK_M / leg.crank
    if k == 1.0:
        return _link_meshes(leg)
    g = leg.spec.geometry
    geometry = msgspec.structs.replace(
        g, femur_mm=g.femur_mm * k, tibia_mm=g.tibia_mm * k, crank_mm=g.crank_mm * k
    )
    drawn = _link_meshes(Leg(msgspec.structs.replace(leg.spec, geometry=geometry)))
    for part in drawn.values():
        part.mesh.apply_scale(1.0 / k)
    return drawn


def _link_meshes(leg: Leg) -> dict[str, LinkMesh]:
    dr = Drawing.of(leg)
    size = dr.size
    meshes: dict[str, trimesh.Trimesh] = {"body": _body(dr)}
    # Shafts get longer toward the centre: the rod (layer 0) drives the innermost shell.
    shaft_layer = {4: 0, 3: 1, 1: 2, 2: 3}
    for ch in (1, 2, 3, 4):
        meshes[f"shaft_{ch}"] = _shaft(dr, ch, shaft_layer[ch])
        meshes[f"distal_{ch}"] = _distal(dr, ch)

    n, lay = dr.normal, size.layer
    b1 = leg.femur * dr.d1
    b2 = leg.crank * dr.d2
    c2 = b1 + b2
    c1 = b1 - leg.tibia * dr.d2
    lo, hi = dr.hub_radii["femur"]
    femur = [
        _rod(lo * dr.d1, hi * dr.d1, 1.4 * size.pin),
        _bar(dr.radii[2][1] * dr.d1, b1, n, size),
        _boss(b1, n, size),
        _rod(b1, b1 - 1.5 * lay * n, size.pin),
    ]
    lo, hi = dr.hub_radii["crank"]
    crank = [
        _rod(lo * dr.d2, hi * dr.d2, 1.4 * size.pin),
        _bar(dr.radii[3][1] * dr.d2, b2, n, size),
        _boss(b2, n, size),
        _rod(b2, b2 + 1.5 * lay * n, size.pin),
    ]
    coupler = [
        _bar(b2 + lay * n, c2 + lay * n, n, size),
        _boss(b2 + lay * n, n, size),
        _boss(c2 + lay * n, n, size),
        _rod(c2 + 1.5 * lay * n, c2 - 1.5 * lay * n, size.pin),
    ]
    tibia = [
        _bar(c2 - lay * n, c1 - lay * n, n, size),
        _boss(c2 - lay * n, n, size),
        _boss(b1 - lay * n, n, size),
        trimesh.creation.icosphere(subdivisions=2, radius=0.25 * size.unit).apply_translation(c1),
    ]
    origins = link_origins(dr)
    for name, pieces in (("femur", femur), ("crank", crank), ("coupler", coupler), ("tibia", tibia)):
        mesh = trimesh.util.concatenate(pieces)
        if name in origins:
            mesh.apply_translation(-origins[name])
        meshes[name] = mesh
    return {name: LinkMesh(mesh, LINK_COLOURS[name]) for name, mesh in meshes.items()}


def stl_bytes(mesh: trimesh.Trimesh) -> bytes:
    """Binary STL: fixed 32-bit floats and an empty header, so the same mesh gives the same bytes."""
    return trimesh.exchange.stl.export_stl(mesh)


# ---------------------------------------------------------------------- the parts
def _body(dr: Drawing) -> trimesh.Trimesh:
    """The gear housing round the shafts and the four servo blocks behind it."""
    u = dr.size.unit
    y0, y1 = dr.housing
    housing = trimesh.creation.cylinder(radius=1.05 * u, segment=[[0, y0, 0], [0, y1, 0]], sections=24)
    servos = [
        trimesh.creation.box(
            extents=(0.9 * u, 2.2 * u, 0.9 * u),
            transform=trimesh.transformations.translation_matrix((sx * 0.5 * u, y1 + 1.1 * u, sz * 0.5 * u)),
        )
        for sx in (-1, 1)
        for sz in (-1, 1)
    ]
    return trimesh.util.concatenate([housing, *servos])


def _shaft(dr: Drawing, ch: int, layer: int) -> trimesh.Trimesh:
    """Input shaft `ch`: a coaxial tube from the housing to its pole, a horn, the 60° arc."""
    size = dr.size
    rho, _ = dr.radii[ch]
    r_in, r_out = size.shaft(layer)
    t = size.shell_thickness
    top = 0.5 * sum(dr.housing)
    tube = _tube(r_in, r_out, rho, top)
    horn_r = r_out + 0.08 * size.unit
    horn = _tube(r_in, horn_r, rho - 0.5 * t, rho + 0.5 * t)
    # The arc leaves the horn's rim and ends on the revolute axis w, 60° from the input axis.
    ey = np.array([0.0, 1.0, 0.0])
    w = dr.axes[ch]
    toward = w - ey * (w @ ey)
    start = math.asin(min(1.0, horn_r / rho))
    arc = _arc(rho, ey, toward / np.linalg.norm(toward), start, math.acos(float(w @ ey)), size)
    return trimesh.util.concatenate([tube, horn, arc])


def _distal(dr: Drawing, ch: int) -> trimesh.Trimesh:
    """Distal arc `ch`: 90° from w to the output axis, and the pin on w joining its shells."""
    size = dr.size
    w, d = dr.axes[ch], dr.output(ch)
    prox, dist = dr.radii[ch]
    t = size.shell_thickness
    arc = _arc(dist, w, d, 0.0, 0.5 * math.pi, size)
    pin = _rod((min(prox, dist) - t) * w, (max(prox, dist) + t) * w, size.pin)
    return trimesh.util.concatenate([arc, pin])


# ---------------------------------------------------------------------- primitives
def _arc(radius: float, a: Array, b: Array, start: float, end: float, size: Proportions) -> trimesh.Trimesh:
    """A bar bent along the great circle through unit a and b (b ⊥ a), from angle start to end."""
    t, wd = size.shell_thickness, size.shell_width
    r0, r1 = radius - 0.5 * t, radius + 0.5 * t
    profile = np.array([[r0, -0.5 * wd], [r1, -0.5 * wd], [r1, 0.5 * wd], [r0, 0.5 * wd], [r0, -0.5 * wd]])
    sweep = end - start
    mesh = trimesh.creation.revolve(
        profile, angle=sweep, cap=True, sections=max(2, math.ceil(sweep / _ARC_STEP))
    )
    # revolve sweeps from +x toward +y about +z: turn that onto (a, b, a × b), starting at `start`.
    frame = np.eye(4)
    frame[:3, :3] = np.column_stack([a, b, np.cross(a, b)])
    return mesh.apply_transform(frame @ trimesh.transformations.rotation_matrix(start, (0, 0, 1)))


def _rod(p: Array, q: Array, radius: float) -> trimesh.Trimesh:
    return trimesh.creation.cylinder(radius=radius, segment=np.stack([p, q]), sections=_SECTIONS)


def _tube(r_in: float, r_out: float, y0: float, y1: float) -> trimesh.Trimesh:
    """A tube (or a rod when r_in is 0) on the input axis between y0 and y1."""
    segment = [[0.0, y0, 0.0], [0.0, y1, 0.0]]
    if r_in <= 0.0:
        return trimesh.creation.cylinder(radius=r_out, segment=segment, sections=_SECTIONS)
    return trimesh.creation.annulus(r_min=r_in, r_max=r_out, segment=segment, sections=_SECTIONS)


def _bar(p: Array, q: Array, normal: Array, size: Proportions) -> trimesh.Trimesh:
    """A flat bar from p to q, its thin side along `normal`."""
    x = q - p
    length = float(np.linalg.norm(x))
    frame = np.eye(4)
    frame[:3, :3] = np.column_stack([x / length, np.cross(normal, x / length), normal])
    frame[:3, 3] = 0.5 * (p + q)
    return trimesh.creation.box(extents=(length, size.bar_width, size.bar_thickness), transform=frame)


def _boss(centre: Array, normal: Array, size: Proportions) -> trimesh.Trimesh:
    """A round end of a bar at a joint."""
    h = 0.5 * size.bar_thickness * normal
    # Wider than the bar, so that no corner of the bar falls on the rim (and merges with it).
    return _rod(centre - h, centre + h, 0.6 * size.bar_width)
