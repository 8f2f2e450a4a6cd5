"""Compiled segment questions on a zone edge table: ``los``, clearance, Procedure 1's nearest zone, the first obstacle.

The segment half of :mod:`baselines.zone_kernels` (same table, same decorator, same touching rule): numba functions
of a segment's end coordinates ``a = (ax, ay)``, ``b = (bx, by)`` and the table ``edges``, ``zone_start``, callable
from compiled code and from Python.

Line of sight (:func:`blocks`, :func:`visible`).  The segment is cut at every edge crossing and at the projection of
every vertex within ``tau`` of it (:func:`next_cut`); between two consecutive cuts a piece meets no edge, so its
points are all inside the zone or all outside, and it is tested by its midpoint: the segment is blocked when some
piece's midpoint lies in the zone farther than ``tau`` from the boundary (:func:`~baselines.zone_kernels.
deep_inside`).  A point-like segment is its start point.  Crossing parameters are float computations: a crossing
missed by rounding lies within a few ulps of a vertex or of the segment's end, which the cuts at vertices and the
ends cover, and an extra cut only splits a piece.

Distances (:func:`segment_nearest` and what builds on it) follow GEOS: ``a`` inside the zone gives 0 at ``a``, else
the first edge at the smallest distance, 0 at the first edge the segment meets.
"""

from __future__ import annotations

import math

import numpy as np

from pursuit_env.compiled import compiled

from .zone_kernels import (
    POINT_LIKE,
    boundary_nearest,
    deep_inside,
    edge_end,
    held,
    inside,
    point_edge,
    tau_of,
)

__all__ = [
    "blocks",
    "clear",
    "clear_many",
    "entry",
    "first_obstacle",
    "next_cut",
    "segment_distance",
    "segment_nearest",
    "too_close",
    "visible",
    "visible_many",
    "within",
]

# ----------------------------------------------------------------------------------------------------------------
# line of sight
# ----------------------------------------------------------------------------------------------------------------


@compiled(inline="always")
def _point_like(ax, ay, bx, by):  # pragma: no cover - compiled
    """Whether the segment is shorter than ``POINT_LIKE`` (``sqrt(dx dx + dy dy)``, as ``np.linalg.norm``)."""
    dx, dy = ax - bx, ay - by
    return math.sqrt(dx * dx + dy * dy) <= POINT_LIKE


@compiled(inline="always")
def _crossing(ax, ay, dx, dy, j, edges):  # pragma: no cover - compiled
    """``(s, u)``: the crossing ``a + s d = c + u e`` of the segment's line with edge ``j``'s; NaN when parallel."""
    ex, ey = edges[j, 2], edges[j, 3]
    den = dx * ey - dy * ex
    if den == 0.0:
        return np.nan, np.nan
    wx, wy = edges[j, 0] - ax, edges[j, 1] - ay
    return (wx * ey - wy * ex) / den, (wx * dy - wy * dx) / den


@compiled(inline="always")
def _vertex_param(ax, ay, dx, dy, l2, tau, j, edges):  # pragma: no cover - compiled
    """The parameter along the segment of the projection of edge ``j``'s start vertex when that vertex is within
    ``tau`` of the segment's line there, else NaN."""
    wx, wy = edges[j, 0] - ax, edges[j, 1] - ay
    t = (wx * dx + wy * dy) / l2
    qx, qy = wx - t * dx, wy - t * dy
    return t if qx * qx + qy * qy <= tau * tau else np.nan


@compiled()
def next_cut(t, ax, ay, dx, dy, k, tau, edges, zone_start):  # pragma: no cover - compiled
    """The smallest cut of the segment ``a + s d`` by zone ``k`` with ``t < s < 1`` (1 if none): an edge crossing
    (``0 <= u <= 1``) or the projection of a vertex within ``tau`` of the segment."""
    l2 = dx * dx + dy * dy
    best = 1.0
    for j in range(zone_start[k], zone_start[k + 1]):
        v = _vertex_param(ax, ay, dx, dy, l2, tau, j, edges)
        if t < v < best:
            best = v
        s, u = _crossing(ax, ay, dx, dy, j, edges)
        if t < s < best and 0.0 <= u <= 1.0:
            best = s
    return best


@compiled()
def blocks(ax, ay, bx, by, k, edges, zone_start):  # pragma: no cover - compiled
    """Whether the segment from ``a`` to ``b`` meets zone ``k``'s interior by the touching rule: the midpoint of a
    piece between consecutive cuts (:func:`next_cut`) lies in the zone farther than ``tau`` from its boundary; a
    point-like segment when its start does."""
    tau = tau_of(max(abs(ax), abs(ay), abs(bx), abs(by)))
    if _point_like(ax, ay, bx, by):
        return deep_inside(ax, ay, k, tau, edges, zone_start)
    dx, dy = bx - ax, by - ay
    t0 = 0.0
    while t0 < 1.0:
        t1 = next_cut(t0, ax, ay, dx, dy, k, tau, edges, zone_start)
        tm = 0.5 * (t0 + t1)
        if deep_inside(ax + tm * dx, ay + tm * dy, k, tau, edges, zone_start):
            return True
        t0 = t1
    return False


@compiled()
def visible(ax, ay, bx, by, edges, zone_start):  # pragma: no cover - compiled
    """The paper's ``los(a, b)``: the segment meets no zone's interior (touching is not crossing; module
    docstring)."""
    for k in range(zone_start.shape[0] - 1):
        if blocks(ax, ay, bx, by, k, edges, zone_start):
            return False
    return True


@compiled()
def entry(ax, ay, bx, by, k, edges, zone_start):  # pragma: no cover - compiled
    """The parameter of the segment's first point in closed zone ``k`` (0 if ``a`` is held; the first edge
    crossing or vertex within ``tau``), 1 if none before ``b``."""
    tau = tau_of(max(abs(ax), abs(ay), abs(bx), abs(by)))
    if held(ax, ay, k, tau, edges, zone_start):
        return 0.0
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    best = 1.0
    for j in range(zone_start[k], zone_start[k + 1]):
        v = _vertex_param(ax, ay, dx, dy, l2, tau, j, edges)
        if 0.0 <= v < best:
            best = v
        s, u = _crossing(ax, ay, dx, dy, j, edges)
        if 0.0 <= s < best and 0.0 <= u <= 1.0:
            best = s
    return best


@compiled()
def first_obstacle(ax, ay, bx, by, edges, zone_start):  # pragma: no cover - compiled
    """Algorithm 1's step 12: the zone whose interior the segment meets (:func:`blocks`) nearest to ``a``, by the
    distance from ``a`` to its first point in the zone (the first such zone on ties); 0 if none does."""
    best, best_t = 0, np.inf
    for k in range(zone_start.shape[0] - 1):
        if blocks(ax, ay, bx, by, k, edges, zone_start):
            t = entry(ax, ay, bx, by, k, edges, zone_start)
            if t < best_t:
                best, best_t = k, t
    return best


# ----------------------------------------------------------------------------------------------------------------
# distances
# ----------------------------------------------------------------------------------------------------------------


@compiled(inline="always")
def _vertex_segment(vx, vy, ax, ay, dx, dy):  # pragma: no cover - compiled
    """The squared distance from ``(vx, vy)`` to the segment ``a + t d``, ``t in [0, 1]`` (length > 0)."""
    t = min(max(((vx - ax) * dx + (vy - ay) * dy) / (dx * dx + dy * dy), 0.0), 1.0)
    rx, ry = ax + t * dx - vx, ay + t * dy - vy
    return rx * rx + ry * ry


@compiled(inline="always")
def _segment_edge(ax, ay, bx, by, j, fx, fy, edges):  # pragma: no cover - compiled
    """``(d^2, p_x, p_y)``: the squared distance between the segment and edge ``j`` (exact end ``(fx, fy)``) and the
    edge's point nearest to the segment: the crossing if they meet, else the best (first on ties) of the edge's
    points nearest to ``a`` and to ``b`` and the edge's two vertices."""
    dx, dy = bx - ax, by - ay
    s, u = _crossing(ax, ay, dx, dy, j, edges)
    if 0.0 <= s <= 1.0 and 0.0 <= u <= 1.0:
        return 0.0, ax + s * dx, ay + s * dy
    best, px, py = point_edge(ax, ay, j, fx, fy, edges)
    d2, qx, qy = point_edge(bx, by, j, fx, fy, edges)
    if d2 < best:
        best, px, py = d2, qx, qy
    for vx, vy in ((edges[j, 0], edges[j, 1]), (fx, fy)):
        d2 = _vertex_segment(vx, vy, ax, ay, dx, dy)
        if d2 < best:
            best, px, py = d2, vx, vy
    return best, px, py


@compiled()
def segment_nearest(ax, ay, bx, by, k, edges, zone_start):  # pragma: no cover - compiled
    """``(d, p_x, p_y)``: the distance between the segment and zone ``k`` and the zone's point nearest to it.

    As GEOS's distance: ``a`` inside the zone gives 0 at ``a``; else the first edge (ring order) at the smallest
    distance, 0 at the first edge the segment meets.  A point-like segment is its start point."""
    if inside(ax, ay, k, edges, zone_start):
        return 0.0, ax, ay
    if _point_like(ax, ay, bx, by):
        d2, px, py = boundary_nearest(ax, ay, k, edges, zone_start)
        return math.sqrt(d2), px, py
    stop = zone_start[k + 1]
    first = zone_start[k]
    best, px, py = np.inf, np.nan, np.nan
    for j in range(zone_start[k], stop):
        fx, fy, closes = edge_end(j, first, stop, edges)
        d2, qx, qy = _segment_edge(ax, ay, bx, by, j, fx, fy, edges)
        if d2 < best:
            best, px, py = d2, qx, qy
            if d2 == 0.0:
                break
        if closes:
            first = j + 1
    return math.sqrt(best), px, py


@compiled()
def segment_distance(ax, ay, bx, by, k, edges, zone_start):  # pragma: no cover - compiled
    """The distance between the segment and zone ``k`` (0 if they meet)."""
    return segment_nearest(ax, ay, bx, by, k, edges, zone_start)[0]


@compiled(inline="always")
def _apart(lox, loy, hix, hiy, j, fx, fy, edges):  # pragma: no cover - compiled
    """Whether edge ``j`` (exact end ``(fx, fy)``) lies outside the box ``[lox, hix] x [loy, hiy]``."""
    cx, cy = edges[j, 0], edges[j, 1]
    return max(cx, fx) < lox or min(cx, fx) > hix or max(cy, fy) < loy or min(cy, fy) > hiy


@compiled()
def within(ax, ay, bx, by, k, r, edges, zone_start):  # pragma: no cover - compiled
    """Whether :func:`segment_distance` to zone ``k`` is at most ``r``, stopping at the first edge within ``r`` and
    skipping the edges outside the segment's box grown by ``r``."""
    if _point_like(ax, ay, bx, by):
        return segment_distance(ax, ay, ax, ay, k, edges, zone_start) <= r
    lox, loy, hix, hiy = min(ax, bx) - r, min(ay, by) - r, max(ax, bx) + r, max(ay, by) + r
    stop = zone_start[k + 1]
    first = zone_start[k]
    for j in range(zone_start[k], stop):
        fx, fy, closes = edge_end(j, first, stop, edges)
        if not _apart(lox, loy, hix, hiy, j, fx, fy, edges):
            if math.sqrt(_segment_edge(ax, ay, bx, by, j, fx, fy, edges)[0]) <= r:
                return True
        if closes:
            first = j + 1
    return inside(ax, ay, k, edges, zone_start)  # no edge near: the segment is all inside the zone or all outside


@compiled()
def clear(ax, ay, bx, by, clearance, edges, zone_start):  # pragma: no cover - compiled
    """Whether the segment (its start if point-like) is farther than ``clearance`` from every zone."""
    for k in range(zone_start.shape[0] - 1):
        if within(ax, ay, bx, by, k, clearance, edges, zone_start):
            return False
    return True


@compiled()
def too_close(ax, ay, bx, by, clearance, edges, zone_start):  # pragma: no cover - compiled
    """Procedure 1's test: ``(k, x_z, y_z)`` with ``k`` the zone nearest to the segment (the first on ties) and
    ``(x_z, y_z)`` its point nearest to the segment when that distance is below ``clearance``; ``(-1, nan, nan)``
    when the segment keeps ``clearance`` from every zone."""
    best, bk, px, py = np.inf, -1, np.nan, np.nan
    for k in range(zone_start.shape[0] - 1):
        d, qx, qy = segment_nearest(ax, ay, bx, by, k, edges, zone_start)
        if d < best:
            best, bk, px, py = d, k, qx, qy
    if bk < 0 or best >= clearance:
        return -1, np.nan, np.nan
    return bk, px, py


# ----------------------------------------------------------------------------------------------------------------
# many segments
# ----------------------------------------------------------------------------------------------------------------


@compiled()
def visible_many(starts, ends, edges, zone_start, out):  # pragma: no cover - compiled
    """:func:`visible` for segments ``starts[i]`` to ``ends[i]`` ((n, 2) each) into ``out`` (n,)."""
    for i in range(starts.shape[0]):
        out[i] = visible(starts[i, 0], starts[i, 1], ends[i, 0], ends[i, 1], edges, zone_start)


@compiled()
def clear_many(starts, ends, clearance, edges, zone_start, out):  # pragma: no cover - compiled
    """:func:`clear` for segments ``starts[i]`` to ``ends[i]`` ((n, 2) each) into ``out`` (n,)."""
    for i in range(starts.shape[0]):
        out[i] = clear(starts[i, 0], starts[i, 1], ends[i, 0], ends[i, 1], clearance, edges, zone_start)
