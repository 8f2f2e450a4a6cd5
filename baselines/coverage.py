"""Coverage of a hiding evader: reachable set, centroidal Voronoi tessellation and projected targets (paper, Section III).

When the evader enters a no-fly zone ``Z_j`` at time ``tau`` through the entry point ``e(tau)``, the pursuers stop
seeing it and reason about the set of places it can have reached,

    R_j(t) = B(e(tau), v_max (t - tau)) ∩ Z_j                                  (reachable_set)

They split ``R_j`` with a centroidal Voronoi tessellation computed by Lloyd's move-to-centroid iteration
(Algorithm 2, :func:`centroidal_voronoi`), which locally minimises the cost of capture, equation (2)
(:func:`capture_cost`).  Each centroid ``C_Vi`` is matched to a pursuer with the Hungarian algorithm
(:func:`assign_targets`) and, since pursuers may not enter the zone, replaced by the nearest point of the zone's
boundary (Proposition 1, :func:`project_to_boundary`), which minimises the constrained cost (4).

Several zones.  The evader is inside one zone at a time: the hiding zone is the zone that contains the entry point
(:func:`hiding_zone`), and only that zone's reachable set is covered.  The other zones play no part in the
coverage problem; they remain obstacles, which the path planner (:mod:`baselines.planner`, Algorithm 1) keeps the
pursuers out of and away from (a projected target that happens to fall in another zone is moved by the planner's
steps 5-6 like any other target).  Zones that overlap should be merged (``shapely.union_all``) by the caller, so
that "the zone containing the evader" is well defined.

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

import functools
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import shapely
from scipy.optimize import linear_sum_assignment
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

Density = Callable[[np.ndarray], np.ndarray]
"""A density ``rho``: takes quadrature points of shape ``(m, 2)`` and returns non-negative values of shape ``(m,)``."""

__all__ = [
    "Density",
    "ExitCover",
    "LloydStep",
    "assign_targets",
    "boundary_lloyd",
    "boundary_minimax",
    "capture_cost",
    "centroidal_voronoi",
    "emergence_points",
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


def _points(name: str, value: object, *, single: bool | None = None) -> np.ndarray:
    """Return ``value`` as a float array of shape (2,) (``single=True``), (n, 2) (``single=False``) or either."""
    arr = np.asarray(value, dtype=float)
    if single is True and arr.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got {arr.shape}")
    if single is False and (arr.ndim != 2 or arr.shape[1] != 2):
        raise ValueError(f"{name} must have shape (n, 2), got {arr.shape}")
    if single is None and arr.shape != (2,) and (arr.ndim != 2 or arr.shape[1] != 2):
        raise ValueError(f"{name} must have shape (2,) or (n, 2), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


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
    centre = _points("entry", entry, single=True)
    for name, value in (("evader_speed", evader_speed), ("elapsed", elapsed)):
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    if int(quad_segs) < 1:
        raise ValueError(f"quad_segs must be >= 1, got {quad_segs!r}")
    radius = float(evader_speed) * float(elapsed)
    if radius == 0.0:
        return _EMPTY
    disk = shapely.Point(centre).buffer(radius, quad_segs=int(quad_segs))
    return _only_polygons(zone.intersection(disk))


def hiding_zone(zones: Sequence[Polygon], point: np.ndarray) -> int | None:
    """Index of the zone that contains ``point`` (boundary included), or None when the point is in free space.

    With overlapping zones the lowest index wins; merge overlapping zones beforehand.

    :param zones: the no-fly zones (Polygons).
    :param point: evader position, shape (2,).
    """
    xy = _points("point", point, single=True)
    for k, zone in enumerate(zones):
        if shapely.intersects_xy(zone, xy[0], xy[1]):
            return k
    return None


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
    xy = _points("points", points)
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
    pursuers = _points("pursuer_positions", pursuer_positions, single=False)
    targets = _points("centroids", centroids, single=False)
    if metric not in ("euclidean", "sqeuclidean"):
        raise ValueError(f"metric must be 'euclidean' or 'sqeuclidean', got {metric!r}")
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
    pts = _points("generators", generators, single=False)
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
    pts = _points("points", points, single=False)
    if cells is None:
        cells = voronoi_cells(region, _separate_coincident(pts, _region_scale(region)))
    elif len(cells) != len(pts):
        raise ValueError(f"cells must have one geometry per point ({len(pts)}), got {len(cells)}")
    _, _, second = _moments(list(cells), pts, density, _check_subdivisions(quad_subdivisions))
    return float(np.sum(second))


def _check_subdivisions(value: int) -> int:
    if int(value) != value or value < 0:
        raise ValueError(f"quad_subdivisions must be an integer >= 0, got {value!r}")
    return int(value)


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

    Each step computes the Voronoi cells of the current generators, their masses and centroids, then moves every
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
    pts = _points("generators", generators, single=False)
    if len(pts) == 0:
        raise ValueError("generators must hold at least one point")
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if empty not in ("relocate", "keep"):
        raise ValueError(f"empty must be 'relocate' or 'keep', got {empty!r}")
    subdivisions = _check_subdivisions(quad_subdivisions)
    scale = _region_scale(region)
    current = pts.copy()
    for _ in range(int(max_iter)):
        current = _separate_coincident(current, scale)
        cells = voronoi_cells(region, current)
        mass, first, second = _moments(cells, current, density, subdivisions)
        has_mass = mass > 0.0
        if not np.any(has_mass):
            raise ValueError("density must have a positive integral over region")
        centroids = current.copy()
        centroids[has_mass] += first[has_mass] / mass[has_mass, None]
        shift = float(np.max(np.linalg.norm(centroids - current, axis=1)[has_mass], initial=0.0))
        relocated = None
        nxt = centroids.copy()
        if empty == "relocate" and not np.all(has_mass):
            relocated = int(np.flatnonzero(~has_mass)[0])
            nxt[relocated] = _relocation_point(cells, current, second)
        yield LloydStep(current, cells, mass, centroids, float(np.sum(second)), shift, relocated)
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
    if not np.isfinite(tol) or tol <= 0:
        raise ValueError(f"tol must be a finite number > 0, got {tol!r}")
    last: LloydStep | None = None
    for step in lloyd_steps(region, generators, density, max_iter=max_iter, empty=empty, quad_subdivisions=quad_subdivisions):
        last = step
        if step.shift < tol and step.relocated is None:
            break
    assert last is not None  # lloyd_steps yields at least once
    return last.generators.copy(), list(last.cells)


# ----------------------------------------------------------------------------------------------------------------
# Remark 1 with the emergence density: the reachable part of the zone's boundary
# ----------------------------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=64)
def _ring_samples(ring: shapely.LinearRing, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points every ``spacing`` metres along ``ring`` and their arc positions (read-only; computed once per ring)."""
    count = max(int(np.ceil(ring.length / spacing)), 3)
    points = shapely.get_coordinates(shapely.line_interpolate_point(ring, np.arange(count) * (ring.length / count)))
    arcs = shapely.line_locate_point(ring, shapely.points(points))
    points.flags.writeable = arcs.flags.writeable = False
    return points, arcs


def emergence_points(
    ring: shapely.LinearRing, entry: np.ndarray, radius: float, spacing: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """The part of a closed curve within ``radius`` of ``entry``, sampled every ``spacing`` metres of arc length:
    the density of :func:`boundary_lloyd` (uniform in arc length over the reachable part of the curve).

    With ``ring`` the boundary of the zone dilated by the clearance and ``radius = v_max (t - tau) + clearance``,
    these are the waiting points next to every boundary point the evader can have reached, ``dZ_j ∩ R_j``: capture
    can only happen after the evader crosses ``dZ_j``, so this is Remark 1's density for the emergence point.
    The ring's samples are computed once per ring and spacing and reused.

    :param ring: a closed curve (shapely LinearRing, e.g. ``polygon.exterior``).
    :param entry: the entry point ``e(tau)``, shape (2,).
    :param radius: metres (>= 0).
    :param spacing: arc length between samples in metres (> 0).
    :returns: ``(points, arcs)``: the samples, shape (m, 2) with m >= 1, and their arc positions along the ring,
        shape (m,).  If no sample lies within the radius, the ring point nearest ``entry``.
    """
    centre = _points("entry", entry, single=True)
    _check_radius(radius)
    _check_spacing(spacing)
    points, arcs = _ring_samples(ring, float(spacing))
    near = _within(points, centre, radius)
    if near.any():
        return points[near], arcs[near]
    return _nearest_ring_point(ring, centre)


def _check_radius(radius: float) -> None:
    if not (np.isfinite(radius) and radius >= 0):
        raise ValueError(f"radius must be a finite number >= 0, got {radius!r}")


def _check_spacing(spacing: float) -> None:
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a finite number > 0, got {spacing!r}")


def _within(points: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Which ``points`` lie within ``radius`` of ``centre`` (the selection of :func:`emergence_points`)."""
    return np.linalg.norm(points - centre, axis=1) <= radius


def _nearest_ring_point(ring: shapely.LinearRing, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`emergence_points`' answer when no sample is near: the ring point nearest ``centre`` and its arc."""
    arc = ring.project(shapely.Point(centre))
    return shapely.get_coordinates(shapely.line_interpolate_point(ring, arc)), np.array([arc])


def boundary_lloyd(
    ring: shapely.LinearRing, arcs: np.ndarray, generators: np.ndarray, max_iter: int = 100, tol: float = 1e-4
) -> tuple[np.ndarray, np.ndarray]:
    """Lloyd's iteration (Algorithm 2) on a closed curve: the density is equally weighted samples at arc positions
    ``arcs``, the generators live on ``ring`` and distance is arc length along it (the distance a pursuer on the
    ring travels).

    Everything happens in the arc-length coordinate ``s in [0, L)`` of the ring, circularly.  Each step assigns
    every sample to its nearest generator and moves the generator to its cell's mean (the minimiser of the summed
    squared arc distances), so the cost never increases; on a single arc the fixed point is the even partition,
    and on the whole ring any evenly spaced placement.  A generator whose cell is empty (coincident starts, e.g.
    pursuers that were chasing together) is moved to the sample farthest from every generator.

    :param ring: the closed curve the generators are held on, e.g. the boundary of the zone dilated by the
        planner's clearance (Proposition 1: the nearest points a pursuer may hold).
    :param arcs: the samples' arc positions along ``ring``, shape (m,), m >= 1 (e.g. from :func:`emergence_points`).
    :param generators: starting positions, shape (n, 2) (located on the ring by their nearest ring point).
    :param max_iter: maximum number of steps (>= 1).
    :param tol: convergence tolerance on the largest move, metres (> 0).
    :returns: ``(targets, labels)``: final positions on the ring, shape (n, 2), and each sample's generator (m,).
    """
    s_samples = np.asarray(arcs, dtype=float)
    if s_samples.ndim != 1 or not len(s_samples):
        raise ValueError(f"arcs must have shape (m,) with m >= 1, got {s_samples.shape}")
    if not np.all(np.isfinite(s_samples)):
        raise ValueError("arcs must be finite")
    g = shapely.line_locate_point(ring, shapely.points(_points("generators", generators, single=False)))
    if int(max_iter) < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter!r}")
    if not (np.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a finite number > 0, got {tol!r}")
    length = ring.length
    n = len(g)

    def offsets(g: np.ndarray) -> np.ndarray:  # signed circular offset of every sample from every generator
        return (s_samples[:, None] - g[None, :] + length / 2) % length - length / 2

    for _ in range(int(max_iter)):
        d = offsets(g)
        labels = np.argmin(np.abs(d), axis=1)
        counts = np.bincount(labels, minlength=n)
        shift = np.bincount(labels, weights=d[np.arange(len(labels)), labels], minlength=n) / np.maximum(counts, 1)
        nxt = (g + shift) % length
        empty = np.flatnonzero(counts == 0)
        for k in empty:  # one at a time, so two empty generators do not restart at the same sample
            others = np.delete(nxt, k)
            nxt[k] = s_samples[int(np.argmax(np.min(np.abs(offsets(others)), axis=1)))] if n > 1 else nxt[k]
        moved = float(np.max(np.abs((nxt - g + length / 2) % length - length / 2)))
        g = nxt
        if moved < tol and not len(empty):
            break
    labels = np.argmin(np.abs(offsets(g)), axis=1)
    return shapely.get_coordinates(shapely.line_interpolate_point(ring, g)), labels


def boundary_minimax(
    ring: shapely.LinearRing,
    exits: np.ndarray,
    generators: np.ndarray,
    spacing: float = 0.05,
    max_iter: int = 100,
    restart: bool = True,
) -> tuple[np.ndarray, np.ndarray]:
    """The circumcentre law of Cortes and Bullo (2005) on a closed curve: generators held on ``ring`` minimise the
    largest distance from the points ``exits`` to their nearest generator -- the disk-covering (worst-case)
    counterpart of Lloyd's mean-square cost of :func:`boundary_lloyd`.

    Against an evader that picks where it comes out (``exits``: the zone-boundary points it can have reached, e.g.
    from :func:`emergence_points` on the zone's own boundary), the largest distance is what the nearest pursuer is
    away when it does.  Positions are ring samples every ``spacing`` metres of arc length (discrete, so each step is
    exact).  Each step assigns every exit to its nearest generator (plane distance) and moves each generator to the
    ring sample that minimises the largest distance to its cell (the cell's constrained circumcentre), only if that
    is strictly smaller; a generator whose cell is empty is moved next to the exit farthest from every other
    generator.  The first move keeps every exit of a cell within that cell's previous largest distance and the
    second moves a generator that covered nothing, so the largest distance never increases; the iteration stops when
    nothing moves.

    The law is local: from generators far from the exits it can stop with some of them covering next to nothing.
    So it also runs from Gonzalez's farthest-point placement (the 1-centre of all exits, then repeatedly the ring
    sample nearest the exit farthest from those placed: the classic heuristic that is within a factor 2 of the
    optimum when the centres may sit on the points themselves) and returns that result
    instead when its largest distance is smaller by more than ``spacing / 2`` (the discretisation), so that a
    warm-started caller keeps its configuration otherwise (``restart=False``: the law alone).

    :param ring: the closed curve the generators are held on, e.g. the boundary of the zone dilated by the
        planner's clearance.
    :param exits: the points to cover, shape (m, 2), m >= 1.
    :param generators: starting positions, shape (n, 2), n >= 1 (moved to their nearest ring sample).
    :param spacing: arc length between the ring samples, metres (> 0).
    :param max_iter: maximum number of steps of each run (>= 1).
    :param restart: also run from the farthest-point placement and keep the better result.
    :returns: ``(targets, labels)``: final positions on the ring, shape (n, 2), and each exit's generator (m,).
    """
    points = _points("exits", exits, single=False)
    if not len(points):
        raise ValueError("exits must hold at least one point")
    _check_spacing(spacing)
    candidates, _ = _ring_samples(ring, float(spacing))
    distance = _distances(candidates, points)
    g = _minimax(candidates, distance, generators, spacing, max_iter, restart)
    return candidates[g].copy(), np.argmin(distance[g], axis=0)


class ExitCover:
    """:func:`boundary_minimax` of the reachable exits of one zone, with what does not change from call to call
    computed once: the waiting spots (samples of ``ring``), the exit samples (of ``boundary``, the zone's own
    boundary, as :func:`emergence_points` takes them) and the distance from every spot to every exit sample.

    ``cover(entry, radius, generators)`` gives what ``boundary_minimax(ring, emergence_points(boundary, entry,
    radius, spacing)[0], generators, spacing)`` gives (tested), without recomputing the distances at every call:
    half of that call's time once the whole boundary is reachable.

    :param ring: the closed curve the generators are held on (the waiting ring).
    :param boundary: the closed curve the exits lie on (the zone's exterior).
    :param spacing: arc length between the samples of both, metres (> 0).
    """

    def __init__(self, ring: shapely.LinearRing, boundary: shapely.LinearRing, spacing: float = 0.05) -> None:
        _check_spacing(spacing)
        self.ring, self.boundary, self.spacing = ring, boundary, float(spacing)
        self.candidates, _ = _ring_samples(ring, self.spacing)
        self.samples, _ = _ring_samples(boundary, self.spacing)
        self.distance = _distances(self.candidates, self.samples)

    def cover(
        self, entry: np.ndarray, radius: float, generators: np.ndarray, max_iter: int = 100, restart: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(targets, exits)``: the spots on the ring, shape (n, 2), for the boundary samples within ``radius`` of
        ``entry`` (or the boundary point nearest it, when none is), which are returned too, shape (m, 2)."""
        centre = _points("entry", entry, single=True)
        _check_radius(radius)
        near = _within(self.samples, centre, radius)
        if near.any():
            exits, distance = self.samples[near], self.distance[:, near]
        else:
            exits = _nearest_ring_point(self.boundary, centre)[0]
            distance = _distances(self.candidates, exits)
        g = _minimax(self.candidates, distance, generators, self.spacing, max_iter, restart)
        return self.candidates[g].copy(), exits

    def placement(self, n: int, phases: int = 48) -> np.ndarray:
        """The best placement of ``n`` spots against exits anywhere on the boundary, shape (n, 2): what an evader
        that has hidden long enough can reach, whatever its entry.

        The circumcentre law is local, so it runs from ``phases`` even spreads of ``n`` spots along the ring
        (rotated by ``1 / phases`` of the ring's length each).  The result with the smallest largest distance
        wins.  Results within ``spacing / 2`` of it (the discretisation) tie, and the tie goes to the smallest mean
        distance from the exit samples to their nearest spot: on the zone of ``paper`` several placements share
        the worst case, and their means differ by several centimetres.  About 30 ms for three spots on ``paper``:
        compute it once per zone.

        :param n: number of spots (>= 1).
        :param phases: number of even spreads to start from (>= 1).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be an integer >= 1, got {n!r}")
        if isinstance(phases, bool) or not isinstance(phases, (int, np.integer)) or phases < 1:
            raise ValueError(f"phases must be an integer >= 1, got {phases!r}")
        length = self.ring.length
        starts = (np.arange(phases)[:, None] / phases + np.arange(n)[None, :] / n) * length
        results = []
        for arcs in starts:
            spread = shapely.get_coordinates(shapely.line_interpolate_point(self.ring, arcs))
            nearest = np.argmin(_distances(self.candidates, spread), axis=0)
            results.append(_circumcentre_steps(self.distance, nearest, max_iter=100))
        nearest_distance = np.array([self.distance[g].min(axis=0) for g in results])
        largest, mean = nearest_distance.max(axis=1), nearest_distance.mean(axis=1)
        tied = largest <= largest.min() + self.spacing / 2
        return self.candidates[results[int(np.argmin(np.where(tied, mean, np.inf)))]]


def _distances(candidates: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Plane distance from every candidate to every point, shape (candidates, points)."""
    return np.linalg.norm(candidates[:, None, :] - points[None, :, :], axis=2)


def _minimax(
    candidates: np.ndarray, distance: np.ndarray, generators: np.ndarray, spacing: float, max_iter: int, restart: bool
) -> np.ndarray:
    """:func:`boundary_minimax` on the candidate-to-exit ``distance`` matrix: the final candidate indices (n,)."""
    start = _points("generators", generators, single=False)
    if not len(start):
        raise ValueError("generators must hold at least one point")
    if int(max_iter) < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter!r}")
    nearest = np.argmin(_distances(candidates, start), axis=0)
    g = warm = _circumcentre_steps(distance, nearest, max_iter)
    if restart:
        placed = [int(np.argmin(distance.max(axis=1)))]
        while len(placed) < len(start):
            placed.append(int(np.argmin(distance[:, int(np.argmax(distance[placed].min(axis=0)))])))
        fresh = _circumcentre_steps(distance, np.array(placed), max_iter)
        if distance[fresh].min(axis=0).max() < distance[warm].min(axis=0).max() - spacing / 2:
            g = fresh
    return g


def _circumcentre_steps(distance: np.ndarray, g: np.ndarray, max_iter: int) -> np.ndarray:
    """:func:`boundary_minimax`'s iteration on the candidate-to-exit ``distance`` matrix from candidate indices
    ``g``; returns the final indices."""
    n = len(g)
    for _ in range(int(max_iter)):
        labels = np.argmin(distance[g], axis=0)
        nxt = g.copy()
        for k in range(n):
            own = labels == k
            if not own.any():
                continue
            radii = distance[:, own].max(axis=1)
            best = int(np.argmin(radii))
            if radii[best] < radii[g[k]]:
                nxt[k] = best
        for k in np.flatnonzero(np.bincount(labels, minlength=n) == 0):  # one at a time, as in boundary_lloyd
            others = np.delete(nxt, k)
            if len(others):
                farthest = int(np.argmax(distance[others].min(axis=0)))
                nxt[k] = int(np.argmin(distance[:, farthest]))
        if np.array_equal(nxt, g):
            break
        g = nxt
    return g
