"""Showing a workspace: θ3 slices, θ3 colours and their legend, the cloud's outside, boundary
surfaces, PLY files."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from app.kinematics import Leg
from app.textfile import write_file
from app.workspace.result import Array, Workspace

if TYPE_CHECKING:
    import trimesh

DEFAULT_CMAP = "crameri:vik"
"""Diverging scientific colour map (pale at θ3 = 0): the points θ3 adds stand out."""


@dataclasses.dataclass(frozen=True)
class Legend:
    """What a viewer needs to draw the θ3 colour bar."""

    title: str
    values_rad: Array
    """(S,) θ3 at each colour sample, from −limit to +limit."""
    colours: npt.NDArray[np.uint8]
    """(S, 3) RGB of each sample."""
    tick_values_rad: Array
    """(T,) where the labelled ticks sit."""
    tick_labels: tuple[str, ...]
    """(T,) their labels, in degrees."""
    cmap: str


def slice_at(ws: Workspace, leg: Leg, theta3: float) -> Array:
    """The points of the free cloud reachable at this θ3 (rad): (K, 3) m.

    One vectorised IK over the cloud (a few ms for the default 1 mm cloud); every foot
    reachable at θ3 is in V_free, so nothing outside the cloud is missed.

    Example:
        >>> from app.workspace import compute
        >>> ws = compute(Leg(), step=2e-3)
        >>> len(slice_at(ws, Leg(), 0.0)) == int(ws.fixed.sum())
        True
    """
    if len(ws.points_free) == 0:
        return ws.points_free
    return ws.points_free[leg.ik(ws.points_free, float(theta3)).reachable]


def _colour_limit(theta3: Array, limit: float | None) -> float:
    if limit is None:
        limit = float(np.max(np.abs(theta3))) if len(theta3) else 0.0
    return max(float(limit), 1e-9)


def theta3_colours(
    theta3: npt.ArrayLike, *, limit: float | None = None, cmap: str = DEFAULT_CMAP
) -> npt.NDArray[np.uint8]:
    """RGB colours (N, 3) uint8 for θ3 values (rad), −limit..+limit across the colour map.

    `limit` defaults to the largest |θ3| given; pass the same to `legend`.

    Example:
        >>> theta3_colours([-1.0, 0.0, 1.0]).shape
        (3, 3)
    """
    from cmap import Colormap

    t = np.asarray(theta3, dtype=float).reshape(-1)
    lim = _colour_limit(t, limit)
    x = 0.5 + 0.5 * np.clip(t / lim, -1.0, 1.0)
    rgba = Colormap(cmap)(x)
    return np.round(np.asarray(rgba)[:, :3] * 255.0).astype(np.uint8)


def legend(limit: float, *, samples: int = 64, ticks: int = 5, cmap: str = DEFAULT_CMAP) -> Legend:
    """The colour bar for `theta3_colours(..., limit=limit)`: samples and degree labels.

    Example:
        >>> lg = legend(math.radians(40))
        >>> lg.tick_labels
        ('-40°', '-20°', '0°', '20°', '40°')
    """
    lim = max(float(limit), 1e-9)
    values = np.linspace(-lim, lim, samples)
    tick_values = np.linspace(-lim, lim, ticks)
    labels = tuple(f"{_plain(math.degrees(v))}°" for v in tick_values)
    return Legend(
        title="theta3 (leg-plane roll) reaching the point, nearest zero",
        values_rad=values,
        colours=theta3_colours(values, limit=lim, cmap=cmap),
        tick_values_rad=tick_values,
        tick_labels=labels,
        cmap=cmap,
    )


def _plain(deg: float) -> str:
    text = f"{deg:.0f}" if abs(deg) >= 10 or deg == round(deg) else f"{deg:.1f}"
    return "0" if text in ("-0", "-0.0") else text


def _dense(ws: Workspace, which: str) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    if which not in ("free", "fixed"):
        raise ValueError(f"which must be 'free' or 'fixed', got {which!r}")
    idx = ws.index_free if which == "free" else ws.index_free[ws.fixed]
    if len(idx) == 0:
        raise ValueError(f"the {which} workspace is empty")
    lo = idx.min(axis=0).astype(np.int64) - 1  # one empty layer around: closed surfaces
    vol = np.zeros(tuple(idx.max(axis=0) - lo + 2), dtype=bool)
    vol[tuple((idx - lo).T)] = True
    return vol, lo


def shell(ws: Workspace, *, which: Literal["free", "fixed"] = "free") -> npt.NDArray[np.bool_]:
    """Which points of the cloud (N,) lie on its outside: a grid neighbour (of six) is empty.

    These are the points a viewer sees of a dense cloud; the inside is hidden behind them.

    Example:
        >>> from app.workspace import compute
        >>> ws = compute(Leg(), step=2e-3)
        >>> outside = shell(ws)
        >>> bool(0 < outside.sum() < len(outside))
        True
    """
    vol, lo = _dense(ws, which)
    idx = (ws.index_free if which == "free" else ws.index_free[ws.fixed]).astype(np.int64) - lo
    out = np.zeros(len(idx), dtype=bool)
    for axis in range(3):
        for step in (-1, 1):
            n = idx.copy()
            n[:, axis] += step
            out |= ~vol[tuple(n.T)]
    return out


def boundary_mesh(ws: Workspace, *, which: Literal["free", "fixed"] = "free") -> trimesh.Trimesh:
    """A closed boundary surface of the free (or fixed) set by marching cubes (metres).

    The surface passes half-way between grid points in and out, so its enclosed volume is
    close to the counted volume.
    """
    import trimesh
    from skimage import measure

    vol, lo = _dense(ws, which)
    verts, faces, normals, _ = measure.marching_cubes(
        vol.astype(np.float32), level=0.5, spacing=(ws.step,) * 3
    )
    return trimesh.Trimesh(vertices=verts + lo * ws.step, faces=faces, vertex_normals=normals, process=False)


def ply_bytes(
    ws: Workspace,
    *,
    which: Literal["free", "fixed"] = "free",
    limit: float | None = None,
    cmap: str = DEFAULT_CMAP,
) -> bytes:
    """A cloud as a PLY point cloud (metres) with colours.

    "free" is coloured by the θ3 that reaches each point, "fixed" likewise (θ3 = 0 in the
    default reading).
    """
    import trimesh

    if which not in ("free", "fixed"):
        raise ValueError(f"which must be 'free' or 'fixed', got {which!r}")
    sel = np.ones(len(ws.points_free), dtype=bool) if which == "free" else ws.fixed
    points, theta3 = ws.points_free[sel], ws.theta3_free[sel]
    rgb = theta3_colours(theta3, limit=_colour_limit(ws.theta3_free, limit), cmap=cmap)
    rgba = np.concatenate([rgb, np.full((len(rgb), 1), 255, dtype=np.uint8)], axis=1)
    return trimesh.PointCloud(points, colors=rgba).export(file_type="ply")


def export_ply(
    ws: Workspace,
    path: str | Path,
    *,
    which: Literal["free", "fixed"] = "free",
    limit: float | None = None,
    cmap: str = DEFAULT_CMAP,
) -> Path:
    """`ply_bytes` written to `path`; returns the path. Raises `OSError` when it cannot be written."""
    data = ply_bytes(ws, which=which, limit=limit, cmap=cmap)
    out = Path(path)
    write_file(out, data)
    return out
