"""Line of sight past the no-fly zones and samples of their boundaries: the paper's ``los`` and ``v_kappa``.

Pure functions of arrays and shapely polygons.  Points are numpy arrays in metres, shape (2,) or (n, 2), columns
(x, y); zones are shapely Polygons (non-convex allowed, holes allowed).  The per-call questions (``los``, the
samples around a point, the nearest boundary point) are answered by the compiled kernels of
:mod:`baselines.zone_kernels` and :mod:`baselines.segment_kernels` on the zones' edge table; callers that ask many
of them pass the zones' prebuilt :class:`~baselines.zone_kernels.ZoneTable` in place of the polygons.

Touching is not crossing.  The paper defines ``los(p, e)`` as 0 when ``line(p, e)`` *crosses* a no-fly zone, so
here a segment is blocked only when it meets a zone's interior: one that runs along an edge, passes through a
vertex or ends on the boundary has line of sight.  That is the only reading under which Algorithm 1 works: its
step 6 puts the dummy evader on a zone's boundary and step 8 then asks ``los(p_i, e_i*)``, and Procedure 1 asks
``los(x_z, e_z)`` from the point ``x_z`` *of* a zone; were touching blocking, both would always be 0.  Safety
does not rest on ``los``: Procedure 1 keeps every accepted segment a clearance above ``r_min`` from the zones, and
a solution of (2) certifies its centre is at least ``r_min sqrt(1 + eps)`` from them.  The env's line-of-sight
sensing (``pursuit_env.geometry.ZoneMap.segment_clear``) reads "crosses" the same way.  What counts as touching in
floating point (within ~1e-12 of the boundary, relative) is the touching rule of :mod:`baselines.zone_kernels`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

from pursuit_env.checks import number, point, points

from . import segment_kernels as sk
from . import zone_kernels as zk
from .zone_kernels import POINT_LIKE, ZoneTable, sample_table

__all__ = [
    "DEFAULT_SPACING",
    "POINT_LIKE",
    "line_of_sight",
    "nearest_boundary_point",
    "polygons",
    "sample_boundary",
    "samples_near",
    "samples_within",
    "segmentized",
    "visible_segment",
    "visible_segments",
    "zone_table",
]

DEFAULT_SPACING = 0.05
"""Boundary sample spacing in metres, a third of the default ``r_min``: (2) keeps only the samples out of the
ellipse, and samples this close leave little of an edge between them for the ellipse to reach."""


def polygons(name: str, value: Any) -> list[Polygon]:
    """``value`` (a Polygon or a sequence of Polygons) as a list of valid Polygons with positive area."""
    items = [value] if isinstance(value, Polygon) else list(value)
    for k, zone in enumerate(items):
        if not isinstance(zone, Polygon):
            raise ValueError(f"{name}[{k}] must be a shapely Polygon, got {type(zone).__name__}")
        if zone.is_empty or zone.area <= 0 or not zone.is_valid:
            raise ValueError(f"{name}[{k}] must be a valid Polygon with positive area")
    return items


def zone_table(zones: Sequence[Polygon] | ZoneTable) -> ZoneTable:
    """The edge table of ``zones``: ``zones`` itself when it is one, else built from the polygons."""
    return zones if isinstance(zones, ZoneTable) else ZoneTable.from_polygons(zones)


# ----------------------------------------------------------------------------------------------------------------
# line of sight
# ----------------------------------------------------------------------------------------------------------------


def line_of_sight(p: np.ndarray, q: np.ndarray, zones: Polygon | Sequence[Polygon]) -> bool | np.ndarray:
    """The paper's ``los(p, q)``: True unless ``line(p, q)`` crosses a no-fly zone, i.e. meets a zone's interior.

    A segment that only touches a zone's boundary (grazes a vertex, runs along an edge, ends on the boundary) has
    line of sight (the module docstring says why).  A point-like segment (``||p - q|| <= 1e-12``) has line of sight
    when ``p`` is not in a zone's interior.  Touching is decided by the rule of :mod:`baselines.zone_kernels`.

    :param p: shape (2,) or (n, 2).
    :param q: shape (2,) or (n, 2), broadcast against ``p``.
    :param zones: a Polygon or a sequence of Polygons.
    :returns: a bool for two single points, else a bool array of shape (n,).
    """
    a, b = points("p", p), points("q", q)
    scalar = a.ndim == 1 and b.ndim == 1
    shape = np.broadcast_shapes(np.shape(np.atleast_2d(a)), np.shape(np.atleast_2d(b)))
    a2, b2 = np.broadcast_to(a, shape), np.broadcast_to(b, shape)  # read-only views
    visible = visible_segments(a2, b2, polygons("zones", zones))
    return bool(visible[0]) if scalar else visible


def visible_segments(a: np.ndarray, b: np.ndarray, zones: Sequence[Polygon] | ZoneTable) -> np.ndarray:
    """:func:`line_of_sight` for checked float arrays (n, 2) and (n, 2) (broadcast views allowed) and a list of zones
    or their :class:`~baselines.zone_kernels.ZoneTable`; shape (n,)."""
    table = zone_table(zones)
    visible = np.ones(len(a), dtype=bool)
    sk.visible_many(a, b, table.edges, table.zone_start, visible)
    return visible


def visible_segment(a: np.ndarray, b: np.ndarray, zones: Sequence[Polygon] | ZoneTable) -> bool:
    """``visible_segments(a[None], b[None], zones)[0]`` for one segment (the same kernel, without the arrays).

    :param a: shape (2,), float64.
    :param b: shape (2,), float64.
    """
    table = zone_table(zones)
    return bool(sk.visible(float(a[0]), float(a[1]), float(b[0]), float(b[1]), table.edges, table.zone_start))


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


def nearest_boundary_point(zone: Polygon, at: np.ndarray) -> np.ndarray:
    """The point of ``zone``'s boundary nearest to ``at`` (shape (2,)); Algorithm 1's step 6 for a point in the zone.
    The first edge (shapely's ring and vertex order) wins on ties, and a vertex is returned exactly."""
    table = ZoneTable.from_polygons([zone])
    return np.array(zk.nearest_boundary_point(0, float(at[0]), float(at[1]), table.edges, table.zone_start))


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
    zones: Sequence[Polygon] | ZoneTable, sampled: Sequence[np.ndarray], center: np.ndarray, radius: float
) -> np.ndarray:
    """:func:`sample_boundary` given each zone's :func:`segmentized` boundary, for callers that sample the same zones
    around many centres (the zones as polygons or their table); shape (n, 2)."""
    table = zone_table(zones)
    samples, start = sample_table(sampled)
    return samples_within(table, samples, start, center, radius)


def samples_within(table: ZoneTable, samples: np.ndarray, start: np.ndarray, center: np.ndarray, radius: float) -> np.ndarray:
    """:func:`samples_near` with the samples already as one array and offsets (:func:`~baselines.zone_kernels.
    sample_table`); shape (n, 2), a new array."""
    out = np.empty((len(samples) + len(table), 2))
    n = zk.samples_near(float(center[0]), float(center[1]), float(radius), samples, start, table.edges, table.zone_start, out)
    return out[:n].copy()
