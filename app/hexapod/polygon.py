"""The support polygon on the ground and signed distances to it (pure geometry, SI).

Example:
    >>> square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    >>> poly = support_polygon(square)
    >>> margins(poly, np.array([[0.5, 0.25], [2.0, 0.5]])).round(6).tolist()
    [0.25, -1.0]
"""

from __future__ import annotations

import functools

import numpy as np
import numpy.typing as npt

__all__ = ["margins", "nearest_edge", "support_polygon"]

Array = npt.NDArray[np.float64]


def support_polygon(points: npt.ArrayLike) -> Array:
    """The convex hull (m, 2) of ground points (n, 2), counter-clockwise (Andrew's monotone chain).

    Fewer than three distinct points, or points on one line, give the extreme points only.
    """
    # Plain floats: for six points Python beats numpy's per-call cost many times over.
    pts = sorted(set(map(tuple, np.asarray(points, dtype=float).reshape(-1, 2).tolist())))
    if len(pts) < 3:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def half(seq: list) -> list:
        chain: list = []
        for p in seq:
            while len(chain) >= 2 and _cross(chain[-2], chain[-1], p) <= 0.0:
                chain.pop()
            chain.append(p)
        return chain

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def _cross(o: tuple, a: tuple, b: tuple) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def nearest_edge(polygon: npt.ArrayLike, point: npt.ArrayLike) -> tuple[float, Array]:
    """The signed margin of `point` (2,) in `polygon` (m, 2) and the inward normal (2,) of the
    nearest edge (for fewer than three vertices: toward the segment or point).

    Example:
        >>> tri = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]])
        >>> m, n = nearest_edge(tri, np.array([0.5, 0.2]))
        >>> round(m, 6), (n.round(6) + 0.0).tolist()
        (0.2, [0.0, 1.0])
    """
    poly = np.asarray(polygon, dtype=float)
    p = np.asarray(point, dtype=float)
    if len(poly) == 0:
        return -np.inf, np.zeros(2)
    if len(poly) < 3:
        a, b = poly[0], poly[-1]
        ab = b - a
        t = 0.0 if not ab.any() else float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
        toward = a + t * ab - p
        dist = float(np.hypot(*toward))
        return -dist, (toward / dist if dist > 0.0 else np.zeros(2))
    inward = _inward(poly)
    signed = np.einsum("ij,ij->i", p - poly, inward)
    i = int(np.argmin(signed))
    return float(signed[i]), inward[i]


def _inward(poly: Array) -> Array:
    """The inward unit normal (m, 2) of each edge of a counter-clockwise polygon (m ≥ 3)."""
    # Each vertex's successor: `np.roll(poly, -1, axis=0)`, without its overhead on a few rows.
    edge = np.concatenate([poly[1:], poly[:1]]) - poly
    length = np.hypot(edge[:, 0], edge[:, 1])
    # Counter-clockwise: the inside is to the left of each edge.
    return np.stack([-edge[:, 1], edge[:, 0]], axis=-1) / length[:, None]


def support_and_margin(points: Array, point: tuple[float, float]) -> tuple[Array, float, Array]:
    """`support_polygon(points)` and `nearest_edge` of `point` in it, as (polygon, margin, inward).

    The hull and its edge normals are kept for the last few sets of points: the stance feet
    stand still in the world between contact changes, so a walk asks for the same hull tick
    after tick. The margin itself is a handful of products, in plain floats.
    """
    poly, edges = _hull(np.ascontiguousarray(points, dtype=float).tobytes())
    if edges is None:
        margin, inward = nearest_edge(poly, point)
        return poly.copy(), margin, inward
    px, py = point
    signed = [(px - ax) * nx + (py - ay) * ny for ax, ay, nx, ny in edges]
    i = min(range(len(signed)), key=signed.__getitem__)  # the first of equals, as `argmin`
    return poly.copy(), signed[i], np.array(edges[i][2:])


@functools.lru_cache(maxsize=16)
def _hull(key: bytes) -> tuple[Array, list[tuple[float, float, float, float]] | None]:
    """The hull of the points packed in `key` and, for m ≥ 3, each edge's (start, inward normal)."""
    poly = support_polygon(np.frombuffer(key).reshape(-1, 2))
    if len(poly) < 3:
        return poly, None
    return poly, np.column_stack([poly, _inward(poly)]).tolist()


def margins(polygon: npt.ArrayLike, points: npt.ArrayLike) -> Array:
    """Signed margins (…,) of many ground points (…, 2) in one convex polygon (m ≥ 3, CCW):
    the smallest signed distance to an edge's line, positive inside.

    For fewer than three vertices every margin is −inf (no static stance).
    """
    poly = np.asarray(polygon, dtype=float)
    p = np.asarray(points, dtype=float)
    if len(poly) < 3:
        return np.full(p.shape[:-1], -np.inf)
    inward = _inward(poly)
    offset = np.einsum("ij,ij->i", poly, inward)
    return np.min(p @ inward.T - offset, axis=-1)
