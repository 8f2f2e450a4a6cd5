"""Compiled free-space geometry on a zone edge table: the table, which zone holds a point, distances, nearest points.

The planner asks such questions thousands of times per control step on a handful of edges, where a shapely call
costs microseconds of overhead; here they are numba functions on plain arrays (:func:`pursuit_env.compiled.compiled`:
no fast-math, cached), callable from other compiled code as well as from Python.  The segment questions (``los``,
clearance, Procedure 1's nearest zone, the first obstacle) are in :mod:`baselines.segment_kernels`.

Edge table: ``edges`` (E, 6) float64, one row ``a_x, a_y, e_x, e_y, e_x / |e|^2, e_y / |e|^2`` per edge ``a + t e``,
``t in [0, 1]``, of every ring (exterior, then holes, in shapely's vertex order) of every zone; zone ``k`` owns rows
``zone_start[k]:zone_start[k + 1]`` (``zone_start`` (Z + 1,) int64).  A ring's rows are consecutive and each edge
ends where the next begins, except a ring's last edge, which ends at the ring's first vertex: where an edge's exact
end vertex is needed (the point-in-zone parity, a nearest point at a vertex) it is read from that row, not rounded
from ``a + e``.  :class:`ZoneTable` builds the arrays from shapely polygons.  The last two columns (the projection
in one multiply, as ``pursuit_env.kernels`` uses them) are part of the layout; the projections here divide by
``|e|^2`` as GEOS does, so that a nearest point has the bits shapely gives.

Touching rule.  A point within ``tau = TOUCH max(1, M)`` of a zone's boundary (``M`` the largest coordinate
magnitude of the query) is on that boundary.  So :func:`holder` counts it as held (closed zones), and a segment is
blocked by a zone (the paper's ``los`` read as "crosses") only where it reaches the zone's interior deeper than
``tau`` (:func:`baselines.segment_kernels.blocks` says how that is decided).  Segments that run along an edge, pass
through a vertex, or end on the boundary (also at a computed nearest boundary point, which lies within a few ulps of
it on either side) are therefore visible; a point-like segment (length <= ``POINT_LIKE``) is visible unless its
start is in a zone deeper than ``tau``.  Off these configurations the answers are those of shapely's exact
predicates, since the float tests used (crossing parity, distances) err by a few ulps, far below ``tau``.  Distances
use no tolerance: they are float computations accurate to a few ulps (0 inside a zone).

Why a tolerance is safe: safety does not rest on ``los``.  Procedure 1 keeps every accepted segment a clearance
(above ``r_min``) from the zones, and a solution of the safety-ellipsoid SDP certifies its centre's distance to the
sampled boundary; ``tau`` is ~1e-12 m against an ``r_min`` of centimetres.  Reading near-touching as touching is
what Algorithm 1 needs: its step 6 puts the dummy evader on a zone's boundary (as a float, on either side of it) and
step 8 asks for line of sight to it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from shapely.geometry import Polygon

from pursuit_env.compiled import compiled

__all__ = [
    "POINT_LIKE",
    "TOUCH",
    "ZoneTable",
    "boundary_nearest",
    "deep_inside",
    "distance",
    "edge_end",
    "held",
    "holder",
    "inside",
    "nearest_boundary_point",
    "point_edge",
    "sample_table",
    "samples_near",
    "tau_of",
    "zone_distance",
]

POINT_LIKE = 1e-12
"""Segments shorter than this (metres) are treated as their start point."""

TOUCH = 1e-12
"""Relative width of the touching band: within ``TOUCH max(1, M)`` of a boundary is on it (module docstring)."""

_CLOSE = 16.0 * 2.0**-52  # a ring's last edge: a + e within this many (relative) ulps of the ring's first vertex


class ZoneTable:
    """The edge table of a sequence of zones (the module docstring gives the layout).

    :param edges: (E, 6) float64.
    :param zone_start: (Z + 1,) int64 row offsets.
    """

    __slots__ = ("edges", "zone_start")

    def __init__(self, edges: np.ndarray, zone_start: np.ndarray):
        self.edges = np.ascontiguousarray(edges, dtype=np.float64).reshape(-1, 6)
        self.zone_start = np.ascontiguousarray(zone_start, dtype=np.int64)

    def __len__(self) -> int:
        return len(self.zone_start) - 1

    @classmethod
    def from_polygons(cls, polygons: Sequence[Polygon]) -> ZoneTable:
        """The table of ``polygons`` (valid, 2-D), rings and vertices in shapely's order; repeated consecutive
        vertices are dropped (they make no edge)."""
        rows, start = [np.zeros((0, 6))], [0]
        for poly in polygons:
            for ring in (poly.exterior, *poly.interiors):
                rows.append(_ring_rows(np.asarray(ring.coords, dtype=np.float64)[:, :2]))
            start.append(sum(len(r) for r in rows))
        return cls(np.concatenate(rows), np.array(start, dtype=np.int64))


def _ring_rows(coords: np.ndarray) -> np.ndarray:
    """The table rows of one closed ring's coordinates (first point repeated last)."""
    coords = coords[np.r_[True, np.any(coords[1:] != coords[:-1], axis=1)]]
    a, e = coords[:-1], coords[1:] - coords[:-1]
    return np.hstack([a, e, e / np.einsum("ij,ij->i", e, e)[:, None]])


def sample_table(sampled: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Per-zone boundary samples (each (m_k, 2)) as one (M, 2) array and (Z + 1,) int64 offsets."""
    counts = [len(s) for s in sampled]
    points = np.ascontiguousarray(np.concatenate([np.zeros((0, 2)), *sampled]), dtype=np.float64)
    return points, np.array(np.r_[0, np.cumsum(counts)], dtype=np.int64)


# ----------------------------------------------------------------------------------------------------------------
# one edge
# ----------------------------------------------------------------------------------------------------------------


@compiled(inline="always")
def tau_of(m):  # pragma: no cover - compiled
    """The touching band for coordinates of magnitude up to ``m``."""
    return TOUCH * max(1.0, m)


@compiled(inline="always")
def edge_end(j, first, stop, edges):  # pragma: no cover - compiled
    """``(x, y, closes)``: the exact end vertex of row ``j`` of a ring starting at row ``first`` of a zone ending
    before row ``stop``, and whether ``j`` is the ring's last edge (then the end is the ring's first vertex)."""
    fx = edges[j, 0] + edges[j, 2]
    fy = edges[j, 1] + edges[j, 3]
    x0, y0 = edges[first, 0], edges[first, 1]
    tol = _CLOSE * max(abs(edges[j, 0]), abs(edges[j, 1]), abs(x0), abs(y0))
    if j + 1 == stop or (abs(fx - x0) <= tol and abs(fy - y0) <= tol):
        return x0, y0, True
    return edges[j + 1, 0], edges[j + 1, 1], False


@compiled(inline="always")
def point_edge(x, y, j, fx, fy, edges):  # pragma: no cover - compiled
    """``(d^2, p_x, p_y)``: the point ``p`` of edge ``j`` (exact end ``(fx, fy)``) nearest to ``(x, y)``.

    GEOS's projection, so that ``p`` has the bits shapely gives: ``t = ((x - a_x) e_x + (y - a_y) e_y) / (e_x e_x +
    e_y e_y)``; ``p = a`` for ``t <= 0``, the end vertex for ``t >= 1``, else ``a + t e``."""
    ax, ay, ex, ey = edges[j, 0], edges[j, 1], edges[j, 2], edges[j, 3]
    t = ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)
    if t <= 0.0:
        px, py = ax, ay
    elif t >= 1.0:
        px, py = fx, fy
    else:
        px, py = ax + t * ex, ay + t * ey
    return (px - x) * (px - x) + (py - y) * (py - y), px, py


@compiled(inline="always")
def _crosses_ray(x, y, ax, ay, bx, by):  # pragma: no cover - compiled
    """Whether the edge from ``(ax, ay)`` to ``(bx, by)`` crosses the ray from ``(x, y)`` towards +x (half-open in
    y, so a vertex on the ray's line is counted once)."""
    if (ay > y) == (by > y):
        return False
    return x < ax + (y - ay) * (bx - ax) / (by - ay)


# ----------------------------------------------------------------------------------------------------------------
# points
# ----------------------------------------------------------------------------------------------------------------


@compiled()
def inside(x, y, k, edges, zone_start):  # pragma: no cover - compiled
    """Whether ``(x, y)`` is in zone ``k`` by the even-odd rule over all its rings (exact end vertices); reliable
    for points more than a few ulps from the boundary."""
    stop = zone_start[k + 1]
    first = zone_start[k]
    odd = False
    for j in range(zone_start[k], stop):
        bx, by, closes = edge_end(j, first, stop, edges)
        if _crosses_ray(x, y, edges[j, 0], edges[j, 1], bx, by):
            odd = not odd
        if closes:
            first = j + 1
    return odd


@compiled()
def boundary_nearest(x, y, k, edges, zone_start):  # pragma: no cover - compiled
    """``(d^2, p_x, p_y)``: the point of zone ``k``'s boundary nearest to ``(x, y)`` and its squared distance; the
    first edge wins on ties.  ``(inf, nan, nan)`` for a zone without edges."""
    stop = zone_start[k + 1]
    first = zone_start[k]
    best, bx, by = np.inf, np.nan, np.nan
    for j in range(zone_start[k], stop):
        fx, fy, closes = edge_end(j, first, stop, edges)
        d2, px, py = point_edge(x, y, j, fx, fy, edges)
        if d2 < best:
            best, bx, by = d2, px, py
        if closes:
            first = j + 1
    return best, bx, by


@compiled()
def nearest_boundary_point(k, x, y, edges, zone_start):  # pragma: no cover - compiled
    """``(p_x, p_y)``: the point of zone ``k``'s boundary nearest to ``(x, y)`` (first edge wins on ties)."""
    _, px, py = boundary_nearest(x, y, k, edges, zone_start)
    return px, py


@compiled()
def held(x, y, k, tau, edges, zone_start):  # pragma: no cover - compiled
    """Whether zone ``k`` holds ``(x, y)``: inside it, or within ``tau`` of its boundary."""
    if inside(x, y, k, edges, zone_start):
        return True
    return boundary_nearest(x, y, k, edges, zone_start)[0] <= tau * tau


@compiled()
def deep_inside(x, y, k, tau, edges, zone_start):  # pragma: no cover - compiled
    """Whether ``(x, y)`` is in zone ``k``'s interior farther than ``tau`` from its boundary."""
    if not inside(x, y, k, edges, zone_start):
        return False
    return boundary_nearest(x, y, k, edges, zone_start)[0] > tau * tau


@compiled()
def holder(x, y, edges, zone_start):  # pragma: no cover - compiled
    """The first zone holding ``(x, y)`` (closed; within the touching band counts), -1 if none."""
    tau = tau_of(max(abs(x), abs(y)))
    for k in range(zone_start.shape[0] - 1):
        if held(x, y, k, tau, edges, zone_start):
            return k
    return -1


@compiled()
def zone_distance(x, y, k, edges, zone_start):  # pragma: no cover - compiled
    """Distance from ``(x, y)`` to zone ``k``: 0 inside, else to its boundary."""
    if inside(x, y, k, edges, zone_start):
        return 0.0
    return math.sqrt(boundary_nearest(x, y, k, edges, zone_start)[0])


@compiled()
def distance(x, y, edges, zone_start):  # pragma: no cover - compiled
    """Distance from ``(x, y)`` to the nearest zone (0 inside one; inf without zones)."""
    best = np.inf
    for k in range(zone_start.shape[0] - 1):
        best = min(best, zone_distance(x, y, k, edges, zone_start))
        if best == 0.0:
            break
    return best


@compiled()
def samples_near(cx, cy, radius, samples, sample_start, edges, zone_start, out):  # pragma: no cover - compiled
    """The boundary samples ``v_kappa`` within ``radius`` of ``(cx, cy)`` into ``out`` (enough rows); their count.

    Zone by zone, for each zone at distance <= ``radius``: its samples (rows ``sample_start[k]:sample_start[k + 1]``
    of ``samples``) with ``dx dx + dy dy <= radius radius``, in order, then its nearest boundary point when
    ``sqrt(dx dx + dy dy) <= radius``, so that the nearest sample is as far as the zones."""
    n = 0
    r2 = radius * radius
    for k in range(zone_start.shape[0] - 1):
        d2, px, py = boundary_nearest(cx, cy, k, edges, zone_start)
        if not inside(cx, cy, k, edges, zone_start) and math.sqrt(d2) > radius:
            continue
        for i in range(sample_start[k], sample_start[k + 1]):
            dx = samples[i, 0] - cx
            dy = samples[i, 1] - cy
            if dx * dx + dy * dy <= r2:
                out[n, 0], out[n, 1] = samples[i, 0], samples[i, 1]
                n += 1
        dx, dy = px - cx, py - cy
        if math.sqrt(dx * dx + dy * dy) <= radius:
            out[n, 0], out[n, 1] = px, py
            n += 1
    return n
