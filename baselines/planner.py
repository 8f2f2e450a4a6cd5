"""Zone-aware tracking in free space: line of sight, bounding ellipses, the safety-ellipsoid SDP and Algorithm 1.

The paper's Section II as pure functions of arrays and shapely polygons (no environment inside):

* :func:`line_of_sight` -- ``los(p, q)``: 1 unless the segment ``[p, q]`` meets the interior of a zone.
* :func:`bounding_ellipse` -- ``E_Z``, the minimum-area ellipse centred at the zone's centroid whose every point is
  at least ``r_min`` from the zone.
* :func:`sample_boundary` -- the boundary samples ``v_kappa`` near the (dummy) evader.
* :class:`SafetyEllipsoidSDP` / :func:`safety_ellipsoid` -- the SDP of equation (2), compiled once (DPP) and re-solved.
* :class:`Planner` / :func:`plan` -- Algorithm 1 with Procedure 1 (:meth:`Planner.proximity`), returning the dummy
  evader ``e_i*`` and ``Q_eps``.

Defaults (the paper's scenario: a 5 m x 4 m arena, a zone about 1.5 m across, evader at 0.25 m/s, dt = 0.1 s):
``r_min = 0.15`` m, ``r_max = 1.0`` m, ``eps = 0.05``, boundary sample spacing 0.05 m, ``theta_p = 0.5``, at most
10 outer iterations of Algorithm 1 and 30 back-off steps (step 21 halves the evader-pursuer distance, so 30 steps
reach ``1e-9`` of it); Procedure 1's clearance ``1.05 r_min sqrt(1 + eps)`` (0.161 m) and the margin of ``E_Z``
``1.2 r_min sqrt(1 + eps)`` (0.184 m), see :class:`Planner` for why they exceed ``r_min``.

Conventions: points are numpy arrays in metres, shape (2,) or (n, 2), columns (x, y); zones are shapely Polygons
(non-convex allowed), in free space means outside every closed zone.  Compiled SDPs and planners are cached at module
level and mutated when re-solved (cvxpy Parameters): share them across threads only with a lock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import clarabel
import cvxpy as cp
import numpy as np
import shapely
from scipy import sparse
from shapely.geometry import Point, Polygon

__all__ = [
    "DEFAULT_EPS",
    "DEFAULT_R_MAX",
    "DEFAULT_R_MIN",
    "DEFAULT_SPACING",
    "DEFAULT_THETA_P",
    "Ellipse",
    "PlanResult",
    "Planner",
    "SafetyEllipsoidSDP",
    "bounding_ellipse",
    "ellipse_contains",
    "line_of_sight",
    "plan",
    "safety_ellipsoid",
    "sample_boundary",
]

DEFAULT_R_MIN = 0.15
DEFAULT_R_MAX = 1.0
DEFAULT_EPS = 0.05
DEFAULT_SPACING = 0.05
DEFAULT_THETA_P = 0.5

_CHECK_TOL = 1e-6  # accepted constraint violation of a returned SDP solution (relative to the bound)
_POINT_LIKE = 1e-12  # segments shorter than this (metres) are treated as their start point


# ----------------------------------------------------------------------------------------------------------------
# input checking
# ----------------------------------------------------------------------------------------------------------------


def _point(name: str, value: object) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,):
        raise ValueError(f"{name} must have shape (2,), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


def _points(name: str, value: object) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) and (arr.ndim != 2 or arr.shape[1] != 2):
        raise ValueError(f"{name} must have shape (2,) or (n, 2), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


def _zones(zones: Polygon | Sequence[Polygon]) -> list[Polygon]:
    items = [zones] if isinstance(zones, Polygon) else list(zones)
    for k, zone in enumerate(items):
        if not isinstance(zone, Polygon):
            raise ValueError(f"zones[{k}] must be a shapely Polygon, got {type(zone).__name__}")
        if zone.is_empty or zone.area <= 0 or not zone.is_valid:
            raise ValueError(f"zones[{k}] must be a valid Polygon with positive area")
    return items


def _radii(r_min: float, r_max: float, eps: float) -> tuple[float, float, float]:
    if not (np.isfinite(r_min) and np.isfinite(r_max) and 0 < r_min < r_max):
        raise ValueError(f"r_min and r_max must satisfy 0 < r_min < r_max, got r_min={r_min!r}, r_max={r_max!r}")
    if not (np.isfinite(eps) and 0 < eps < 1):
        raise ValueError(f"eps must satisfy 0 < eps < 1, got {eps!r}")
    return float(r_min), float(r_max), float(eps)


def _positive(name: str, value: float) -> float:
    if not np.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def _count(name: str, value: int, minimum: int) -> int:
    if int(value) != value or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


# ----------------------------------------------------------------------------------------------------------------
# line of sight
# ----------------------------------------------------------------------------------------------------------------


def line_of_sight(p: np.ndarray, q: np.ndarray, zones: Polygon | Sequence[Polygon]) -> bool | np.ndarray:
    """The paper's ``los(p, q)``: True unless ``line(p, q)`` crosses a no-fly zone.

    "Crosses" is read as "meets the zone's interior": a segment that only touches a zone's boundary (grazes a vertex,
    runs along an edge, ends on the boundary) has line of sight.  A degenerate segment (``||p - q|| <= 1e-12``) has
    line of sight when ``p`` is not in a zone's interior.  Prepared zones (``shapely.prepare``) make this faster.

    :param p: shape (2,) or (n, 2).
    :param q: shape (2,) or (n, 2), broadcast against ``p``.
    :param zones: a Polygon or a sequence of Polygons.
    :returns: a bool for two single points, else a bool array of shape (n,).
    """
    a, b = _points("p", p), _points("q", q)
    scalar = a.ndim == 1 and b.ndim == 1
    a2, b2 = np.broadcast_arrays(np.atleast_2d(a), np.atleast_2d(b))
    visible = _los(a2, b2, _zones(zones))
    return bool(visible[0]) if scalar else visible


def _los(a: np.ndarray, b: np.ndarray, zones: Sequence[Polygon]) -> np.ndarray:
    """Vectorised :func:`line_of_sight` for arrays (n, 2) (n, 2), without input checks."""
    n = len(a)
    visible = np.ones(n, dtype=bool)
    if n == 0 or not zones:
        return visible
    degenerate = np.linalg.norm(a - b, axis=1) <= _POINT_LIKE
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


def _los_pair(a: np.ndarray, b: np.ndarray, zones: Sequence[Polygon]) -> bool:
    """``_los(a[None], b[None], zones)[0]`` for one segment, with the same shapely predicates on the same coordinates.

    Why it is the same answer: the degeneracy test computes ``sqrt(dx^2 + dy^2)`` exactly as ``np.linalg.norm`` does
    for a row of two (one rounded sum of the two rounded squares), the segment is built from the same float64
    coordinates, and the zones are tried in the same order; stopping at the first blocking zone only skips terms of
    an ``or``.  It saves the array bookkeeping of :func:`_los`, which dominates for a single segment.
    """
    dx, dy = float(a[0]) - float(b[0]), float(a[1]) - float(b[1])
    if math.sqrt(dx * dx + dy * dy) <= _POINT_LIKE:
        return not any(shapely.contains_xy(zone, a[0], a[1]) for zone in zones)
    line = shapely.linestrings(np.array([a, b]))  # (2, 2) float64, as np.stack makes it, in a sixth of the time
    return not any(shapely.intersects(zone, line) and not shapely.touches(zone, line) for zone in zones)


# ----------------------------------------------------------------------------------------------------------------
# ellipses
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Ellipse:
    """The ellipse ``{z : (z - center)^T shape (z - center) <= 1}``.

    :param center: shape (2,).
    :param shape: symmetric positive-definite matrix, shape (2, 2).
    """

    center: np.ndarray
    shape: np.ndarray

    @property
    def area(self) -> float:
        """``pi / sqrt(det shape)``."""
        return float(np.pi / np.sqrt(np.linalg.det(self.shape)))

    @property
    def semi_axes(self) -> np.ndarray:
        """Semi-axis lengths, shape (2,), major first."""
        return np.sort(1.0 / np.sqrt(np.linalg.eigvalsh(self.shape)))[::-1]

    def boundary_points(self, n: int) -> np.ndarray:
        """``n`` points on the ellipse, counter-clockwise, equally spaced in the eccentric angle; shape (n, 2)."""
        values, vectors = np.linalg.eigh(self.shape)
        if np.linalg.det(vectors) < 0:
            vectors = vectors[:, ::-1]
            values = values[::-1]
        t = 2.0 * np.pi * np.arange(_count("n", n, 3)) / n
        local = np.stack([np.cos(t) / np.sqrt(values[0]), np.sin(t) / np.sqrt(values[1])], axis=1)
        return self.center + local @ vectors.T

    def contains(self, points: np.ndarray, tol: float = 0.0) -> bool | np.ndarray:
        """Whether points are in the closed ellipse, up to ``(z-c)^T shape (z-c) <= 1 + tol``."""
        return ellipse_contains(self.shape, self.center, points, tol)


def ellipse_contains(Q: np.ndarray, center: np.ndarray, points: np.ndarray, tol: float = 0.0) -> bool | np.ndarray:
    """Whether ``(z - center)^T Q (z - center) <= 1 + tol`` for each point ``z``.

    :param Q: shape (2, 2).
    :param center: shape (2,).
    :param points: shape (2,) or (n, 2).
    :returns: bool, or bool array of shape (n,).
    """
    d = _points("points", points) - _point("center", center)
    value = np.einsum("...i,ij,...j->...", d, np.asarray(Q, dtype=float), d)
    return value <= 1.0 + tol


def _quad_rows(d: np.ndarray) -> np.ndarray:
    """Rows ``(dx^2, 2 dx dy, dy^2)`` so that ``d^T Q d = rows @ (Q00, Q01, Q11)``; d of shape (n, 2) -> (n, 3)."""
    return np.stack([d[:, 0] ** 2, 2.0 * d[:, 0] * d[:, 1], d[:, 1] ** 2], axis=1)


def _sym(q: cp.Expression) -> cp.Expression:
    return cp.bmat([[q[0], q[1]], [q[1], q[2]]])


def _max_log_det(rows: np.ndarray, *, gap: float = 1e-12) -> np.ndarray:
    """``argmax log det S(a) s.t. rows @ a <= 1`` with ``S(a) = [[a0, a1], [a1, a2]]``: a barrier method.

    Newton's method on ``-t log det S(a) - sum_k log(1 - rows_k . a)`` with a feasible backtracking line search, ``t``
    growing tenfold until the duality gap ``m / t`` is below ``gap``.  Three unknowns, so every step is exact linear
    algebra; this is more accurate than a conic solver's exponential cone (about 1e-5 relative with defaults).

    :param rows: constraint rows, shape (m, 3), such that the problem is bounded (points spanning the plane).
    :returns: ``a``, shape (3,).
    """
    basis = np.array([[[1.0, 0.0], [0.0, 0.0]], [[0.0, 1.0], [1.0, 0.0]], [[0.0, 0.0], [0.0, 1.0]]])
    a = np.array([1.0, 0.0, 1.0]) * 0.5 / float(np.max(rows[:, 0] + rows[:, 2]))  # strictly feasible
    m = len(rows)

    def objective(x: np.ndarray, t: float) -> float:
        slack = 1.0 - rows @ x
        det = x[0] * x[2] - x[1] ** 2
        if np.any(slack <= 0) or det <= 0 or x[0] <= 0:
            return math.inf
        return -t * math.log(det) - float(np.sum(np.log(slack)))

    t = 1.0
    while True:
        for _ in range(100):
            S_inv = np.linalg.inv(np.array([[a[0], a[1]], [a[1], a[2]]]))
            slack = 1.0 - rows @ a
            grad = -t * np.einsum("ij,kji->k", S_inv, basis) + rows.T @ (1.0 / slack)
            SB = np.einsum("ij,kjl->kil", S_inv, basis)
            hess = t * np.einsum("kij,lji->kl", SB, SB) + (rows / slack[:, None] ** 2).T @ rows
            step = -np.linalg.solve(hess, grad)
            decrement = float(-grad @ step)
            if decrement / 2 <= 1e-14:
                break
            size, f0 = 1.0, objective(a, t)
            while objective(a + size * step, t) > f0 - 0.25 * size * decrement and size > 1e-12:
                size *= 0.5
            a = a + size * step
        if m / t < gap:
            return a
        t *= 10.0


def bounding_ellipse(zone: Polygon, r_min: float, *, quad_segs: int = 16) -> Ellipse:
    """``E_Z``: the minimum-area ellipse centred at the zone's centroid that keeps at least ``r_min`` from the zone.

    How the paper's sentence is read: "the minimum-volume ellipsoid around Z that is centered at the centroid of Z
    and is r_min distance from the closest boundary point of Z" is taken as the smallest-area ellipse ``E`` centred at
    the area centroid ``c`` of ``Z`` such that every point of ``E``'s boundary is at least ``r_min`` from ``Z``, i.e.
    ``E`` contains the dilation ``Z ⊕ B(r_min)``; at the optimum the closest point of ``Z`` is at exactly
    ``r_min``.  Since ``E`` is convex this is the same as containing ``conv(Z) ⊕ B(r_min)``.

    That set is replaced by the polygon shapely's buffer makes of ``conv(Z)`` with radius ``r_min / cos(pi / (4
    quad_segs))``, whose edges are tangent to (so contain) the exact arcs; the ellipse is then the solution of
    ``max log det A s.t. (x_k - c)^T A (x_k - c) <= 1`` over that polygon's vertices (solved once per zone by a
    barrier method to a duality gap of 1e-12), rescaled so that no vertex is outside.  The result is conservative by at most
    ``r_min (1 / cos(pi / (4 quad_segs)) - 1)`` (0.2 % of ``r_min`` for the default).

    :param zone: the no-fly zone (Polygon, non-convex allowed).  Its centroid may lie outside it (a U shape).
    :param r_min: required clearance in metres (>= 0; 0 gives the minimum-area ellipse through the hull).
    :param quad_segs: buffer segments per quarter circle (>= 1).
    """
    (zone,) = _zones([zone])
    if not np.isfinite(r_min) or r_min < 0:
        raise ValueError(f"r_min must be a finite number >= 0, got {r_min!r}")
    segs = _count("quad_segs", quad_segs, 1)
    center = np.array(zone.centroid.coords[0])
    hull = zone.convex_hull
    if r_min > 0:
        hull = hull.buffer(r_min / math.cos(math.pi / (4 * segs)), quad_segs=segs)
    verts = np.asarray(hull.exterior.coords)[:-1] - center
    scale = float(np.max(np.linalg.norm(verts, axis=1)))
    a = _max_log_det(_quad_rows(verts / scale))  # in units of the farthest vertex, for conditioning
    shape = np.array([[a[0], a[1]], [a[1], a[2]]]) / scale**2
    worst = float(np.max(_quad_rows(verts) @ np.array([shape[0, 0], shape[0, 1], shape[1, 1]])))
    if worst > 1.0:
        shape = shape / worst
    return Ellipse(center=center, shape=shape)


# ----------------------------------------------------------------------------------------------------------------
# boundary samples
# ----------------------------------------------------------------------------------------------------------------


def _segmentized(zone: Polygon, spacing: float) -> np.ndarray:
    """All boundary vertices of ``zone`` plus points every <= ``spacing`` along each edge, shape (m, 2)."""
    rings = shapely.get_rings(zone)
    coords, ring = shapely.get_coordinates(shapely.segmentize(rings, spacing), return_index=True)
    keep = np.ones(len(coords), dtype=bool)
    last = np.r_[ring[1:] != ring[:-1], True]  # each ring's closing point repeats its first point
    keep[last] = False
    return coords[keep]


def _zone_boundary(zone: Polygon) -> shapely.Geometry:
    """What :func:`_nearest_boundary_point` measures against: the exterior ring, or the whole boundary with holes."""
    return zone.exterior if not zone.interiors else zone.boundary


def _nearest_boundary_point(zone: Polygon, point: np.ndarray, boundary: shapely.Geometry | None = None) -> np.ndarray:
    """The point of ``zone``'s boundary nearest to ``point``; ``boundary``: ``_zone_boundary(zone)`` if already built
    (a new geometry with the same coordinates, so the same answer, without copying the ring on every call)."""
    line = shapely.shortest_line(shapely.points(point), _zone_boundary(zone) if boundary is None else boundary)
    return shapely.get_coordinates(line)[1]


def sample_boundary(
    zones: Polygon | Sequence[Polygon], center: np.ndarray, radius: float, spacing: float = DEFAULT_SPACING
) -> np.ndarray:
    """The samples ``v_kappa``: zone boundary points within ``radius`` of ``center``.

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
    items = _zones(zones)
    c = _point("center", center)
    r = _positive("radius", radius)
    step = _positive("spacing", spacing)
    return _samples_near(items, [_segmentized(z, step) for z in items], c, r)


def _samples_near(
    zones: Sequence[Polygon],
    sampled: Sequence[np.ndarray],
    center: np.ndarray,
    radius: float,
    boundaries: Sequence[shapely.Geometry] | None = None,
) -> np.ndarray:
    """:func:`sample_boundary` with the zones' segmentized boundaries (and optionally their ``_zone_boundary``) given."""
    out = []
    point = shapely.points(center)
    for k, (zone, pts) in enumerate(zip(zones, sampled, strict=True)):
        if shapely.distance(zone, point) > radius:
            continue
        near = pts[np.einsum("ij,ij->i", pts - center, pts - center) <= radius**2]
        out.append(near)
        nearest = _nearest_boundary_point(zone, center, None if boundaries is None else boundaries[k])
        if np.linalg.norm(nearest - center) <= radius:
            out.append(nearest[None, :])
    return np.concatenate(out) if out else np.zeros((0, 2))


# ----------------------------------------------------------------------------------------------------------------
# the safety-ellipsoid SDP, equation (2)
# ----------------------------------------------------------------------------------------------------------------


class SafetyEllipsoidSDP:
    """The SDP of equation (2), compiled once and re-solved with new data (cvxpy Parameters, DPP).

    ``min trace Q  s.t.  (v_k - e)^T Q (v_k - e) >= 1 + eps,  (p - e)^T Q (p - e) <= 1 - eps,
    I / r_max^2 <= Q <= I / r_min^2``.

    Each quadratic form is linear in ``Q``: ``d^T Q d = (d_x^2, 2 d_x d_y, d_y^2) . (Q_00, Q_01, Q_11)``, so the
    samples enter through a ``(max_samples, 3)`` Parameter of precomputed rows (parameter-affine: DPP).  Unused rows
    are padded with the row of a virtual sample at ``2 r_max`` from the evader, whose constraint is implied by
    ``Q >= I / r_max^2`` (``4 >= 1 + eps``).  Samples farther than ``r_max sqrt(1 + eps)`` are dropped (implied for
    the same reason).  Two exact infeasibility certificates skip the solver: a sample closer than
    ``r_min sqrt(1 + eps)`` (as ``Q <= I / r_min^2``) or a pursuer farther than ``r_max sqrt(1 - eps)``.

    :param max_samples: number of sample rows compiled into the problem (>= 1).
    :param r_min: lower bound on the semi-axes, metres.
    :param r_max: upper bound on the semi-axes, metres (> r_min).
    :param eps: margin, 0 < eps < 1.
    """

    def __init__(self, max_samples: int, r_min: float = DEFAULT_R_MIN, r_max: float = DEFAULT_R_MAX, eps: float = DEFAULT_EPS):
        self.max_samples = _count("max_samples", max_samples, 1)
        self.r_min, self.r_max, self.eps = _radii(r_min, r_max, eps)
        self._q = cp.Variable(3, name="q")
        self._rows = cp.Parameter((self.max_samples, 3), name="sample_rows")
        self._pursuer_row = cp.Parameter(3, name="pursuer_row")
        Q = _sym(self._q)
        eye = np.eye(2)
        constraints = [
            self._rows @ self._q >= 1.0 + self.eps,
            self._pursuer_row @ self._q <= 1.0 - self.eps,
            Q - eye / self.r_max**2 >> 0,
            eye / self.r_min**2 - Q >> 0,
        ]
        self._problem = cp.Problem(cp.Minimize(self._q[0] + self._q[2]), constraints)
        if not self._problem.is_dcp(dpp=True):  # pragma: no cover - a static property of the formulation
            raise RuntimeError("the safety-ellipsoid problem is not DPP")
        self._pad = _quad_rows(np.array([[2.0 * self.r_max, 0.0]]))[0]
        self._data: tuple[np.ndarray, np.ndarray] | None = None  # (sample rows, pursuer row) of the last solve
        self._stale = False  # whether the cvxpy Parameters still hold older data than self._data
        # Clarabel's constant inputs: A q + s = b with s in [nonnegative (samples, pursuer), SOC(3), SOC(3)]
        low, high = 1.0 / self.r_max**2, 1.0 / self.r_min**2
        self._clarabel_b = np.concatenate(
            [np.full(self.max_samples, -(1.0 + self.eps)), [1.0 - self.eps], [-2.0 * low, 0.0, 0.0], [2.0 * high, 0.0, 0.0]]
        )
        self._clarabel_cones = [
            clarabel.NonnegativeConeT(self.max_samples + 1),
            clarabel.SecondOrderConeT(3),
            clarabel.SecondOrderConeT(3),
        ]

    @property
    def problem(self) -> cp.Problem:
        """The compiled cvxpy problem, its Parameters holding the data of the last :meth:`solve` that reached a solver.

        The Parameters are set here, on first access after such a solve, rather than in :meth:`solve`: the direct
        Clarabel path reads the same arrays without cvxpy, and cvxpy's validation of the two values costs a third of
        that solve.  The values set are the arrays :meth:`solve` built, so the problem is the one it would have set.
        """
        if self._stale and self._data is not None:
            self._rows.value, self._pursuer_row.value = self._data
            self._stale = False
        return self._problem

    def solve(self, evader: np.ndarray, pursuer: np.ndarray, boundary_points: np.ndarray) -> np.ndarray | None:
        """``Q_eps`` of equation (2), shape (2, 2), or None when (2) is infeasible or the solvers fail.

        :param evader: the ellipse centre ``e`` (the dummy evader), shape (2,).
        :param pursuer: ``p_i``, shape (2,).
        :param boundary_points: samples ``v_kappa``, shape (n, 2); those within ``r_max sqrt(1 + eps)`` of ``e`` must
            number at most ``max_samples``.
        """
        e, p = _point("evader", evader), _point("pursuer", pursuer)
        v = np.asarray(boundary_points, dtype=float).reshape(-1, 2) if np.size(boundary_points) else np.zeros((0, 2))
        if not np.isfinite(v).all():
            raise ValueError("boundary_points must be finite")
        d = v - e
        dist2 = np.einsum("ij,ij->i", d, d)
        d = d[dist2 <= self.r_max**2 * (1.0 + self.eps)]
        if len(d) > self.max_samples:
            raise ValueError(f"boundary_points: {len(d)} samples within r_max*sqrt(1+eps), max_samples={self.max_samples}")
        if len(d) and float(np.min(np.einsum("ij,ij->i", d, d))) < self.r_min**2 * (1.0 + self.eps):
            return None
        dp = p - e
        if float(dp @ dp) > self.r_max**2 * (1.0 - self.eps):
            return None
        rows = np.tile(self._pad, (self.max_samples, 1))
        rows[: len(d)] = _quad_rows(d)
        self._data, self._stale = (rows, _quad_rows(dp[None, :])[0]), True
        for solver in self.SOLVERS:
            try:
                status, q = self._solve_problem(solver)
            except Exception:  # any solver failure means "no ellipse from this solver"
                continue
            if q is not None:
                Q = self._checked(q, d, dp)
                if Q is not None:
                    return Q
            elif status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
                return None
        return None

    SOLVERS: tuple[str, ...] = (cp.CLARABEL, cp.SCS)
    """Solvers tried in turn: a certified infeasibility ends the search, a failure or an unverified answer does not.
    Clarabel is called directly on the problem's second-order-cone form (see :meth:`_solve_clarabel`); others go
    through the compiled cvxpy problem."""

    def _solve_problem(self, solver: str) -> tuple[str, np.ndarray | None]:
        """Run ``solver`` on the current parameter values: ``(status, (Q00, Q01, Q11) or None)``.

        The only place a solver is called: a seam for fault-injection tests.  Exceptions raised here are caught by
        :meth:`solve`, and whatever is returned is verified there, so a double may return garbage.
        """
        if solver == cp.CLARABEL:
            return self._solve_clarabel()
        problem = self.problem  # brings the Parameters up to date
        problem.solve(solver=solver, warm_start=False)  # no solver reuse: results depend on this call only
        if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self._q.value is not None:
            return problem.status, np.array(self._q.value, dtype=float)
        return problem.status, None

    def _solve_clarabel(self) -> tuple[str, np.ndarray | None]:
        """The same problem handed to Clarabel without cvxpy (its per-call overhead is ~10x this solve).

        A 2 x 2 symmetric ``S = [[a, b], [b, c]]`` is PSD iff ``a + c >= ||(a - c, 2 b)||``, so the two LMIs are
        second-order cones of dimension 3 and the problem is ``min q0 + q2`` over ``q`` in R^3 with the sample and
        pursuer rows as linear inequalities.  Clarabel's form: ``A q + s = b``, ``s`` in the cones.
        """
        rows, pursuer = self._data
        A = np.vstack([-rows, pursuer[None, :], -_PSD2_AS_SOC, _PSD2_AS_SOC])
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_threads = 1
        solution = clarabel.DefaultSolver(_ZERO_P3, _TRACE, _csc(A), self._clarabel_b, self._clarabel_cones, settings).solve()
        status = _CLARABEL_STATUS.get(str(solution.status), "solver_error")
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return status, np.array(solution.x, dtype=float)
        return status, None

    def _checked(self, q: np.ndarray, d: np.ndarray, dp: np.ndarray) -> np.ndarray | None:
        """Clip the solution's eigenvalues into the bounds and verify every constraint to ``_CHECK_TOL``."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (3,) or not np.isfinite(q).all():
            return None
        values, vectors = np.linalg.eigh(np.array([[q[0], q[1]], [q[1], q[2]]]))
        values = np.clip(values, 1.0 / self.r_max**2, 1.0 / self.r_min**2)
        Q = (vectors * values) @ vectors.T
        Q = 0.5 * (Q + Q.T)
        if len(d) and float(np.min(np.einsum("ij,jk,ik->i", d, Q, d))) < (1.0 + self.eps) * (1.0 - _CHECK_TOL):
            return None
        if float(dp @ Q @ dp) > (1.0 - self.eps) * (1.0 + _CHECK_TOL):
            return None
        return Q


def _csc(A: np.ndarray) -> sparse.csc_matrix:
    """``scipy.sparse.csc_matrix(A)`` for a dense 2-D float array, built directly (half the time).

    The same arrays as scipy's conversion: entries ``!= 0`` only (so no ``0.0`` or ``-0.0`` is stored), column by
    column with rows ascending, int32 indices; so the solver sees the same matrix, pattern included.
    """
    At = A.T
    nonzero = At != 0
    indptr = np.zeros(A.shape[1] + 1, dtype=np.int32)
    np.cumsum(nonzero.sum(axis=1), out=indptr[1:])
    return sparse.csc_matrix((At[nonzero], np.nonzero(nonzero)[1].astype(np.int32), indptr), shape=A.shape)


_ZERO_P3 = sparse.csc_matrix((3, 3))
#: ``(a + c, a - c, 2 b)`` from ``(a, b, c)``: ``[[a, b], [b, c]] >= 0`` iff that vector is in the 3-D second-order cone.
_PSD2_AS_SOC = np.array([[1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [0.0, 2.0, 0.0]])
_TRACE = np.array([1.0, 0.0, 1.0])
#: Clarabel's statuses in cvxpy's words (anything else is a solver failure).
_CLARABEL_STATUS = {
    "Solved": cp.OPTIMAL,
    "AlmostSolved": cp.OPTIMAL_INACCURATE,
    "PrimalInfeasible": cp.INFEASIBLE,
    "AlmostPrimalInfeasible": cp.INFEASIBLE_INACCURATE,
}

_SDP_CACHE: dict[tuple[int, float, float, float], SafetyEllipsoidSDP] = {}


def _bucket(n: int) -> int:
    """Smallest power of two >= max(n, 32): the compiled sizes shared by all calls."""
    return max(32, 1 << max(0, int(n) - 1).bit_length())


def _cached_sdp(n_samples: int, r_min: float, r_max: float, eps: float) -> SafetyEllipsoidSDP:
    key = (_bucket(n_samples), r_min, r_max, eps)
    sdp = _SDP_CACHE.get(key)
    if sdp is None:
        sdp = _SDP_CACHE[key] = SafetyEllipsoidSDP(*key)
    return sdp


def safety_ellipsoid(
    evader: np.ndarray,
    pursuer: np.ndarray,
    boundary_points: np.ndarray,
    r_min: float = DEFAULT_R_MIN,
    r_max: float = DEFAULT_R_MAX,
    eps: float = DEFAULT_EPS,
) -> np.ndarray | None:
    """``Q_eps`` of equation (2), or None when infeasible; uses a cached :class:`SafetyEllipsoidSDP`.

    Problems are compiled once per (sample-count bucket, r_min, r_max, eps); buckets are powers of two from 32.
    In open space (no sample within ``r_max sqrt(1 + eps)``) and with ``||p - e|| <= r_max sqrt(1 - eps)`` the
    answer is ``I / r_max^2``.

    :param evader: ellipse centre ``e(k)`` (or the dummy evader), shape (2,).
    :param pursuer: ``p_i(k)``, shape (2,).
    :param boundary_points: samples ``v_kappa``, shape (n, 2) (n may be 0).
    :param r_min: lower semi-axis bound in metres, 0 < r_min < r_max.
    :param r_max: upper semi-axis bound in metres.
    :param eps: margin, 0 < eps < 1.
    :returns: symmetric (2, 2) array with ``I/r_max^2 <= Q <= I/r_min^2``, or None.
    """
    r_min, r_max, eps = _radii(r_min, r_max, eps)
    e = _point("evader", evader)
    v = np.asarray(boundary_points, dtype=float).reshape(-1, 2) if np.size(boundary_points) else np.zeros((0, 2))
    n_near = int(np.count_nonzero(np.einsum("ij,ij->i", v - e, v - e) <= r_max**2 * (1.0 + eps)))
    return _cached_sdp(n_near, r_min, r_max, eps).solve(e, pursuer, v)


# ----------------------------------------------------------------------------------------------------------------
# Algorithm 1 and Procedure 1
# ----------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanResult:
    """What Algorithm 1 returns for one pursuer.

    :param target: the dummy evader ``e_i*``, shape (2,); outside every zone, in the pursuer's line of sight.
    :param Q: ``Q_eps`` of the safety ellipsoid centred at ``target`` (shape (2, 2)), or None when there is none
        (then the low-level controller has no certified ellipse and should hold).
    :param iterations: outer iterations of Algorithm 1 used (the ``L_1`` loop).
    :param backoffs: back-off steps (step 21) used.
    :param fallback: None when Algorithm 1 finished normally, else "retreat", "hold" or "escape" (see :class:`Planner`).
    :param reason: why a fallback was used: "outer_cap", "backoff_cap", "no_visible_point" or "pursuer_in_zone".
    """

    target: np.ndarray
    Q: np.ndarray | None
    iterations: int
    backoffs: int = 0
    fallback: str | None = None
    reason: str | None = None


@dataclass(frozen=True)
class _Ring:
    """``E_Z`` of one zone as a counter-clockwise ring of points, for the searches of steps 6 and 13-15."""

    points: np.ndarray  # (m, 2)
    free: np.ndarray  # (m,) bool: the point keeps the planner's clearance from every zone
    arc: np.ndarray  # (m,) arc length from points[0], counter-clockwise
    length: float  # perimeter
    piece: np.ndarray  # (m,) int: label of the run of free points holding each point (-1 if not free)
    closed: bool  # every point is free: arcs may wrap around


def _make_ring(points: np.ndarray, free: np.ndarray) -> _Ring:
    if not np.all(free) and np.any(free):  # start the ring at a blocked point so that no run of free points wraps
        shift = int(np.argmin(free))
        points, free = np.roll(points, -shift, axis=0), np.roll(free, -shift)
    step = np.linalg.norm(np.diff(np.vstack([points, points[:1]]), axis=0), axis=1)
    arc = np.r_[0.0, np.cumsum(step[:-1])]
    starts = free & ~np.r_[False, free[:-1]]
    piece = np.where(free, np.cumsum(starts) - 1, -1)
    return _Ring(points, free, arc, float(np.sum(step)), piece, bool(np.all(free)))


def _ring_distance(ring: _Ring, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Arc length along the ring between ring indices ``a`` (n,) and ``b`` (m,), through free points only; (n, m)."""
    d = np.abs(ring.arc[a][:, None] - ring.arc[b][None, :])
    if ring.closed:
        return np.minimum(d, ring.length - d)
    same = ring.piece[a][:, None] == ring.piece[b][None, :]
    return np.where(same, d, np.inf)


class _Memo:
    """The last ``size`` results of a pure function, keyed by the exact bytes of its float64 inputs (FIFO).

    Algorithm 1 asks the same costly geometric questions several times in one call (the boundary samples of the
    same dummy evader for the reuse check and for the SDP) and across the pursuers of one control step (the clear
    ring points towards the same evader).  A key is the exact float64
    bytes of the inputs, so a hit returns precisely what the computation would return; a point that is equal but
    differently represented (``-0.0`` for ``0.0``) is merely a miss.  Cached arrays are made read-only so that no
    caller can alter a later answer.
    """

    __slots__ = ("_data", "_size")

    def __init__(self, size: int):
        self._size = size
        self._data: dict[Any, Any] = {}

    def get(self, key: Any, compute: Callable[[], Any]) -> Any:
        """The cached value of ``key``, else ``compute()`` (stored, evicting the oldest entry when full)."""
        try:
            return self._data[key]
        except KeyError:
            pass
        value = compute()
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
        if len(self._data) >= self._size:
            del self._data[next(iter(self._data))]
        self._data[key] = value
        return value


class Planner:
    """Algorithm 1 (path planning) with Procedure 1 (proximity) for a fixed set of zones.

    Zone data are computed once: prepared polygons, boundary samples and the bounding ellipses ``E_Z`` (kept as
    counter-clockwise rings of points ``ellipse_spacing`` apart, with which of them are free of every zone).

    Reading of the algorithm, and what was added to it:

    * Steps 5-6: a target in a zone (boundary included) is replaced by the nearest boundary point of that zone.  That
      point is at distance 0 from the zone, so Procedure 1 then moves the target to ``E_Z``: pursuers wait on the
      bounding ellipse of the zone, near the projected centroid (Proposition 1).
    * Procedure 1 tests the distance from ``line(p, e)`` to the zones against ``clearance`` (default
      ``1.05 r_min sqrt(1 + eps)``) rather than the paper's ``r_min``: with ``Q <= I / r_min^2`` the SDP (2) is
      infeasible as soon as a boundary point is closer than ``r_min sqrt(1 + eps)`` to the ellipse centre, so ``r_min``
      is necessary but not sufficient.  ``E_Z`` is built with a larger margin, ``ellipse_margin`` (default
      ``1.2 r_min sqrt(1 + eps)``), so that chords between nearby ellipse points still pass Procedure 1.  An ellipse
      point counts as free when it keeps ``clearance`` from every zone (``E_Z`` of one zone can cross another).
    * Step 6 (literal, ``detour=False``): the free point of ``E_Z`` nearest to ``x_z`` with ``los(x_z, e_z)``; the
      target is left unchanged if there is none.  Taken literally this stalls: once the pursuer stands on the point of
      ``E_Z`` nearest to ``x_z`` it is told to stay there, e.g. when the evader is close to the zone behind a corner.
    * Steps 12-15 (literal): the obstacle is the zone the segment from ``p`` meets first; the CW and CCW searches
      along ``E_Z`` start at the ring point nearest to ``e_i*`` and take the first free point with *clear* line of
      sight (``line(p, x)`` at least ``clearance`` from every zone, so step 16 accepts it and the loop cannot cycle),
      or with plain line of sight if no point has a clear one; the shorter arc wins.
    * ``detour=True`` (default) replaces the point choice of step 6 and of steps 13-15 (for zone ``k``) by the same
      idea made consistent from one call to the next: the shortest route ``p -> a -> (along E_Zk) -> g -> e`` where
      ``a`` and ``g`` are free ring points, ``line(p, a)`` and ``line(g, e)`` are clear and the arc from ``a`` to ``g``
      passes free points only; the new target is ``a``.  If no ring point sees ``e`` clearly (``e`` is on the zone's
      boundary: a coverage target) ``g`` is step 6's point (nearest to ``e`` with ``los(e, g)``).  When the pursuer
      sees no ring point clearly the literal choice is used.  Then the pursuer goes round the zone on ``E_Z``.
    * Steps 18-25: step 21 is read as ``e_i* <- theta_p p + (1 - theta_p) e_i*`` (the dummy evader moves towards the
      pursuer), at most ``max_backoff`` times.  Each point tried lies on a segment from ``p`` with line of sight, and a
      feasible SDP certifies that the target is at least ``r_min sqrt(1 + eps)`` from every zone (the nearest boundary
      point is always among the samples).

    Fallbacks (``PlanResult.fallback``), used when a cap is hit or the pursuer sees no point of ``E_Z``:

    * "retreat": the pursuer is within ``clearance`` of a zone: target = the pursuer pushed out, along the direction
      away from its nearest zone point, to distance ``clearance`` from that point, if the result keeps
      ``r_min sqrt(1 + eps)`` from every zone and is in line of sight; ``Q`` is the SDP there (may be None);
    * "hold": otherwise target = the pursuer's own position (free, trivially in line of sight), ``Q`` the SDP centred
      there (None when the pursuer is closer than ``r_min sqrt(1 + eps)`` to a zone);
    * "escape": the pursuer is inside or on a zone (the caller's dynamics let it in): target = the nearest point found,
      on rings of growing radius around the pursuer, that keeps ``clearance`` from every zone.  There is no line of
      sight from inside a zone, so this is the one result without it.

    Invariant: every returned target is outside every closed zone and, for a pursuer in free space, in the pursuer's
    line of sight; when ``fallback is None``, ``Q`` is a verified solution of (2) centred at it.

    :param zones: the no-fly zones (a Polygon or a sequence of Polygons; non-convex allowed).
    :param r_min: lower semi-axis bound of the safety ellipse, metres (0 < r_min < r_max).
    :param r_max: upper semi-axis bound, metres.
    :param eps: SDP margin, 0 < eps < 1.
    :param spacing: boundary sample spacing, metres (> 0).
    :param theta_p: back-off factor of step 21, 0 < theta_p < 1.
    :param clearance: Procedure 1 threshold, metres (>= r_min sqrt(1 + eps)); None for the default.
    :param ellipse_margin: the ``r_min`` of :func:`bounding_ellipse` for ``E_Z``, metres (>= clearance); None for the
        default.
    :param detour: use the shortest-route choice on ``E_Z`` (True) or the literal steps 6 and 13-15 (False).
    :param max_outer: cap on the outer loop of Algorithm 1 (>= 1).
    :param max_backoff: cap on the back-off steps (>= 0).
    :param ellipse_spacing: spacing of the ``E_Z`` rings, metres (> 0).
    """

    def __init__(
        self,
        zones: Polygon | Sequence[Polygon],
        r_min: float = DEFAULT_R_MIN,
        r_max: float = DEFAULT_R_MAX,
        eps: float = DEFAULT_EPS,
        *,
        spacing: float = DEFAULT_SPACING,
        theta_p: float = DEFAULT_THETA_P,
        clearance: float | None = None,
        ellipse_margin: float | None = None,
        detour: bool = True,
        max_outer: int = 10,
        max_backoff: int = 30,
        ellipse_spacing: float = 0.04,
    ):
        self.r_min, self.r_max, self.eps = _radii(r_min, r_max, eps)
        self.spacing = _positive("spacing", spacing)
        if not (np.isfinite(theta_p) and 0 < theta_p < 1):
            raise ValueError(f"theta_p must satisfy 0 < theta_p < 1, got {theta_p!r}")
        self.theta_p = float(theta_p)
        self.sdp_clearance = self.r_min * math.sqrt(1.0 + self.eps)
        clearance = 1.05 * self.sdp_clearance if clearance is None else clearance
        if not (np.isfinite(clearance) and clearance >= self.sdp_clearance):
            raise ValueError(f"clearance must be >= r_min*sqrt(1+eps) = {self.sdp_clearance:.6g}, got {clearance!r}")
        self.clearance = float(clearance)
        ellipse_margin = max(1.2 * self.sdp_clearance, self.clearance) if ellipse_margin is None else ellipse_margin
        if not (np.isfinite(ellipse_margin) and ellipse_margin >= self.clearance):
            raise ValueError(f"ellipse_margin must be >= clearance = {self.clearance:.6g}, got {ellipse_margin!r}")
        self.ellipse_margin = float(ellipse_margin)
        self.detour = bool(detour)
        self.max_outer = _count("max_outer", max_outer, 1)
        self.max_backoff = _count("max_backoff", max_backoff, 0)
        step = _positive("ellipse_spacing", ellipse_spacing)
        self.sample_radius = self.r_max * math.sqrt(1.0 + self.eps)

        polygons = [shapely.from_wkb(shapely.to_wkb(z)) for z in _zones(zones)]  # private copies, prepared below
        for poly in polygons:
            shapely.prepare(poly)
        self.zones: tuple[Polygon, ...] = tuple(polygons)
        self._zone_array = np.array(polygons, dtype=object)
        self._union = shapely.union_all(polygons) if polygons else Polygon()
        shapely.prepare(self._union)
        self._samples = [_segmentized(poly, self.spacing) for poly in polygons]
        self.ellipses: tuple[Ellipse, ...] = tuple(bounding_ellipse(poly, self.ellipse_margin) for poly in polygons)
        rings = []
        for ellipse in self.ellipses:
            a, b = ellipse.semi_axes
            perimeter = math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))  # Ramanujan's approximation
            points = ellipse.boundary_points(max(64, math.ceil(perimeter / step)))
            free = shapely.distance(self._union, shapely.points(points)) >= self.clearance
            rings.append(_make_ring(points, free))
        self._rings = rings
        self._ring_free = tuple(np.flatnonzero(ring.free) for ring in rings)
        # what _nearest_boundary_point measures against, built once instead of per call (same coordinates)
        self._boundaries = tuple(_zone_boundary(poly) for poly in polygons)
        # remembered answers where a hit saves real work (measured: ~0.2 and ~0.1 ms per env step of 3 pursuers)
        self._samples_memo, self._clear_memo = _Memo(16), _Memo(8)

    # --- small geometric queries -----------------------------------------------------------------------------

    def line_of_sight(self, p: np.ndarray, q: np.ndarray) -> bool:
        """``los(p, q)`` against the planner's zones (prepared)."""
        return self._visible(_point("p", p), _point("q", q))

    def _visible(self, p: np.ndarray, q: np.ndarray) -> bool:
        """:meth:`line_of_sight` for checked float64 points."""
        return _los_pair(p, q, self.zones)

    def clearance_of(self, point: np.ndarray) -> float:
        """Distance from ``point`` to the nearest zone (0 inside a zone; inf without zones)."""
        if not self.zones:
            return math.inf
        return float(self._union.distance(Point(_point("point", point))))

    def _in_zone(self, point: np.ndarray) -> int | None:
        """The first zone holding ``point`` (closed), or None."""
        for k, zone in enumerate(self.zones):
            if shapely.intersects_xy(zone, point[0], point[1]):
                return k
        return None

    def _clear(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Whether each segment keeps at least ``clearance`` from every zone (implies line of sight); (n,) bool."""
        starts, ends = np.broadcast_arrays(np.atleast_2d(starts), np.atleast_2d(ends))
        out = np.zeros(len(starts), dtype=bool)
        proper = np.linalg.norm(starts - ends, axis=1) > _POINT_LIKE
        test = proper & ~self._surely_blocked(starts, ends)  # the others stay "not clear"
        if test.any():
            lines = shapely.linestrings(np.stack([starts[test], ends[test]], axis=1))
            out[test] = ~shapely.dwithin(self._union, lines, self.clearance)
        if not proper.all():
            pts = shapely.points(starts[~proper])
            out[~proper] = ~shapely.dwithin(self._union, pts, self.clearance)
        return out

    def _surely_blocked(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Segments (n,) that certainly come closer than ``clearance`` to a zone: their midpoint is in a closed zone.
        For them :meth:`_clear` answers False without asking shapely's ``dwithin`` (the common case of a segment
        crossing a zone: it halves the ``dwithin`` work of a detour search).

        Why that is the answer ``dwithin`` gives: the computed midpoint is within ``2u (|s| + |e|)`` (``u`` the unit
        round-off, ``s``, ``e`` the segment's ends) of the exact segment and ``intersects_xy`` is an exact predicate
        (robust orientation tests), so the segment's distance to the zones is below ``1e-15 max(1, M)`` (``M`` the
        largest coordinate); GEOS then reports an intersection or a distance of that order, far below ``clearance``.
        Only used while ``clearance > 1e-6 max(1, M)``.
        """
        if len(starts) == 0 or not self.zones:
            return np.zeros(len(starts), dtype=bool)
        if self.clearance <= 1e-6 * max(1.0, float(np.abs(starts).max()), float(np.abs(ends).max())):
            return np.zeros(len(starts), dtype=bool)
        mid = starts + 0.5 * (ends - starts)
        return shapely.intersects_xy(self._union, mid[:, 0], mid[:, 1])

    def _clear_to(self, k: int, e: np.ndarray) -> np.ndarray:
        """``_clear(free points of ring k, e)``, remembered per (k, e): the pursuers of a step share the evader."""
        return self._clear_memo.get((k, e.tobytes()), lambda: self._clear(self._rings[k].points[self._ring_free[k]], e))

    def boundary_samples(self, center: np.ndarray) -> np.ndarray:
        """The samples ``v_kappa`` within ``r_max sqrt(1 + eps)`` of ``center``, shape (n, 2)."""
        return self._samples_at(_point("center", center)).copy()

    def _samples_at(self, center: np.ndarray) -> np.ndarray:
        """:meth:`boundary_samples` for a checked float64 point, remembered (read-only): the reuse check, the SDP and
        the other pursuers' calls of a step often need the samples around the same point."""
        return self._samples_memo.get(
            center.tobytes(), lambda: _samples_near(self.zones, self._samples, center, self.sample_radius, self._boundaries)
        )

    def ellipse_valid(self, Q: np.ndarray, evader: np.ndarray, pursuer: np.ndarray) -> bool:
        """Whether ``Q`` centred at ``evader`` satisfies the constraints of (2) for this planner's boundary samples
        and ``pursuer`` (the check :class:`SafetyEllipsoidSDP` applies to its own solutions)."""
        samples = self._samples_at(_point("center", evader))
        d = samples - evader
        if len(d) and float(np.min(np.einsum("ij,jk,ik->i", d, Q, d))) < (1.0 + self.eps) * (1.0 - _CHECK_TOL):
            return False
        dp = np.asarray(pursuer, dtype=float) - evader
        return float(dp @ Q @ dp) <= (1.0 - self.eps) * (1.0 + _CHECK_TOL)

    def safety_ellipsoid(self, evader: np.ndarray, pursuer: np.ndarray) -> np.ndarray | None:
        """The SDP (2) centred at ``evader`` with this planner's zones, radii and margin."""
        samples = self._samples_at(_point("center", evader))
        return safety_ellipsoid(evader, pursuer, samples, self.r_min, self.r_max, self.eps)

    # --- Procedure 1 ---------------------------------------------------------------------------------------------

    def proximity(self, pursuer: np.ndarray, evader: np.ndarray) -> np.ndarray:
        """Procedure 1 as the paper states it: the dummy evader for ``line(pursuer, evader)``.

        If the segment keeps at least ``clearance`` from every zone, the evader itself; otherwise, with ``x_z`` the
        point of the zone nearest to the segment, the free point of that zone's ``E_Z`` nearest to ``x_z`` with
        ``los(x_z, e_z)``; the evader itself when there is no such point.

        :param pursuer: shape (2,).
        :param evader: shape (2,).
        :returns: shape (2,).
        """
        p, e = _point("pursuer", pursuer), _point("evader", evader)
        found = self._too_close(p, e)
        return e if found is None else self._nearest_visible_ring_point(found[0], found[1], e)

    def _too_close(self, p: np.ndarray, e: np.ndarray) -> tuple[int, np.ndarray] | None:
        """``(k, x_z)`` of Procedure 1's step 2 when ``line(p, e)`` is closer than ``clearance`` to zone k, else None."""
        if not self.zones:
            return None
        seg = shapely.linestrings(np.array([p, e])) if np.linalg.norm(p - e) > _POINT_LIKE else shapely.points(p)
        dist = shapely.distance(self._zone_array, seg)
        k = int(np.argmin(dist))
        if dist[k] >= self.clearance:
            return None
        return k, shapely.get_coordinates(shapely.shortest_line(self.zones[k], seg))[0]

    def _nearest_visible_ring_point(self, k: int, x: np.ndarray, default: np.ndarray) -> np.ndarray:
        """Step 6: the free point of ring ``k`` nearest to ``x`` with ``los(x, .)``; ``default`` if there is none."""
        i = self._nearest_visible_ring_index(k, x)
        return default if i is None else self._rings[k].points[i].copy()

    def _nearest_visible_ring_index(self, k: int, x: np.ndarray) -> int | None:
        ring = self._rings[k]
        candidates = np.flatnonzero(ring.free)
        order = candidates[np.argsort(np.linalg.norm(ring.points[candidates] - x, axis=1), kind="stable")]
        for chunk in np.array_split(order, max(1, math.ceil(len(order) / 16))):
            ok = _los(np.broadcast_to(x, (len(chunk), 2)), ring.points[chunk], self.zones)
            if ok.any():
                return int(chunk[int(np.argmax(ok))])
        return None

    # --- steps 12-15 and the detour ------------------------------------------------------------------------------

    def _first_obstacle(self, p: np.ndarray, e: np.ndarray) -> int:
        """Step 12: the zone whose interior ``line(p, e)`` meets nearest to ``p``."""
        seg = shapely.linestrings(np.array([p, e]))
        start = shapely.points(p)
        best, best_d = 0, math.inf
        for k, zone in enumerate(self.zones):
            if zone.intersects(seg) and not zone.touches(seg):
                d = start.distance(zone.intersection(seg))
                if d < best_d:
                    best, best_d = k, d
        return best

    def _arc_search(self, p: np.ndarray, k: int, e: np.ndarray) -> np.ndarray | None:
        """Steps 13-15: from the point of ring ``k`` nearest to ``e``, the nearest (in arc) free point ``p`` sees."""
        ring = self._rings[k]
        z = int(np.argmin(np.linalg.norm(ring.points - e, axis=1)))
        free = np.flatnonzero(ring.free)
        if len(free) == 0:
            return None
        arc = np.abs(ring.arc[free] - ring.arc[z])
        arc = np.minimum(arc, ring.length - arc)  # the shorter of the CW and CCW arcs from z
        order = free[np.argsort(arc, kind="stable")]
        visible = _los(np.broadcast_to(p, (len(order), 2)), ring.points[order], self.zones)
        clear = np.zeros(len(order), dtype=bool)
        clear[visible] = self._clear(p, ring.points[order[visible]])
        for ok in (clear, visible):
            if ok.any():
                return ring.points[order[int(np.argmax(ok))]].copy()
        return None

    def _route(self, p: np.ndarray, k: int, e: np.ndarray) -> np.ndarray | None:
        """The detour: first waypoint ``a`` of the shortest route ``p -> a -> (along ring k) -> g -> e``, or None."""
        ring = self._rings[k]
        free = self._ring_free[k]
        if len(free) == 0:
            return None
        start = free[self._clear(p, ring.points[free])]
        if len(start) == 0:
            return None
        goal = free[self._clear_to(k, e)]
        if len(goal) == 0:  # e is too close to the zone (a coverage target on its boundary): step 6's point
            g = self._nearest_visible_ring_index(k, e)
            goal = np.array([free[np.argmin(np.linalg.norm(ring.points[free] - e, axis=1))] if g is None else g])
        cost = (
            np.linalg.norm(ring.points[start] - p, axis=1)[:, None]
            + _ring_distance(ring, start, goal)
            + np.linalg.norm(ring.points[goal] - e, axis=1)[None, :]
        )
        best = int(np.argmin(cost))
        if not np.isfinite(cost.flat[best]):
            return None
        return ring.points[start[best // cost.shape[1]]].copy()

    # --- Algorithm 1 ---------------------------------------------------------------------------------------------

    def plan(self, pursuer: np.ndarray, target: np.ndarray, reuse: np.ndarray | None = None) -> PlanResult:
        """Algorithm 1 for one pursuer: the dummy evader ``e_i*`` and ``Q_eps``.

        :param pursuer: ``p_i(k)``, shape (2,).
        :param target: the pursuer's target evader ``e_i(k)``, shape (2,) (the evader, or a coverage target).
        :param reuse: optional ``Q_eps`` from the previous step: where the SDP (2) would be solved, this matrix is
            used instead if it satisfies (2)'s constraints there (every boundary sample outside by the margin, the
            pursuer inside; its eigenvalue bounds do not depend on the centre).  A feasible point of (2), though not
            its minimum-trace one; it keeps the ellipse's shape steady from step to step and skips the solve.
        :returns: a :class:`PlanResult`; see the class docstring for the guarantees and fallbacks.
        """
        p, e_star = _point("pursuer", pursuer), _point("target", target).copy()
        if self._in_zone(p) is not None:
            return PlanResult(self._escape_point(p), None, 0, 0, "escape", "pursuer_in_zone")
        reason = "outer_cap"
        for it in range(1, self.max_outer + 1):
            k = self._in_zone(e_star)
            if k is not None:  # steps 5-6
                e_star = _nearest_boundary_point(self.zones[k], e_star, self._boundaries[k])
            if self._visible(p, e_star):  # steps 8-10
                found = self._too_close(p, e_star)
                if found is not None:
                    waypoint = self._route(p, found[0], e_star) if self.detour else None
                    e_star = waypoint if waypoint is not None else self._nearest_visible_ring_point(*found, e_star)
            if not self._visible(p, e_star):  # steps 11-16
                r = self._first_obstacle(p, e_star)
                x = self._route(p, r, e_star) if self.detour else None
                x = self._arc_search(p, r, e_star) if x is None else x
                if x is None:
                    reason = "no_visible_point"
                    break
                e_star = self.proximity(p, x)
                continue
            for b in range(self.max_backoff + 1):  # steps 18-25
                Q = reuse if reuse is not None and self.ellipse_valid(reuse, e_star, p) else self.safety_ellipsoid(e_star, p)
                if Q is not None:
                    if self._in_zone(e_star) is None and self._visible(p, e_star):
                        return PlanResult(e_star, Q, it, b)
                    break  # not expected (the points tried lie on a visible segment): fall back defensively
                e_star = self.theta_p * p + (1.0 - self.theta_p) * e_star
            reason = "backoff_cap"
            break
        return self._fallback(p, reason, it)

    def _fallback(self, p: np.ndarray, reason: str, iterations: int) -> PlanResult:
        backoffs = self.max_backoff if reason == "backoff_cap" else 0
        if self.clearance_of(p) < self.clearance:
            nearest = np.array(shapely.get_coordinates(shapely.shortest_line(self._union, Point(p)))[0])
            away = p - nearest
            norm = float(np.linalg.norm(away))
            if norm > 0:
                t = nearest + self.clearance * away / norm
                if self.clearance_of(t) >= self.sdp_clearance and self.line_of_sight(p, t):
                    return PlanResult(t, self.safety_ellipsoid(t, p), iterations, backoffs, "retreat", reason)
        return PlanResult(p.copy(), self.safety_ellipsoid(p, p), iterations, backoffs, "hold", reason)

    def _escape_point(self, p: np.ndarray) -> np.ndarray:
        """The first point keeping ``clearance`` from every zone on rings of growing radius around ``p``.

        Radii grow from ``clearance / 4`` by a factor 1.5, 64 directions each, up to a radius beyond which every point
        of the ring is more than ``clearance`` from the zones' bounding box, so the search always ends with a point.
        """
        x0, y0, x1, y1 = self._union.bounds
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        r_last = float(np.max(np.linalg.norm(corners - p, axis=1))) + 2.0 * self.clearance
        angles = 2.0 * np.pi * np.arange(64) / 64
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        radius = self.clearance / 4.0
        while True:
            radius = min(radius, r_last)
            ring = p + radius * directions
            ok = ~shapely.dwithin(self._union, shapely.points(ring), self.clearance)
            if np.any(ok):
                return ring[int(np.argmax(ok))]
            if radius >= r_last:  # pragma: no cover - unreachable: that ring is outside the zones' bounding box
                return ring[0]
            radius *= 1.5


_PLANNER_CACHE: dict[tuple, Planner] = {}
_PLANNER_CACHE_SIZE = 8


def plan(
    pursuer: np.ndarray,
    target: np.ndarray,
    zones: Polygon | Sequence[Polygon],
    r_min: float = DEFAULT_R_MIN,
    r_max: float = DEFAULT_R_MAX,
    eps: float = DEFAULT_EPS,
    **options: Any,
) -> PlanResult:
    """Algorithm 1 as a function: :meth:`Planner.plan` with a cached :class:`Planner` for these zones and options.

    Planners are cached (the last 8) by the zones' WKB and the parameters, so calling this every control step costs
    the planning only.

    :param pursuer: shape (2,).
    :param target: shape (2,).
    :param zones: a Polygon or a sequence of Polygons.
    :param r_min: see :class:`Planner`.
    :param r_max: see :class:`Planner`.
    :param eps: see :class:`Planner`.
    :param options: further keyword arguments of :class:`Planner` (spacing, theta_p, clearance, max_outer, ...).
    """
    items = _zones(zones)
    key = (tuple(shapely.to_wkb(z) for z in items), float(r_min), float(r_max), float(eps), tuple(sorted(options.items())))
    planner = _PLANNER_CACHE.get(key)
    if planner is None:
        planner = Planner(items, r_min, r_max, eps, **options)
        if len(_PLANNER_CACHE) >= _PLANNER_CACHE_SIZE:
            _PLANNER_CACHE.pop(next(iter(_PLANNER_CACHE)))
        _PLANNER_CACHE[key] = planner
    return planner.plan(pursuer, target)
