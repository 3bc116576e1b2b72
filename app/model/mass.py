"""The leg's mass model: each link's mass, centre of mass and inertia, from its mesh.

Every link's mass is its mesh volume times one density, the density chosen so that the links
add up to the leg file's `mass_g` (the paper's leg: 18.9 g, servos included: the servos sit in
the `body` link, which is why it is the heaviest). A link's mesh is a union of overlapping
solids concatenated rather than merged, so an overlap counts twice: the distribution is an
estimate from the drawing, the total is exact by construction. Inertias are about each link's
centre of mass, in the link frame's axes, as URDF's `<inertial>` wants them.

`MassModel.com(inputs)` gives the whole leg's centre of mass for any pose in closed form: in
the neutral pose every link frame has the body frame's orientation, and in any pose each
moving link's frame is fixed by two unit vectors the kinematics already knows (a shaft by its
input angle, a distal arc by its revolute axis w and output direction d, the femur and coupler
by d1 and the leg-plane normal n, the crank and tibia by d2 and n).

Example:
    >>> from app.kinematics import Leg
    >>> model = mass_model(Leg())
    >>> round(model.total_kg * 1e3, 6), model.links["body"].mass_kg == max(
    ...     link.mass_kg for link in model.links.values())
    (18.9, True)
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import numpy.typing as npt

from app.kinematics import Leg, sfb
from app.model.meshes import Drawing, link_meshes, link_origins

__all__ = ["LinkInertia", "MassModel", "mass_model"]

Array = npt.NDArray[np.float64]


@dataclasses.dataclass(frozen=True, eq=False)
class LinkInertia:
    """One link's inertial properties in its own frame (SI)."""

    name: str
    mass_kg: float
    com: Array
    """(3,) centre of mass in the link frame (m)."""
    inertia: Array
    """(3, 3) inertia tensor about the centre of mass, link-frame axes (kg·m²)."""
    volume_m3: float


@dataclasses.dataclass(frozen=True, eq=False)
class MassModel:
    """Every link of one leg with its mass, and the whole leg's centre of mass in any pose."""

    leg: Leg
    links: dict[str, LinkInertia]
    density_kg_m3: float

    @property
    def total_kg(self) -> float:
        """The leg's mass: the sum over its links."""
        return sum(link.mass_kg for link in self.links.values())

    def scaled(self, mass_kg: float) -> MassModel:
        """The same distribution for a leg that weighs `mass_kg`."""
        k = mass_kg / self.total_kg
        links = {
            name: dataclasses.replace(link, mass_kg=link.mass_kg * k, inertia=link.inertia * k)
            for name, link in self.links.items()
        }
        return MassModel(self.leg, links, self.density_kg_m3 * k)

    @functools.cached_property
    def _terms(self) -> dict[str, Array]:
        """Mass-weighted link centres as coefficients of the vectors that carry each link."""
        dr = Drawing.of(self.leg)
        origins = link_origins(dr)
        lk = self.links

        def basis(name: str, a: Array, b: Array) -> Array:
            c = lk[name].com
            return lk[name].mass_kg * np.array([c @ a, c @ b, c @ np.cross(a, b)])

        # Distal arcs turn with (w, d): their branch's revolute axis and output direction.
        distal = np.array([basis(f"distal_{ch}", dr.axes[ch], dr.output(ch)) for ch in (1, 2, 4, 3)])
        # The femur and coupler turn with (d1, n), the crank and tibia with (d2, n); the coupler
        # sits at B2 = r·d2 and the tibia at B1 = L1·d1.
        links = np.array(
            [
                basis("femur", dr.d1, dr.normal) + basis("coupler", dr.d1, dr.normal),
                basis("crank", dr.d2, dr.normal) + basis("tibia", dr.d2, dr.normal),
            ]
        )
        links[0, 0] += lk["tibia"].mass_kg * float(np.linalg.norm(origins["tibia"]))
        links[1, 0] += lk["coupler"].mass_kg * float(np.linalg.norm(origins["coupler"]))
        shafts = np.array([lk[f"shaft_{ch}"].mass_kg * lk[f"shaft_{ch}"].com for ch in (1, 2, 3, 4)])
        # (branch a/b, five-bar F/C, 3): channels 1 = F a, 2 = F b, 4 = C a, 3 = C b.
        distal = distal.reshape(2, 2, 3).transpose(1, 0, 2)
        body = lk["body"].mass_kg * lk["body"].com
        return {"body": body, "shafts": shafts, "distal": distal, "links": links}

    @functools.cached_property
    def _fixed(self) -> Array:
        """(3,) the mass-weighted centres that no input moves: the body's, and the shafts' along
        their axes (e_y)."""
        t = self._terms
        return t["body"] + (0.0, float(t["shafts"][:, 1].sum()), 0.0)

    @functools.cached_property
    def _frames(self) -> Array:
        """(2, 3, 3) the frames of SFB-F and SFB-C, rows x_s, y_s, z_s in the leg frame."""
        return np.stack([self.leg.frame_f, self.leg.frame_c])

    def com(self, inputs: npt.ArrayLike) -> Array:
        """The whole leg's centre of mass (…, 3) in the leg frame (m) for inputs (…, 4) rad.

        Example:
            >>> from app.kinematics import Leg
            >>> model = mass_model(Leg())
            >>> np.allclose(model.com(np.zeros(4)), model.neutral_com())
            True
        """
        q = np.asarray(inputs, dtype=float)
        t = self._terms
        # Both five-bars at once, in their own frames (s = SFB-F, SFB-C; branches a, b).
        qa, qb = q[..., 0::3], q[..., 1:3]  # channels (1, 4) and (2, 3): views, no copies
        sigma, delta = 0.5 * (qa + qb), 0.5 * (qa - qb)
        z = sfb.SQRT3 * np.sin(delta)
        inv = 1.0 / np.sqrt(1.0 + z * z)
        # The arrays below are filled in place where `np.stack` would build them: the same
        # values, without its per-call cost on these small arrays.
        d = np.empty((*qa.shape, 3))  # (…, 2, 3)
        d[..., 0], d[..., 1], d[..., 2] = np.cos(sigma) * inv, np.sin(sigma) * inv, z * inv
        k = 0.5 * sfb.SQRT3
        # Each input's sine and cosine once: the revolute axes here, the shafts below.
        cq, sq = np.cos(q), np.sin(q)
        basis = np.empty((*q.shape[:-1], 2, 2, 3, 3))  # (…, branch, s, 3, 3)
        w = basis[..., 0, :]  # (…, branch, s, 3), filled where it is kept
        w[..., 0, :, 0], w[..., 0, :, 1] = -k * sq[..., 0::3], k * cq[..., 0::3]
        w[..., 1, :, 0], w[..., 1, :, 1] = k * sq[..., 1:3], -k * cq[..., 1:3]
        w[..., 2] = 0.5
        basis[..., 1, :] = d[..., None, :, :]
        _cross(w, d[..., None, :, :], out=basis[..., 2, :])
        # Into the leg frame: each five-bar's frame rows are its x, y, z axes.
        total = np.einsum("bsk,...bski,sij->...j", t["distal"], basis, self._frames)
        d_leg = np.einsum("...si,sij->...sj", d, self._frames)
        d1, d2 = d_leg[..., 0, :], d_leg[..., 1, :]
        n = _cross(d1, d2)
        norm = np.sqrt(np.einsum("...i,...i->...", n, n))[..., None]
        plane = norm > 1e-9
        if np.count_nonzero(plane) == plane.size:  # the common case: no fallback normal to build
            n = n / np.maximum(norm, 1e-300)
        else:
            # Straight or folded leg: the plane is undefined; any normal of d1 serves the estimate.
            n = np.where(plane, n / np.maximum(norm, 1e-300), _cross(d1, np.array([0.0, 1.0, 0.0])))
        nn = n[..., None, :]
        frames = np.empty((*d_leg.shape[:-1], 3, 3))
        frames[..., 0, :], frames[..., 1, :] = d_leg, nn
        _cross(d_leg, nn, out=frames[..., 2, :])
        total += np.einsum("kj,...kji->...i", t["links"], frames)
        # Shafts turn about e_y: Rot(e_y, q)·c = (c_x cos q + c_z sin q, c_y, −c_x sin q + c_z cos q).
        c = t["shafts"]
        total[..., 0] += cq @ c[:, 0] + sq @ c[:, 2]
        total[..., 2] += cq @ c[:, 2] - sq @ c[:, 0]
        total += self._fixed
        return total / self.total_kg

    def neutral_com(self) -> Array:
        """(3,) the leg's centre of mass in the neutral pose, straight from the link frames."""
        dr = Drawing.of(self.leg)
        origins = link_origins(dr)
        total = sum(
            link.mass_kg * (origins.get(name, np.zeros(3)) + link.com) for name, link in self.links.items()
        )
        return np.asarray(total) / self.total_kg


_CACHE: dict[str, MassModel] = {}
"""Models by leg-file digest: legs read from the same text share one model."""


def _cross(a: Array, b: Array, *, out: Array | None = None) -> Array:
    """a × b over the last axis (into `out` when given): numpy's `cross` costs several times
    more on small arrays."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    x = a1 * b2 - a2 * b1
    if out is None:
        out = np.empty((*x.shape, 3))  # the broadcast shape, without `np.broadcast_shapes`'s cost
    out[..., 0], out[..., 1], out[..., 2] = x, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    return out


def _build(leg: Leg) -> MassModel:
    parts = link_meshes(leg)
    volumes = {name: float(part.mesh.volume) for name, part in parts.items()}
    density = leg.spec.mass_g * 1e-3 / sum(volumes.values())
    links = {}
    for name, part in parts.items():
        mesh = part.mesh
        links[name] = LinkInertia(
            name=name,
            mass_kg=density * volumes[name],
            com=np.asarray(mesh.center_mass, dtype=float),
            # trimesh gives the inertia about the centre of mass for its own density (1 unless set).
            inertia=density / mesh.density * np.asarray(mesh.moment_inertia, dtype=float),
            volume_m3=volumes[name],
        )
    return MassModel(leg=leg, links=links, density_kg_m3=density)


def mass_model(leg: Leg) -> MassModel:
    """The mass model of `leg`, scaled to its leg file's `mass_g` (cached per leg file)."""
    key = leg.spec.digest
    if not key:
        return _build(leg)
    if key not in _CACHE:
        _CACHE[key] = _build(leg)
    return _CACHE[key]
