"""Batched geometry queries against the no-fly zones.

Zones stay shapely polygons (prepared, so ``shapely.contains_xy`` answers many points at once); the queries shapely
has no batched form for (nearest boundary point, ray casting, segment crossing) run in numpy over the zones' edges.
Every function takes points of shape (..., 2) and keeps the leading shape.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon

_EPS = 1e-12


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
        starts, ends, owner = [], [], []
        for k, poly in enumerate(self.polygons):
            ring = np.asarray(poly.exterior.coords)
            starts.append(ring[:-1])
            ends.append(ring[1:])
            owner.append(np.full(len(ring) - 1, k))
        self.edge_start = np.concatenate(starts) if starts else np.zeros((0, 2))
        self.edge_end = np.concatenate(ends) if ends else np.zeros((0, 2))
        self.edge_zone = np.concatenate(owner) if owner else np.zeros(0, dtype=int)
        self.edge_vec = self.edge_end - self.edge_start
        self.edge_len2 = np.maximum(np.einsum("ij,ij->i", self.edge_vec, self.edge_vec), _EPS)
        self._edge_unit = self.edge_vec / self.edge_len2[:, None]  # e / |e|^2: projection onto an edge in one multiply
        # the same, split by coordinate once, for the hot loops
        self._ax, self._ay = self.edge_start[:, 0].copy(), self.edge_start[:, 1].copy()
        self._ex, self._ey = self.edge_vec[:, 0].copy(), self.edge_vec[:, 1].copy()
        self._ux, self._uy = self._edge_unit[:, 0].copy(), self._edge_unit[:, 1].copy()
        self._ray_cache: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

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
        flat = points.reshape(-1, 2)
        px, py = flat[:, :1], flat[:, 1:]  # (P, 1) against the edges (E,)
        rx, ry = self._ax - px, self._ay - py  # (P, E): edge start relative to the point
        t = np.minimum(np.maximum(-(rx * self._ux + ry * self._uy), 0.0), 1.0)
        dx = rx + t * self._ex
        dy = ry + t * self._ey
        d2 = dx * dx + dy * dy
        best = d2.argmin(axis=1)
        rows = np.arange(len(flat))
        vector = np.stack([dx[rows, best], dy[rows, best]], axis=-1).reshape(*lead, 2)
        distance = np.sqrt(d2[rows, best]).reshape(lead)
        if inside is None:
            inside = self.inside(points)
        distance = np.where(inside, -distance, distance)
        np.clip(distance, -self.sensor_range, self.sensor_range, out=distance)
        return vector, distance

    def ray_ranges(self, points: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Distance along each unit direction (K, 2) to the first zone edge, capped at ``sensor_range``; (..., K)."""
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        n_rays = len(directions)
        if not self.polygons or n_rays == 0:
            return np.full((*lead, n_rays), self.sensor_range)
        valid, inverse, d = self._rays(directions)  # (K, E), (K, E), (K, 2)
        rx = (self._ax - points[..., :1])[..., None, :]  # (..., 1, E)
        ry = (self._ay - points[..., 1:])[..., None, :]
        s = (rx * self._ey - ry * self._ex) * inverse  # (..., K, E)
        t = (rx * d[:, 1:] - ry * d[:, :1]) * inverse
        hit = valid & (s >= 0.0) & (t >= 0.0) & (t <= 1.0)
        return np.minimum(np.where(hit, s, np.inf).min(axis=-1), self.sensor_range)

    def _rays(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per ray set, what does not depend on the origin: non-parallel mask and 1 / (d x e), both (K, E)."""
        key = directions.tobytes()
        if key not in self._ray_cache:
            d = np.asarray(directions, dtype=float)
            denom = d[:, None, 0] * self.edge_vec[:, 1] - d[:, None, 1] * self.edge_vec[:, 0]
            valid = np.abs(denom) >= _EPS
            self._ray_cache[key] = (valid, 1.0 / np.where(valid, denom, 1.0), d)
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
        """Whether the segment from p to q (shapes broadcast to (..., 2)) crosses no zone: neither end inside a zone
        and no zone edge crossed, shape (...)."""
        p, q = np.broadcast_arrays(np.asarray(p, dtype=float), np.asarray(q, dtype=float))
        lead = p.shape[:-1]
        if not self.polygons:
            return np.ones(lead, dtype=bool)
        s, t, valid = self._edge_crossings(p, q - p)
        crosses = (valid & (s >= 0) & (s <= 1) & (t >= 0) & (t <= 1)).any(axis=-1)
        return ~(crosses | self.inside(p) | self.inside(q))


def ray_directions(n_rays: int) -> np.ndarray:
    """Unit vectors at angles 2 pi k / n_rays (the first along +x), shape (n_rays, 2)."""
    angles = 2 * np.pi * np.arange(n_rays) / max(n_rays, 1)
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)
