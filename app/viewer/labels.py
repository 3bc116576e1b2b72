"""Where the scene's labels go on screen: a ring round the leg, one slot per label, none touching.

Pure numpy. The anchors (a shaft point, a joint) are projected through the tab's camera; each
label then sits on a circle round the middle of the anchors' screen box, at the end of a leader
from its anchor. The slots are spaced evenly round the circle, and each label takes the slot that
makes the leaders' total length least (so no two leaders cross). The circle is wide enough that
neighbouring slots are more than two label half-diagonals apart, so no two label boxes can meet,
whatever the pose or view.

Example:
    >>> anchors = np.array([[100.0, 100.0], [101.0, 100.0], [100.0, 101.0]])
    >>> at = place(anchors, np.full((3, 2), [40.0, 17.0]))
    >>> bool(np.min(np.linalg.norm(at[:, None] - at[None], axis=-1) + 1e9 * np.eye(3)) > 43.0)
    True
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from app.kinematics import Leg
from app.kinematics.channels import channel_tag
from app.model.meshes import Drawing

__all__ = [
    "CHANNELS",
    "FONT_PX",
    "JOINTS",
    "NARROW_PX",
    "anchors",
    "box_size",
    "channel_point",
    "place",
    "project",
    "texts",
    "unproject",
]

FONT_PX = 12.0
"""viser's label font size (CSS px); a line is 1.2 of it, padded by a fifth of a line."""
CHAR_PX = 0.62 * FONT_PX
"""A generous mean advance of a character in viser's sans-serif label font."""
GAP_PX = 4.0
"""The least clear space between two labels' boxes."""
OUT_PX = 18.0
"""How far outside the farthest anchor the ring runs."""
NARROW_PX = 600.0
"""A canvas narrower than this (CSS px, a phone's) labels the channels by name alone: with the
hints, the ring of nine labels (joint labels on) is about 420 px across, wider than the screen."""

Array = npt.NDArray[np.float64]


def box_size(text: str) -> tuple[float, float]:
    """A label's box (width, height) in CSS px at viser's font size (a little larger than drawn)."""
    line = 1.2 * FONT_PX
    pad = 0.2 * line
    return (CHAR_PX * len(text) + 2.0 * pad, line + pad)


def _basis(position: npt.ArrayLike, look_at: npt.ArrayLike, up: npt.ArrayLike) -> tuple[Array, Array, Array]:
    eye, at = np.asarray(position, dtype=float), np.asarray(look_at, dtype=float)
    forward = (at - eye) / np.linalg.norm(at - eye)
    right = np.cross(forward, np.asarray(up, dtype=float))
    n = float(np.linalg.norm(right))
    right = (
        right / n
        if n > 1e-9
        else np.cross(forward, (0.0, 1.0, 0.0)) / np.linalg.norm(np.cross(forward, (0.0, 1.0, 0.0)))
    )
    return forward, right, np.cross(right, forward)


def project(
    points: npt.ArrayLike,
    *,
    position: npt.ArrayLike,
    look_at: npt.ArrayLike,
    up: npt.ArrayLike = (0.0, 0.0, 1.0),
    fov: float,
    width_px: float,
    height_px: float,
) -> tuple[Array, Array]:
    """Screen points (N, 2) px (x right, y down, origin top left) and depths (N,) of world points (N, 3)
    seen by a perspective camera of vertical field of view `fov` (rad).

    Example:
        >>> px, depth = project([[0, 0, 0]], position=(0, -10, 0), look_at=(0, 0, 0), fov=1.0,
        ...                     width_px=200, height_px=100)
        >>> px.tolist(), depth.tolist()
        ([[100.0, 50.0]], [10.0])
    """
    eye = np.asarray(position, dtype=float)
    forward, right, upv = _basis(position, look_at, up)
    rel = np.asarray(points, dtype=float).reshape(-1, 3) - eye
    depth = rel @ forward
    f = 0.5 * height_px / math.tan(0.5 * fov)
    x = 0.5 * width_px + f * (rel @ right) / depth
    y = 0.5 * height_px - f * (rel @ upv) / depth
    return np.stack([x, y], axis=1), depth


def unproject(
    px: npt.ArrayLike,
    depth: npt.ArrayLike,
    *,
    position: npt.ArrayLike,
    look_at: npt.ArrayLike,
    up: npt.ArrayLike = (0.0, 0.0, 1.0),
    fov: float,
    width_px: float,
    height_px: float,
) -> Array:
    """World points (N, 3) at `depth` along the camera's axis that project onto screen points (N, 2)."""
    eye = np.asarray(position, dtype=float)
    forward, right, upv = _basis(position, look_at, up)
    p = np.asarray(px, dtype=float).reshape(-1, 2)
    d = np.asarray(depth, dtype=float).reshape(-1, 1)
    f = 0.5 * height_px / math.tan(0.5 * fov)
    sx = (p[:, :1] - 0.5 * width_px) / f
    sy = (0.5 * height_px - p[:, 1:]) / f
    return eye + d * (forward + sx * right + sy * upv)


def place(anchors_px: npt.ArrayLike, sizes_px: npt.ArrayLike, *, gap_px: float = GAP_PX) -> Array:
    """Centres (N, 2) px of labels of sizes (N, 2) px for anchors (N, 2) px: no two boxes within `gap_px`.

    The slots are N evenly spaced points of a circle round the anchors' box centre; the circle
    runs `OUT_PX` outside the farthest anchor, or wider if the slots need it: two slots are at
    least a chord 2 R sin(π/N) apart, which is kept above the largest label's diagonal plus the gap,
    so that two boxes (each inside a disc of half its diagonal) cannot meet.
    """
    a = np.asarray(anchors_px, dtype=float).reshape(-1, 2)
    sizes = np.asarray(sizes_px, dtype=float).reshape(-1, 2)
    n = len(a)
    if n == 0:
        return a.copy()
    centre = 0.5 * (a.min(axis=0) + a.max(axis=0))
    rel = a - centre
    if n == 1:
        return a + np.array([0.0, -0.5 * sizes[0, 1] - OUT_PX])
    diagonal = float(np.max(np.linalg.norm(sizes, axis=1)))
    spacing = (diagonal + gap_px) / (2.0 * math.sin(math.pi / n))
    radius = max(float(np.max(np.linalg.norm(rel, axis=1))) + OUT_PX + 0.5 * diagonal, spacing)
    angle = np.arctan2(rel[:, 1], rel[:, 0])
    order = np.argsort(angle, kind="stable")
    step = 2.0 * math.pi / n
    slots = step * np.arange(n)
    # Turn the ring so that the slots sit, on the whole, nearest their anchors' directions.
    offset = float(np.angle(np.sum(np.exp(1j * (angle[order] - slots)))))
    theta = offset + slots
    ring = centre + radius * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return ring[_shortest(np.linalg.norm(a[:, None, :] - ring[None, :, :], axis=-1))]


def _shortest(cost: Array) -> npt.NDArray[np.intp]:
    """The slot for each label that makes the leaders' total length least (exact, over subsets).

    A least-total-length matching of points to points has no two segments crossing (swapping the
    ends of two crossing segments would shorten both), so no two leaders cross.
    """
    n = len(cost)
    best = np.full(1 << n, np.inf)
    choice = np.zeros(1 << n, dtype=np.intp)
    best[0] = 0.0
    for mask in range(1 << n):
        if not np.isfinite(best[mask]):
            continue
        label = mask.bit_count()
        if label == n:
            continue
        for slot in range(n):
            bit = 1 << slot
            if mask & bit:
                continue
            c = best[mask] + cost[label, slot]
            if c < best[mask | bit]:
                best[mask | bit] = c
                choice[mask | bit] = slot
    out = np.empty(n, dtype=np.intp)
    mask = (1 << n) - 1
    for label in range(n - 1, -1, -1):
        out[label] = choice[mask]
        mask &= ~(1 << out[label])
    return out


CHANNELS = ("ch1", "ch2", "ch3", "ch4")
JOINTS = ("A1 hip", "B1 knee", "B2", "C2", "C1 foot")
"""The labels' texts, in the order `anchors` gives their points."""


def texts(leg: Leg, *, joints: bool, narrow: bool = False) -> dict[str, str]:
    """The labels shown, as `anchors`' key → text: each channel with its hint (`channel_tag`:
    "ch1 · SFB-F a"), or its bare name on a `narrow` canvas; then the joints if asked.

    Example:
        >>> list(texts(Leg(), joints=False).values())[1], texts(Leg(), joints=True, narrow=True)["ch2"]
        ('ch2 · SFB-F b', 'ch2')
    """
    out = {name: name if narrow else channel_tag(leg, ch) for ch, name in enumerate(CHANNELS, start=1)}
    if joints:
        out.update({name: name for name in JOINTS})
    return out


def channel_point(drawing: Drawing, ch: int) -> Array:
    """Channel `ch`'s point on its input shaft at neutral (m, body frame): where its proximal arc
    meets the arc's revolute axis."""
    dr = drawing
    return (dr.radii[ch][0] + 0.35 * dr.size.unit) * dr.axes[ch]


def anchors(leg: Leg, drawing: Drawing, inputs: npt.ArrayLike) -> dict[str, Array]:
    """Label text → its anchor (m, body frame) in the pose of `inputs` (4,) rad: each channel's
    shaft point turned with its input about y, and the joints A1, B1, B2, C2, C1."""
    q = np.asarray(inputs, dtype=float)
    st = leg.fk(q)
    out: dict[str, Array] = {}
    for ch in (1, 2, 3, 4):
        x, y, z = channel_point(drawing, ch)
        c, s = math.cos(q[ch - 1]), math.sin(q[ch - 1])
        out[f"ch{ch}"] = np.array([c * x + s * z, y, -s * x + c * z])
    b1, b2 = leg.femur * np.asarray(st.d1), leg.crank * np.asarray(st.d2)
    out.update(
        {"A1 hip": np.zeros(3), "B1 knee": b1, "B2": b2, "C2": b1 + b2, "C1 foot": np.asarray(st.foot)}
    )
    return out
