"""Batched geometry queries against the no-fly zones and the evader's goals.

Zones stay shapely polygons (prepared, so ``shapely.intersects_xy`` answers many points at once).  The queries shapely
has no batched form for are computed over the zones' edges: the nearest boundary point and ray casting by the
compiled kernels of ``pursuit_env.kernels``, segment crossing in numpy.
Every function takes points of shape (..., 2) and keeps the leading shape.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

from . import kernels
from .scenario import is_disc

_EPS = 1e-12
_POINT_LIKE = 1e-12  # segments shorter than this (m) are their start point, as in baselines.zone_queries
_SLACK = 1e-9  # edge-crossing parameters this far outside [0, 1] still send a segment to the exact predicates


class ZoneMap:
    """The zones of a scenario, with their edges as arrays.

    :param polygons: the no-fly zones (simple, possibly non-convex, disjoint).
    :param sensor_range: cap on range readings and reported distances (m); returned when there is no zone.
    """

    def __init__(self, polygons: Sequence[Polygon], sensor_range: float) -> None:
        self.polygons = tuple(polygons)
        self.sensor_range = float(sensor_range)
        for poly in self.polygons:
            shapely.prepare(poly)
        self.union = shapely.union_all(self.polygons) if self.polygons else Polygon()
        shapely.prepare(self.union)
        rings = [np.asarray(poly.exterior.coords) for poly in self.polygons]
        self.edge_start = np.concatenate([ring[:-1] for ring in rings]) if rings else np.zeros((0, 2))
        self.edge_end = np.concatenate([ring[1:] for ring in rings]) if rings else np.zeros((0, 2))
        self.edge_vec = self.edge_end - self.edge_start
        self.edge_len2 = np.maximum(np.einsum("ij,ij->i", self.edge_vec, self.edge_vec), _EPS)
        # the kernels' edge table (pursuit_env.kernels): start, vector, and vector / |e|^2 (projection in one multiply)
        self.edges = np.ascontiguousarray(np.hstack([self.edge_start, self.edge_vec, self.edge_vec / self.edge_len2[:, None]]))
        self._ray_cache: dict[bytes, np.ndarray] = {}

    @property
    def n_zones(self) -> int:
        return len(self.polygons)

    def inside(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies in a zone (interior or boundary), shape (...)."""
        points = np.asarray(points, dtype=float)
        if not self.polygons:
            return np.zeros(points.shape[:-1], dtype=bool)
        return shapely.intersects_xy(self.union, points[..., 0], points[..., 1])

    def zone_index(self, points: np.ndarray) -> np.ndarray:
        """Index of the zone containing each point, -1 in free space, shape (...)."""
        points = np.asarray(points, dtype=float)
        out = np.full(points.shape[:-1], -1, dtype=int)
        for k, poly in enumerate(self.polygons):
            out[shapely.intersects_xy(poly, points[..., 0], points[..., 1])] = k
        return out

    def nearest_boundary(self, points: np.ndarray, inside: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The vector from each point to its nearest zone-boundary point, and the signed distance.

        Returns ``(vector, distance)`` with shapes (..., 2) and (...); the distance is negative inside a zone and
        both are capped at ``sensor_range`` (with no zone: vector 0, distance ``sensor_range``).  ``inside``, if
        the caller already has ``self.inside(points)``, saves computing it again.
        """
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        if not self.polygons:
            return np.zeros((*lead, 2)), np.full(lead, self.sensor_range)
        flat = np.ascontiguousarray(points.reshape(-1, 2))
        flags = self.inside(flat) if inside is None else np.ascontiguousarray(np.reshape(inside, -1), dtype=bool)
        vector, distance = np.empty((len(flat), 2)), np.empty(len(flat))
        kernels.nearest_boundary(flat, flags, self.edges, self.sensor_range, vector, distance)
        return vector.reshape(*lead, 2), distance.reshape(lead)

    def ray_ranges(self, points: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Distance along each unit direction (K, 2) to the first zone edge, capped at ``sensor_range``; (..., K)."""
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        n_rays = len(directions)
        if not self.polygons or n_rays == 0:
            return np.full((*lead, n_rays), self.sensor_range)
        flat = np.ascontiguousarray(points.reshape(-1, 2))
        ranges = np.empty((len(flat), n_rays))
        directions = np.ascontiguousarray(directions, dtype=float)
        kernels.ray_ranges(flat, self.edges, self.ray_inverse(directions), directions, self.sensor_range, ranges)
        return ranges.reshape(*lead, n_rays)

    def ray_inverse(self, directions: np.ndarray) -> np.ndarray:
        """``1 / (d x e)`` per direction (K, 2) and edge, shape (K, E), NaN where the ray is parallel to the edge
        (so that no comparison holds there); cached per direction set."""
        key = directions.tobytes()
        if key not in self._ray_cache:
            d = np.asarray(directions, dtype=float)
            denom = d[:, None, 0] * self.edge_vec[:, 1] - d[:, None, 1] * self.edge_vec[:, 0]
            valid = np.abs(denom) >= _EPS
            self._ray_cache[key] = np.ascontiguousarray(np.where(valid, 1.0 / np.where(valid, denom, 1.0), np.nan))
        return self._ray_cache[key]

    def _edge_crossings(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Solve ``o + s d = a + t e`` against every edge ``a + t e``: ``(s, t, not parallel)``, each of shape
        ``broadcast(origins, directions)[:-1] + (E,)``."""
        rel = self.edge_start - origins[..., None, :]  # (..., E, 2)
        d = directions[..., None, :]  # (..., 1, 2)
        ex, ey = self.edge_vec[:, 0], self.edge_vec[:, 1]
        denom = d[..., 0] * ey - d[..., 1] * ex
        valid = np.abs(denom) >= _EPS
        safe = np.where(valid, denom, 1.0)
        s = (rel[..., 0] * ey - rel[..., 1] * ex) / safe
        t = (rel[..., 0] * d[..., 1] - rel[..., 1] * d[..., 0]) / safe
        return s, t, valid

    def segment_clear(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Whether the segment from p to q (shapes broadcast to (..., 2)) crosses no zone, shape (...).

        "Crosses" is the paper's word for ``los``: the segment meets a zone's interior.  A segment that only touches a
        zone's boundary (runs along an edge, passes through a vertex, ends on the boundary) is clear, and a point-like
        one (length <= 1e-12) is clear unless it lies in a zone's interior.  This is the planner's reading too
        (``baselines.zone_queries.line_of_sight``, whose docstring says why touching cannot block there), so the
        env's line-of-sight sensing and the planner agree on every segment that does not come within ~1e-12 of
        touching a zone (there the planner's compiled geometry reads it as touching; here shapely decides exactly).

        A segment that meets no zone edge (both parameters of every edge crossing outside ``[0, 1]`` by more than
        1e-9) and has both ends outside the closed zones is clear; the others are decided by the same exact shapely
        predicates as the planner's (``intersects`` and not ``touches``, zone by zone).
        """
        p, q = np.broadcast_arrays(np.asarray(p, dtype=float), np.asarray(q, dtype=float))
        lead = p.shape[:-1]
        if not self.polygons:
            return np.ones(lead, dtype=bool)
        s, t, valid = self._edge_crossings(p, q - p)
        lo, hi = -_SLACK, 1.0 + _SLACK
        near = (valid & (s >= lo) & (s <= hi) & (t >= lo) & (t <= hi)).any(axis=-1) | self.inside(p) | self.inside(q)
        clear = ~near.reshape(-1)
        ask = np.flatnonzero(near)
        if len(ask):
            clear[ask] = ~self._meets_interior(p.reshape(-1, 2)[ask], q.reshape(-1, 2)[ask])
        return clear.reshape(lead)

    def _meets_interior(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each segment from ``a`` (m, 2) to ``b`` (m, 2) meets a zone's interior, by shapely's exact
        predicates; shape (m,)."""
        point_like = np.linalg.norm(a - b, axis=1) <= _POINT_LIKE
        out = np.zeros(len(a), dtype=bool)
        lines = shapely.linestrings(np.stack([a[~point_like], b[~point_like]], axis=1)) if (~point_like).any() else None
        for poly in self.polygons:
            if lines is not None:
                hit = shapely.intersects(poly, lines)
                hit[hit] = ~shapely.touches(poly, lines[hit])
                out[~point_like] |= hit
            out[point_like] |= shapely.contains_xy(poly, a[point_like, 0], a[point_like, 1])
        return out


class GoalMap:
    """The evader's goals as the compiled kernels' arrays (``pursuit_env.kernels``: ``discs``, ``bounds``, ``edges``).

    Membership is exact for discs (``|p - c|^2 <= r^2``) and counts a polygon's boundary as inside.  The env's goal
    tests (escape, goal observations, spawn clearance) run on these arrays in the compiled kernels, and ``query``
    runs the same kernels, so any caller gets the env's answer to the bit.

    :param goals: validated ``Scenario.evader_goals`` (discs ``(x, y, r)`` or polygons' vertices).
    :param goal_range: cap on reported vectors and distances (m; the env uses the arena's diagonal).
    """

    def __init__(self, goals: Sequence[tuple], goal_range: float) -> None:
        self.goals = tuple(goals)
        self.goal_range = float(goal_range)
        discs, bounds, rows = np.zeros((len(self.goals), 3)), [0], []
        for g, goal in enumerate(self.goals):
            count = 0
            if is_disc(goal):
                discs[g] = goal
            else:  # a polygon: its edges, closing the ring
                start = np.asarray(goal, dtype=float)
                end = np.roll(start, -1, axis=0)
                vec = end - start
                len2 = np.maximum(np.einsum("ij,ij->i", vec, vec), _EPS)
                rows.append(np.hstack([start, vec, vec / len2[:, None], end]))
                count = len(start)
            bounds.append(bounds[-1] + count)
        self.discs = np.ascontiguousarray(discs)
        self.bounds = np.array(bounds, dtype=np.int64)
        self.edges = np.ascontiguousarray(np.concatenate(rows)) if rows else np.zeros((0, 8))

    @property
    def n_goals(self) -> int:
        return len(self.goals)

    def query(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(vector, distance, inside)`` of shapes (..., G, 2), (..., G), (..., G): the vector from each point to the
        nearest point of each goal, its length (both 0 inside, both capped at ``goal_range``), and membership."""
        points = np.asarray(points, dtype=float)
        lead, G = points.shape[:-1], self.n_goals
        flat = np.ascontiguousarray(points.reshape(-1, 2))
        vector, distance, inside = np.empty((len(flat), G, 2)), np.empty((len(flat), G)), np.empty((len(flat), G), bool)
        if G:
            kernels.goal_queries(flat, self.discs, self.bounds, self.edges, self.goal_range, vector, distance, inside)
        return vector.reshape(*lead, G, 2), distance.reshape(*lead, G), inside.reshape(*lead, G)

    def reached(self, points: np.ndarray) -> np.ndarray:
        """Whether each point lies inside or on some goal, shape (...)."""
        return self.query(points)[2].any(axis=-1)


def ray_directions(n_rays: int) -> np.ndarray:
    """Unit vectors at angles 2 pi k / n_rays (the first along +x), shape (n_rays, 2)."""
    angles = 2 * np.pi * np.arange(n_rays) / max(n_rays, 1)
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)
