"""The paper's area coverage of a hiding evader (Section III): reachable set, Voronoi cells, Lloyd's iteration to a
centroidal Voronoi tessellation, the cost of capture, the Hungarian assignment and the projected centroids.

When the evader enters a no-fly zone ``Z_j`` (:func:`hiding_zone`) at time ``tau`` through the entry point ``e(tau)``,
the pursuers stop seeing it and reason about the set of places it can have reached,

    R_j(t) = B(e(tau), v_max (t - tau)) ∩ Z_j                                  (reachable_set)

They split ``R_j`` into Voronoi cells ``V_i`` (:func:`voronoi_cells`) and move the generators to the cells'
centroids, equation (3) (:func:`cell_moments`), until they stop moving: Lloyd's iteration, Algorithm 2
(:func:`centroidal_voronoi`, one iteration at a time :func:`lloyd_steps`), which locally minimises the cost of
capture, equation (2) (:func:`capture_cost`).  Each centroid ``C_Vi`` is matched to a pursuer with the Hungarian
algorithm (:func:`assign_targets`) and, since pursuers may not enter the zone, replaced by the nearest admissible
point (Proposition 1, :func:`project_to_boundary`), which minimises the constrained cost (4).

Several zones.  The evader is inside one zone at a time, and only that zone's reachable set is covered.  The other
zones remain obstacles, which the path planner (Algorithm 1) keeps the pursuers out of and away from (a projected
target that falls in another zone is moved by the planner's steps 5-6 like any other target).  Zones that overlap
should be merged (``shapely.union_all``) by the caller, so that "the zone containing the evader" is well defined.

Conventions: points are ``numpy`` arrays in metres, shape ``(2,)`` for one point and ``(n, 2)`` for ``n`` points,
columns ``(x, y)``; regions and zones are shapely polygons (non-convex allowed; a region may be a MultiPolygon,
as the reachable set of a non-convex zone can be disconnected).  All functions are pure and deterministic.

Integrals.  With the paper's uniform density (``density=None``, ``rho = 1`` on ``R_j``) every integral is exact:
cells are exact polygons (the region clipped by the bisector half-planes) and masses, centroids and second moments
come from the closed-form polygon moment formulas (Green's theorem on every ring).  A user density (Remark 1) is
integrated by quadrature: each cell is split into triangles by ``shapely.constrained_delaunay_triangles``, every
triangle is split ``quad_subdivisions`` times into four by its edge midpoints, and the 7-point degree-5 Gauss rule
for triangles (Dunavant 1985; Strang-Fix) is applied to each small triangle.  The rule integrates polynomials of
degree <= 5 exactly, so masses are exact for densities of degree <= 5, centroids for degree <= 4 and capture costs
for degree <= 3; smooth densities converge as ``O(h^6)`` in the small-triangle size ``h``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import shapely
from scipy.optimize import linear_sum_assignment
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from pursuit_env import checks

Density = Callable[[np.ndarray], np.ndarray]
"""A density ``rho``: takes quadrature points of shape ``(m, 2)`` and returns non-negative values of shape ``(m,)``."""

__all__ = [
    "CellMoments",
    "Density",
    "LloydStep",
    "assign_targets",
    "capture_cost",
    "cell_moments",
    "centroidal_voronoi",
    "hiding_zone",
    "lloyd_steps",
    "project_to_boundary",
    "reachable_set",
    "voronoi_cells",
]

_EMPTY = Polygon()

# 7-point degree-5 rule on the reference triangle: barycentric coordinates and weights (they sum to 1).
_S15 = np.sqrt(15.0)
_A1, _B1 = (9.0 - 2.0 * _S15) / 21.0, (6.0 + _S15) / 21.0
_A2, _B2 = (9.0 + 2.0 * _S15) / 21.0, (6.0 - _S15) / 21.0
_QUAD_BARY = np.array(
    [
        [1 / 3, 1 / 3, 1 / 3],
        [_A1, _B1, _B1],
        [_B1, _A1, _B1],
        [_B1, _B1, _A1],
        [_A2, _B2, _B2],
        [_B2, _A2, _B2],
        [_B2, _B2, _A2],
    ]
)
_QUAD_W = np.array([9 / 40] + [(155 + _S15) / 1200] * 3 + [(155 - _S15) / 1200] * 3)


# ----------------------------------------------------------------------------------------------------------------
# input checking
# ----------------------------------------------------------------------------------------------------------------


def _polygonal(name: str, geom: object, *, allow_empty: bool = False) -> BaseGeometry:
    if not isinstance(geom, (Polygon, MultiPolygon)):
        raise ValueError(f"{name} must be a shapely Polygon or MultiPolygon, got {type(geom).__name__}")
    if not allow_empty and (geom.is_empty or geom.area <= 0.0):
        raise ValueError(f"{name} must have positive area")
    if not geom.is_valid:
        raise ValueError(f"{name} must be a valid polygon ({shapely.is_valid_reason(geom)})")
    return geom


def _only_polygons(geom: BaseGeometry) -> BaseGeometry:
    """The polygonal part of an overlay result (drops the points and lines of a GeometryCollection)."""
    if geom.is_empty:
        return _EMPTY
    if isinstance(geom, (Polygon, MultiPolygon)):
        return geom
    parts = [g for g in shapely.get_parts(geom) if isinstance(g, Polygon) and not g.is_empty]
    if not parts:
        return _EMPTY
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


# ----------------------------------------------------------------------------------------------------------------
# reachable set, projection, assignment
# ----------------------------------------------------------------------------------------------------------------


def reachable_set(
    zone: Polygon, entry: np.ndarray, evader_speed: float, elapsed: float, *, quad_segs: int = 64
) -> BaseGeometry:
    """The evader's reachable set inside its zone, ``R_j = B(e(tau), v_max (t - tau)) ∩ Z_j``.

    The disk is shapely's buffer of the entry point: a regular polygon with ``4 * quad_segs`` vertices on the
    circle, so the returned area is below the exact disk-polygon intersection by at most the area of the
    ``4 * quad_segs`` circular segments, ``r^2 / 2 * n * (2 pi / n - sin(2 pi / n))`` with ``n = 4 * quad_segs``
    (relative error about 1e-4 for the default).

    :param zone: the no-fly zone ``Z_j`` the evader entered (Polygon, non-convex allowed).
    :param entry: entry point ``e(tau)``, shape (2,); usually on the zone's boundary.
    :param evader_speed: the evader's maximum speed ``v_max`` in m/s (>= 0).
    :param elapsed: time ``t - tau`` since the evader entered, in seconds (>= 0).
    :param quad_segs: segments per quarter circle of the disk (>= 1).
    :returns: a Polygon or MultiPolygon (a non-convex zone can cut the disk in pieces); empty when the radius is 0.
    """
    _polygonal("zone", zone)
    centre = checks.point("entry", entry)
    radius = checks.number("evader_speed", evader_speed, low=0.0) * checks.number("elapsed", elapsed, low=0.0)
    segments = checks.integer("quad_segs", quad_segs, low=1)
    if radius == 0.0:
        return _EMPTY
    disk = shapely.Point(centre).buffer(radius, quad_segs=segments)
    return _only_polygons(zone.intersection(disk))


def hiding_zone(zones: Sequence[Polygon], point: np.ndarray, reach: float = 0.0) -> int | None:
    """The zone ``Z_j`` the evader entered: the index of the zone nearest ``point`` if it lies within ``reach`` of
    it, else None (the point is in free space).

    With ``reach=0`` this is the zone that contains the point (boundary included).  The pursuers see the evader only
    outside the zones, so its last seen point lies next to the zone it entered, not in it: a controller passes how
    far the evader can move between two observations as ``reach``.  Ties (overlapping zones) go to the lowest index;
    merge overlapping zones beforehand.

    :param zones: the no-fly zones (Polygons).
    :param point: the evader's last seen position, shape (2,).
    :param reach: metres (>= 0).
    """
    where = shapely.Point(checks.point("point", point))
    reach = checks.number("reach", reach, low=0.0)
    if not zones:
        return None
    distances = np.array([zone.distance(where) for zone in zones])
    k = int(np.argmin(distances))
    return k if distances[k] <= reach else None


def project_to_boundary(zone: Polygon, points: np.ndarray) -> np.ndarray:
    """Proposition 1: move each point inside the zone to the nearest point of the zone's boundary.

    Points outside the zone, or already on its boundary, stay where they are (``d_i = 0`` is then optimal).  For a
    cell ``V_i`` with centroid ``C_i`` the constrained cost (4) of a pursuer at ``p`` is
    ``int_Vi ||q - C_i||^2 + M_Vi ||p - C_i||^2`` (parallel-axis theorem), so the nearest admissible point to
    ``C_i`` is optimal; the nearest admissible point to an interior ``C_i`` lies on the boundary.

    :param zone: the zone ``Z_j`` (Polygon, holes allowed: their rings are boundary too).
    :param points: shape (2,) or (n, 2).
    :returns: an array of the same shape.
    """
    _polygonal("zone", zone)
    xy = checks.points("points", points)
    flat = np.atleast_2d(xy)
    out = flat.copy()
    inside = shapely.contains_xy(zone, flat[:, 0], flat[:, 1])
    if np.any(inside):
        lines = shapely.shortest_line(shapely.points(flat[inside]), zone.boundary)
        coords = shapely.get_coordinates(lines).reshape(-1, 2, 2)
        out[inside] = coords[:, 1, :]
    return out.reshape(xy.shape)


def assign_targets(
    pursuer_positions: np.ndarray, centroids: np.ndarray, *, metric: Literal["euclidean", "sqeuclidean"] = "euclidean"
) -> np.ndarray:
    """Hungarian assignment of targets to pursuers (scipy's ``linear_sum_assignment``).

    Minimises the summed pursuer-to-target distance (``metric="euclidean"``, the total travel) or the summed squared
    distance (``"sqeuclidean"``).  The paper does not say which; the default is the total travel distance.

    :param pursuer_positions: shape (n, 2).
    :param centroids: target points, shape (m, 2), e.g. the projected Voronoi centroids.
    :returns: integer array ``a`` of shape (n,): pursuer ``i`` goes to ``centroids[a[i]]``; ``a[i] = -1`` for the
        pursuers left without a target when ``n > m``.
    """
    pursuers = checks.points("pursuer_positions", pursuer_positions, single=False)
    targets = checks.points("centroids", centroids, single=False)
    checks.choice("metric", metric, ("euclidean", "sqeuclidean"))
    diff = pursuers[:, None, :] - targets[None, :, :]
    cost = np.einsum("ijk,ijk->ij", diff, diff)
    if metric == "euclidean":
        cost = np.sqrt(cost)
    rows, cols = linear_sum_assignment(cost)
    out = np.full(len(pursuers), -1, dtype=int)
    out[rows] = cols
    return out


# ----------------------------------------------------------------------------------------------------------------
# Voronoi cells and their moments
# ----------------------------------------------------------------------------------------------------------------


def _clip_halfplane(poly: np.ndarray, normal: np.ndarray, offset: float) -> np.ndarray:
    """Sutherland-Hodgman: the part of the convex polygon ``poly`` (k, 2) with ``normal . x <= offset``."""
    if len(poly) == 0:
        return poly
    s = poly @ normal - offset
    inside = s <= 0.0
    if np.all(inside):
        return poly
    if not np.any(inside):
        return poly[:0]
    out = []
    k = len(poly)
    for a in range(k):
        b = (a + 1) % k
        if inside[a]:
            out.append(poly[a])
        if inside[a] != inside[b]:
            t = s[a] / (s[a] - s[b])
            out.append(poly[a] + t * (poly[b] - poly[a]))
    return np.asarray(out)


def _separate_coincident(generators: np.ndarray, scale: float) -> np.ndarray:
    """Spread generators that coincide (closer than ``1e-9 * scale``) on a small circle, deterministically.

    In a group of ``k`` coincident generators the first stays put and the ``m``-th (``m = 1..k-1``) moves by
    ``1e-3 * scale`` in the direction of angle ``2 pi m / k``.  Without this two coincident generators would have no
    bisector and their cells would be undefined.
    """
    pts = generators.copy()
    n = len(pts)
    tiny, step = 1e-9 * scale, 1e-3 * scale
    done = np.zeros(n, dtype=bool)
    for i in range(n):
        if done[i]:
            continue
        group = [j for j in range(i, n) if not done[j] and np.linalg.norm(pts[j] - pts[i]) <= tiny]
        for j in group:
            done[j] = True
        k = len(group)
        for m, j in enumerate(group[1:], start=1):
            angle = 2.0 * np.pi * m / k
            pts[j] = pts[i] + step * np.array([np.cos(angle), np.sin(angle)])
    return pts


def _region_scale(region: BaseGeometry) -> float:
    x0, y0, x1, y1 = region.bounds
    return float(np.hypot(x1 - x0, y1 - y0))


def voronoi_cells(region: BaseGeometry, generators: np.ndarray) -> list[BaseGeometry]:
    """Voronoi cells of ``generators`` clipped exactly to ``region``: ``V_i = {q in R : ||q-p_i|| <= ||q-p_k|| all k}``.

    Each cell is the region intersected with the convex polygon cut from a box enclosing region and generators by the
    ``n - 1`` bisector half-planes of ``p_i``.  A cell may be a MultiPolygon (non-convex region) or empty (a generator
    far outside the region).  Generators must be pairwise distinct (see :func:`centroidal_voronoi`).

    :param region: Polygon or MultiPolygon.
    :param generators: shape (n, 2).
    :returns: list of ``n`` polygonal geometries (Polygon, MultiPolygon or an empty Polygon).
    """
    _polygonal("region", region)
    pts = checks.points("generators", generators, single=False)
    x0, y0, x1, y1 = region.bounds
    lo = np.minimum(pts.min(axis=0), [x0, y0])
    hi = np.maximum(pts.max(axis=0), [x1, y1])
    pad = 1.0 + float(np.max(hi - lo))
    lo, hi = lo - pad, hi + pad
    box = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    convex = []
    for i, p in enumerate(pts):
        poly = box
        for j, other in enumerate(pts):
            if j == i:
                continue
            normal = other - p
            poly = _clip_halfplane(poly, normal, float(normal @ (0.5 * (p + other))))
        convex.append(Polygon(poly) if len(poly) >= 3 else _EMPTY)
    clipped = shapely.intersection(region, np.array(convex, dtype=object))
    return [_only_polygons(c) for c in clipped]


def _uniform_moments(cells: Sequence[BaseGeometry], refs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ``(M_i, int_Vi (q - r_i) dq, int_Vi ||q - r_i||^2 dq)`` of each cell about its reference point ``r_i``.

    Green's theorem on each ring (exteriors counter-clockwise, holes clockwise), with coordinates taken relative to
    ``r_i`` for accuracy.  Returns arrays of shapes (n,), (n, 2), (n,).
    """
    n = len(cells)
    mass, first, second = np.zeros(n), np.zeros((n, 2)), np.zeros(n)
    geoms = shapely.orient_polygons(np.array(cells, dtype=object), exterior_cw=False)
    parts, part_of = shapely.get_parts(geoms, return_index=True)
    if len(parts) == 0:
        return mass, first, second
    rings, ring_part = shapely.get_rings(parts, return_index=True)
    coords, pt_ring = shapely.get_coordinates(rings, return_index=True)
    pt_cell = part_of[ring_part][pt_ring]
    xy = coords - refs[pt_cell]
    same = pt_ring[:-1] == pt_ring[1:]
    a, b, cell = xy[:-1][same], xy[1:][same], pt_cell[:-1][same]
    cross = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
    mass = np.bincount(cell, cross, minlength=n) / 2.0
    first[:, 0] = np.bincount(cell, (a[:, 0] + b[:, 0]) * cross, minlength=n) / 6.0
    first[:, 1] = np.bincount(cell, (a[:, 1] + b[:, 1]) * cross, minlength=n) / 6.0
    quad = (a[:, 0] ** 2 + a[:, 0] * b[:, 0] + b[:, 0] ** 2) + (a[:, 1] ** 2 + a[:, 1] * b[:, 1] + b[:, 1] ** 2)
    second = np.bincount(cell, quad * cross, minlength=n) / 12.0
    return mass, first, second


def _quadrature_nodes(cells: Sequence[BaseGeometry], subdivisions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quadrature points (m, 2), weights (m,) (areas included) and owning cell index (m,) for all cells."""
    tri_xy, tri_cell = [], []
    for i, cell in enumerate(cells):
        if cell.is_empty:
            continue
        tris = shapely.get_parts(shapely.constrained_delaunay_triangles(cell))
        if len(tris) == 0:
            continue
        xy = shapely.get_coordinates(shapely.get_exterior_ring(tris)).reshape(len(tris), 4, 2)[:, :3, :]
        tri_xy.append(xy)
        tri_cell.append(np.full(len(tris), i))
    if not tri_xy:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=int)
    tri, owner = np.concatenate(tri_xy), np.concatenate(tri_cell)
    for _ in range(subdivisions):
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab, bc, ca = (a + b) / 2, (b + c) / 2, (c + a) / 2
        tri = np.concatenate([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
        owner = np.tile(owner, 4)
    d1, d2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    nodes = np.einsum("qk,tkd->tqd", _QUAD_BARY, tri).reshape(-1, 2)
    weights = (area[:, None] * _QUAD_W[None, :]).reshape(-1)
    return nodes, weights, np.repeat(owner, len(_QUAD_W))


def _evaluate_density(density: Density, nodes: np.ndarray) -> np.ndarray:
    values = np.asarray(density(nodes), dtype=float).reshape(-1)
    if values.shape != (len(nodes),):
        raise ValueError(f"density must return shape ({len(nodes)},) for points of shape {nodes.shape}, got {values.shape}")
    if not np.all(np.isfinite(values)) or np.any(values < 0):
        raise ValueError("density must return finite, non-negative values")
    return values


def _moments(
    cells: Sequence[BaseGeometry], refs: np.ndarray, density: Density | None, subdivisions: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(M_i, int (q - r_i) rho, int ||q - r_i||^2 rho)`` per cell: exact when ``density`` is None, else quadrature."""
    if density is None:
        return _uniform_moments(cells, refs)
    n = len(cells)
    nodes, weights, owner = _quadrature_nodes(cells, subdivisions)
    if len(nodes) == 0:
        return np.zeros(n), np.zeros((n, 2)), np.zeros(n)
    w = weights * _evaluate_density(density, nodes)
    rel = nodes - refs[owner]
    mass = np.bincount(owner, w, minlength=n)
    first = np.stack([np.bincount(owner, w * rel[:, 0], minlength=n), np.bincount(owner, w * rel[:, 1], minlength=n)], 1)
    second = np.bincount(owner, w * np.einsum("ij,ij->i", rel, rel), minlength=n)
    return mass, first, second


@dataclass(frozen=True)
class CellMoments:
    """Equation (3) for every cell, with the cell's term of the cost of capture (2), about reference points ``r_i``.

    :ivar masses: ``M_Vi = int_Vi rho(q) dq``, shape (n,).
    :ivar centroids: ``C_Vi = int_Vi q rho(q) dq / M_Vi``, shape (n, 2); the reference point itself for a cell of
        mass 0 (it has no centroid).
    :ivar costs: ``int_Vi ||q - r_i||^2 rho(q) dq``, shape (n,): with the generators as reference points, the terms
        of (2).
    """

    masses: np.ndarray
    centroids: np.ndarray
    costs: np.ndarray


def cell_moments(
    cells: Sequence[BaseGeometry], refs: np.ndarray, density: Density | None = None, *, quad_subdivisions: int = 2
) -> CellMoments:
    """Equation (3): the mass ``M_Vi`` and centroid ``C_Vi`` of every cell, and its cost term about ``r_i``.

    The integrals are taken in coordinates relative to each cell's reference point (its generator), so they stay
    accurate far from the origin.  Exact for the uniform density; quadrature (module docstring) otherwise.

    :param cells: ``n`` polygonal geometries (Polygon, MultiPolygon or empty), e.g. from :func:`voronoi_cells`.
    :param refs: one reference point per cell, shape (n, 2).
    :param density: optional density ``rho`` (see :data:`Density`); None is the paper's indicator of ``R_j``.
    :param quad_subdivisions: midpoint subdivisions of each triangle for the density quadrature (>= 0).
    """
    refs = checks.points("refs", refs, single=False)
    if len(cells) != len(refs):
        raise ValueError(f"cells must have one geometry per reference point ({len(refs)}), got {len(cells)}")
    subdivisions = checks.integer("quad_subdivisions", quad_subdivisions, low=0)
    mass, first, second = _moments(list(cells), refs, density, subdivisions)
    has_mass = mass > 0.0
    centroids = refs.copy()
    centroids[has_mass] += first[has_mass] / mass[has_mass, None]
    return CellMoments(mass, centroids, second)


# ----------------------------------------------------------------------------------------------------------------
# cost of capture and Lloyd's iteration
# ----------------------------------------------------------------------------------------------------------------


def capture_cost(
    region: BaseGeometry,
    points: np.ndarray,
    density: Density | None = None,
    *,
    cells: Sequence[BaseGeometry] | None = None,
    quad_subdivisions: int = 2,
) -> float:
    """The cost of capture ``sum_i int_Vi ||q - p_i||^2 rho(q) dq``.

    With ``cells=None`` the ``V_i`` are the Voronoi cells of ``points`` in ``region``: equation (2).  Passing the cells
    of the unconstrained centroids ``pbar_i`` and the actual positions ``p_i = pbar_i + d_i`` as ``points`` gives
    equation (4), ``H(d_1..d_n)``.  Exact for the uniform density; quadrature (module docstring) otherwise.

    :param region: the reachable set ``R_j`` (Polygon or MultiPolygon with positive area).
    :param points: shape (n, 2).
    :param density: optional density ``rho`` (see :data:`Density`); None is the paper's indicator of ``R_j``.
    :param cells: optional list of ``n`` polygonal cells to integrate over instead of the Voronoi cells.
    :param quad_subdivisions: midpoint subdivisions of each triangle for the density quadrature (>= 0).
    """
    _polygonal("region", region)
    pts = checks.points("points", points, single=False)
    if cells is None:
        cells = voronoi_cells(region, _separate_coincident(pts, _region_scale(region)))
    elif len(cells) != len(pts):
        raise ValueError(f"cells must have one geometry per point ({len(pts)}), got {len(cells)}")
    return float(np.sum(cell_moments(cells, pts, density, quad_subdivisions=quad_subdivisions).costs))


@dataclass(frozen=True)
class LloydStep:
    """One iteration of Algorithm 2.

    :param generators: the generators ``pbar_i`` this iteration started from, shape (n, 2).
    :param cells: their Voronoi cells clipped to the region (list of n polygonal geometries).
    :param masses: ``M_Vi``, shape (n,).
    :param centroids: ``C_Vi``, shape (n, 2); for an empty cell (mass 0) the generator itself.
    :param cost: the cost of capture (2) of ``generators``.
    :param shift: ``max_i ||C_Vi - pbar_i||`` over the non-empty cells (0 if all are empty).
    :param relocated: index of the empty-cell generator moved into the region after this step, or None.
    """

    generators: np.ndarray
    cells: list[BaseGeometry]
    masses: np.ndarray
    centroids: np.ndarray
    cost: float
    shift: float
    relocated: int | None


def lloyd_steps(
    region: BaseGeometry,
    generators: np.ndarray,
    density: Density | None = None,
    *,
    max_iter: int = 200,
    empty: Literal["relocate", "keep"] = "relocate",
    quad_subdivisions: int = 2,
) -> Iterator[LloydStep]:
    """Iterate Lloyd's move-to-centroid map (Algorithm 2) and yield every iteration; at most ``max_iter`` steps.

    Each step computes the Voronoi cells of the current generators, their masses and centroids (3), then moves every
    generator with a non-empty cell to its centroid.  A generator whose cell is empty (or has zero mass) has no
    centroid.  With ``empty="relocate"`` (default) the lowest-index such generator is moved, once per step, to the
    vertex of the most costly cell farthest from that cell's generator: a point of the region's closure where the new
    generator is strictly nearest, so its next cell is non-empty, and the cost of capture cannot increase (a
    generator that owned nothing is removed, one is added); with a density that vanishes near that vertex the new cell
    can have zero mass again and the generator is relocated again (within ``max_iter``).  With ``empty="keep"`` it
    stays where it is.

    Coincident generators are first spread apart deterministically (by ``1e-3`` of the region's diameter, see
    :func:`_separate_coincident`); generators outside the region are fine.  The cost of capture never increases from
    one step to the next: the centroid minimises ``int_Vi ||q - p||^2 rho`` over ``p`` for fixed cells and the
    Voronoi partition minimises it over partitions for fixed generators.  The iteration stops early once a step's
    shift is 0 exactly.

    :param region: the region ``R_j`` (Polygon or MultiPolygon, positive area).
    :param generators: initial generators, shape (n, 2), n >= 1.
    :param density: optional density (see :data:`Density`); None is uniform.
    :param max_iter: maximum number of steps (>= 1).
    :param empty: "relocate" or "keep", the policy for generators with empty cells.
    :param quad_subdivisions: quadrature refinement for a density (>= 0).
    """
    _polygonal("region", region)
    pts = checks.points("generators", generators, single=False)
    if len(pts) == 0:
        raise ValueError("generators must hold at least one point")
    steps = checks.integer("max_iter", max_iter, low=1)
    checks.choice("empty", empty, ("relocate", "keep"))
    subdivisions = checks.integer("quad_subdivisions", quad_subdivisions, low=0)
    scale = _region_scale(region)
    current = pts.copy()
    for _ in range(steps):
        current = _separate_coincident(current, scale)
        cells = voronoi_cells(region, current)
        moments = cell_moments(cells, current, density, quad_subdivisions=subdivisions)
        has_mass = moments.masses > 0.0
        if not np.any(has_mass):
            raise ValueError("density must have a positive integral over region")
        centroids = moments.centroids
        shift = float(np.max(np.linalg.norm(centroids - current, axis=1)[has_mass], initial=0.0))
        relocated = None
        nxt = centroids.copy()
        if empty == "relocate" and not np.all(has_mass):
            relocated = int(np.flatnonzero(~has_mass)[0])
            nxt[relocated] = _relocation_point(cells, current, moments.costs)
        yield LloydStep(current, cells, moments.masses, centroids, float(np.sum(moments.costs)), shift, relocated)
        if shift == 0.0 and relocated is None:
            return
        current = nxt


def _relocation_point(cells: Sequence[BaseGeometry], generators: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The vertex of the most costly cell farthest from its generator (ties: lowest index)."""
    k = int(np.argmax(second))
    verts = shapely.get_coordinates(cells[k])
    return verts[int(np.argmax(np.linalg.norm(verts - generators[k], axis=1)))]


def centroidal_voronoi(
    region: BaseGeometry,
    generators: np.ndarray,
    density: Density | None = None,
    max_iter: int = 200,
    tol: float = 1e-4,
    *,
    empty: Literal["relocate", "keep"] = "relocate",
    quad_subdivisions: int = 2,
) -> tuple[np.ndarray, list[BaseGeometry]]:
    """Centroidal Voronoi tessellation of ``region`` by Lloyd's iteration (Algorithm 2).

    Iterates :func:`lloyd_steps` until every generator with a non-empty cell is within ``tol`` of its cell's
    centroid (and, with ``empty="relocate"``, no cell is empty), or ``max_iter`` steps were made.

    :param region: the reachable set ``R_j`` (Polygon or MultiPolygon with positive area, non-convex allowed).
    :param generators: initial positions ``pbar_i``, shape (n, 2); e.g. the pursuers' positions or the previous
        step's result (warm start).  They may coincide or lie outside the region.
    :param density: optional density ``rho`` (Remark 1); None is the paper's uniform indicator.
    :param max_iter: maximum number of Lloyd steps (>= 1).
    :param tol: convergence tolerance in metres on ``max_i ||C_Vi - pbar_i||`` (> 0).
    :param empty: policy for generators whose cell is empty, see :func:`lloyd_steps`.
    :param quad_subdivisions: quadrature refinement for a density (>= 0).
    :returns: ``(generators, cells)``: the final generators, shape (n, 2), and their Voronoi cells clipped to the
        region.  On convergence each generator is within ``tol`` of its cell's exact centroid, i.e. these are the
        centroids ``C_Vi`` of Algorithm 2 up to ``tol``.  If ``max_iter`` is reached first, the last iterate is
        returned (its cells are still exact; use :func:`lloyd_steps` to inspect the shift).
    """
    checks.number("tol", tol, low=0.0, low_open=True)
    last: LloydStep | None = None
    for step in lloyd_steps(region, generators, density, max_iter=max_iter, empty=empty, quad_subdivisions=quad_subdivisions):
        last = step
        if step.shift < tol and step.relocated is None:
            break
    assert last is not None  # lloyd_steps yields at least once
    return last.generators.copy(), list(last.cells)
