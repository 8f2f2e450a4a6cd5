"""Line of sight past the no-fly zones and samples of their boundaries: the paper's ``los`` and ``v_kappa``.

Pure functions of arrays and shapely polygons.  Points are numpy arrays in metres, shape (2,) or (n, 2), columns
(x, y); zones are shapely Polygons (non-convex allowed, holes allowed).

Touching is not crossing.  The paper defines ``los(p, e)`` as 0 when ``line(p, e)`` *crosses* a no-fly zone, so
here a segment is blocked only when it meets a zone's interior: one that runs along an edge, passes through a
vertex or ends on the boundary has line of sight.  That is the only reading under which Algorithm 1 works: its
step 6 puts the dummy evader on a zone's boundary and step 8 then asks ``los(p_i, e_i*)``, and Procedure 1 asks
``los(x_z, e_z)`` from the point ``x_z`` *of* a zone; were touching blocking, both would always be 0.  Safety
does not rest on ``los``: Procedure 1 keeps every accepted segment a clearance above ``r_min`` from the zones, and
a solution of (2) certifies its centre is at least ``r_min sqrt(1 + eps)`` from them.  The env's line-of-sight
sensing (``pursuit_env.geometry.ZoneMap.segment_clear``) reads "crosses" the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from pursuit_env.checks import number, point, points

__all__ = [
    "DEFAULT_SPACING",
    "POINT_LIKE",
    "line_of_sight",
    "nearest_boundary_point",
    "polygons",
    "sample_boundary",
    "samples_near",
    "segmentized",
    "visible_segment",
    "visible_segments",
    "zone_boundary",
]

DEFAULT_SPACING = 0.05
"""Boundary sample spacing in metres, a third of the default ``r_min``: (2) keeps only the samples out of the
ellipse, and samples this close leave little of an edge between them for the ellipse to reach."""

POINT_LIKE = 1e-12
"""Segments shorter than this (metres) are treated as their start point."""


def polygons(name: str, value: Any) -> list[Polygon]:
    """``value`` (a Polygon or a sequence of Polygons) as a list of valid Polygons with positive area."""
    items = [value] if isinstance(value, Polygon) else list(value)
    for k, zone in enumerate(items):
        if not isinstance(zone, Polygon):
            raise ValueError(f"{name}[{k}] must be a shapely Polygon, got {type(zone).__name__}")
        if zone.is_empty or zone.area <= 0 or not zone.is_valid:
            raise ValueError(f"{name}[{k}] must be a valid Polygon with positive area")
    return items


# ----------------------------------------------------------------------------------------------------------------
# line of sight
# ----------------------------------------------------------------------------------------------------------------


def line_of_sight(p: np.ndarray, q: np.ndarray, zones: Polygon | Sequence[Polygon]) -> bool | np.ndarray:
    """The paper's ``los(p, q)``: True unless ``line(p, q)`` crosses a no-fly zone, i.e. meets a zone's interior.

    A segment that only touches a zone's boundary (grazes a vertex, runs along an edge, ends on the boundary) has
    line of sight (the module docstring says why).  A point-like segment (``||p - q|| <= 1e-12``) has line of sight
    when ``p`` is not in a zone's interior.  Prepared zones (``shapely.prepare``) answer faster.

    :param p: shape (2,) or (n, 2).
    :param q: shape (2,) or (n, 2), broadcast against ``p``.
    :param zones: a Polygon or a sequence of Polygons.
    :returns: a bool for two single points, else a bool array of shape (n,).
    """
    a, b = points("p", p), points("q", q)
    scalar = a.ndim == 1 and b.ndim == 1
    a2, b2 = np.broadcast_arrays(np.atleast_2d(a), np.atleast_2d(b))
    visible = visible_segments(a2, b2, polygons("zones", zones))
    return bool(visible[0]) if scalar else visible


def visible_segments(a: np.ndarray, b: np.ndarray, zones: Sequence[Polygon]) -> np.ndarray:
    """:func:`line_of_sight` for checked float arrays (n, 2) and (n, 2) and a list of zones; shape (n,)."""
    n = len(a)
    visible = np.ones(n, dtype=bool)
    if n == 0 or not zones:
        return visible
    degenerate = np.linalg.norm(a - b, axis=1) <= POINT_LIKE
    proper = ~degenerate
    if proper.any():
        lines = shapely.linestrings(np.stack([a[proper], b[proper]], axis=1))
        blocked = np.zeros(len(lines), dtype=bool)
        for zone in zones:
            hit = shapely.intersects(zone, lines)
            if hit.any():
                idx = np.flatnonzero(hit)
                hit[idx] = ~shapely.touches(zone, lines[idx])
            blocked |= hit
        visible[proper] = ~blocked
    if degenerate.any():
        pts = a[degenerate]
        inside = np.zeros(len(pts), dtype=bool)
        for zone in zones:
            inside |= shapely.contains_xy(zone, pts[:, 0], pts[:, 1])
        visible[degenerate] = ~inside
    return visible


def visible_segment(a: np.ndarray, b: np.ndarray, zones: Sequence[Polygon]) -> bool:
    """``visible_segments(a[None], b[None], zones)[0]`` for one segment, without the array bookkeeping.

    Why it is the same answer: the degeneracy test computes ``sqrt(dx^2 + dy^2)`` exactly as ``np.linalg.norm`` does
    for a row of two (one rounded sum of the two rounded squares), the segment is built from the same float64
    coordinates with the same shapely predicates, and the zones are tried in the same order; stopping at the first
    blocking zone only skips terms of an ``or``.

    :param a: shape (2,), float64.
    :param b: shape (2,), float64.
    """
    dx, dy = float(a[0]) - float(b[0]), float(a[1]) - float(b[1])
    if math.sqrt(dx * dx + dy * dy) <= POINT_LIKE:
        return not any(shapely.contains_xy(zone, a[0], a[1]) for zone in zones)
    line = shapely.linestrings(np.array([a, b]))  # the (2, 2) float64 array np.stack builds in visible_segments
    return not any(shapely.intersects(zone, line) and not shapely.touches(zone, line) for zone in zones)


# ----------------------------------------------------------------------------------------------------------------
# boundary samples
# ----------------------------------------------------------------------------------------------------------------


def segmentized(zone: Polygon, spacing: float) -> np.ndarray:
    """All boundary vertices of ``zone`` (holes included) plus points every <= ``spacing`` along each edge, (m, 2)."""
    rings = shapely.get_rings(zone)
    coords, ring = shapely.get_coordinates(shapely.segmentize(rings, spacing), return_index=True)
    keep = np.ones(len(coords), dtype=bool)
    last = np.r_[ring[1:] != ring[:-1], True]  # each ring's closing point repeats its first point
    keep[last] = False
    return coords[keep]


def zone_boundary(zone: Polygon) -> shapely.Geometry:
    """What :func:`nearest_boundary_point` measures against: the exterior ring, or the whole boundary with holes."""
    return zone.exterior if not zone.interiors else zone.boundary


def nearest_boundary_point(zone: Polygon, at: np.ndarray, boundary: shapely.Geometry | None = None) -> np.ndarray:
    """The point of ``zone``'s boundary nearest to ``at`` (shape (2,)); Algorithm 1's step 6 for a point in the zone.

    :param boundary: ``zone_boundary(zone)`` if the caller keeps it (the same coordinates, so the same answer,
        without building the ring again).
    """
    line = shapely.shortest_line(shapely.points(at), zone_boundary(zone) if boundary is None else boundary)
    return shapely.get_coordinates(line)[1]


def sample_boundary(
    zones: Polygon | Sequence[Polygon], center: np.ndarray, radius: float, spacing: float = DEFAULT_SPACING
) -> np.ndarray:
    """The samples ``v_kappa`` of (2): zone boundary points within ``radius`` of ``center``.

    Every zone's boundary (holes included) is sampled at all its vertices and at points at most ``spacing`` apart
    along each edge (``shapely.segmentize``); those within ``radius`` are kept, together with each zone's boundary
    point nearest to ``center`` when that is within ``radius``, so the distance from ``center`` to the nearest sample
    is exactly the distance to the zones.

    :param zones: a Polygon or a sequence of Polygons.
    :param center: the (dummy) evader, shape (2,).
    :param radius: sampling radius in metres (> 0); the SDP needs ``r_max * sqrt(1 + eps)``.
    :param spacing: maximum distance between consecutive samples along an edge, in metres (> 0).
    :returns: shape (n, 2), possibly (0, 2).
    """
    items = polygons("zones", zones)
    c = point("center", center)
    r = number("radius", radius, 0.0, low_open=True)
    step = number("spacing", spacing, 0.0, low_open=True)
    return samples_near(items, [segmentized(z, step) for z in items], c, r)


def samples_near(
    zones: Sequence[Polygon],
    sampled: Sequence[np.ndarray],
    center: np.ndarray,
    radius: float,
    boundaries: Sequence[shapely.Geometry] | None = None,
) -> np.ndarray:
    """:func:`sample_boundary` given each zone's :func:`segmentized` boundary (and optionally its
    :func:`zone_boundary`), for callers that sample the same zones around many centres; shape (n, 2)."""
    out = []
    at = shapely.points(center)
    for k, (zone, pts) in enumerate(zip(zones, sampled, strict=True)):
        if shapely.distance(zone, at) > radius:
            continue
        near = pts[np.einsum("ij,ij->i", pts - center, pts - center) <= radius**2]
        out.append(near)
        nearest = nearest_boundary_point(zone, center, None if boundaries is None else boundaries[k])
        if np.linalg.norm(nearest - center) <= radius:
            out.append(nearest[None, :])
    return np.concatenate(out) if out else np.zeros((0, 2))
