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
_RAY_CHUNK = 1 << 16  # elements per (rays, edges, points) buffer in ray casting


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
        # the same split by coordinate into columns (E, 1), once: the hot loops work on (edges, points) arrays, points
        # innermost, so that numpy's inner loops run over the (many) points rather than over the (few) edges
        self._axc, self._ayc = self.edge_start[:, :1].copy(), self.edge_start[:, 1:].copy()
        self._exc, self._eyc = self.edge_vec[:, :1].copy(), self.edge_vec[:, 1:].copy()
        self._uxc, self._uyc = self._edge_unit[:, :1].copy(), self._edge_unit[:, 1:].copy()
        self._ray_cache: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._ray_buffers: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}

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
        rx, ry = self._relative(flat)
        vector, distance = self._nearest(rx, ry)
        if inside is None:
            inside = self.inside(points)
        return vector.reshape(*lead, 2), self._signed(distance, np.reshape(inside, -1)).reshape(lead)

    def _relative(self, flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each edge start relative to each point, ``(rx, ry)`` of shape (E, P), for points (P, 2)."""
        return self._axc - flat[:, 0], self._ayc - flat[:, 1]

    def _nearest(self, rx: np.ndarray, ry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """From ``_relative``: the vector to the nearest boundary point (P, 2) and the unsigned distance (P,)."""
        t = rx * self._uxc
        t += ry * self._uyc
        np.negative(t, out=t)
        np.maximum(t, 0.0, out=t)
        np.minimum(t, 1.0, out=t)
        dx = t * self._exc
        dx += rx
        dy = np.multiply(t, self._eyc, out=t)
        dy += ry
        d2 = dx * dx
        d2 += dy * dy
        n_points = rx.shape[1]
        best = d2.argmin(axis=0)
        best *= n_points
        best += np.arange(n_points)
        vector = np.empty((n_points, 2))
        vector[:, 0] = dx.ravel()[best]
        vector[:, 1] = dy.ravel()[best]
        return vector, np.sqrt(d2.ravel()[best])

    def _signed(self, distance: np.ndarray, inside: np.ndarray) -> np.ndarray:
        """The unsigned ``distance`` made negative ``inside`` a zone and capped at ``sensor_range`` (in place)."""
        np.negative(distance, out=distance, where=inside)
        np.clip(distance, -self.sensor_range, self.sensor_range, out=distance)
        return distance

    def ray_ranges(self, points: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """Distance along each unit direction (K, 2) to the first zone edge, capped at ``sensor_range``; (..., K)."""
        points = np.asarray(points, dtype=float)
        lead = points.shape[:-1]
        n_rays = len(directions)
        if not self.polygons or n_rays == 0:
            return np.full((*lead, n_rays), self.sensor_range)
        rx, ry = self._relative(points.reshape(-1, 2))
        return np.ascontiguousarray(self._ranges(rx, ry, directions).T).reshape(*lead, n_rays)

    def _ranges(self, rx: np.ndarray, ry: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """From ``_relative``: the range along each direction, shape (K, P) (zones present, K > 0).

        Per ray, edge and point: ``s = (r x e) / (d x e)`` along the ray and ``t = (r x d) / (d x e)`` along the
        edge; a hit needs ``s >= 0`` and ``0 <= t <= 1``.  The (K, E, P) work runs in chunks of points through
        reused buffers, so it stays in cache and allocates nothing per call."""
        inverse, dx, dy = self._rays(directions)  # (K, E, 1), (K, 1, 1), (K, 1, 1)
        n_rays, n_edges = inverse.shape[:2]
        n_points = rx.shape[1]
        chunk = min(n_points, max(64, _RAY_CHUNK // (n_rays * n_edges)))
        buffers = self._ray_buffers.get((n_rays, chunk))
        if buffers is None:
            shape = (n_rays, n_edges, chunk)
            buffers = (np.empty(shape), np.empty(shape), np.empty(shape), np.empty(shape, bool), np.empty(shape, bool))
            buffers += (np.empty((n_rays, chunk)),)
            self._ray_buffers[(n_rays, chunk)] = buffers
        out = np.empty((n_rays, n_points))
        cross = rx * self._eyc
        cross -= ry * self._exc  # r x e, (E, P): the same for every ray
        for lo in range(0, n_points, chunk):
            hi = min(lo + chunk, n_points)
            m = hi - lo
            s, t, tmp, hit, ok, nearest = (b[..., :m] for b in buffers)
            cx, rxc, ryc = cross[:, lo:hi], rx[:, lo:hi], ry[:, lo:hi]
            np.multiply(cx, inverse, out=s)
            np.multiply(rxc, dy, out=t)
            np.multiply(ryc, dx, out=tmp)
            np.subtract(t, tmp, out=t)
            np.multiply(t, inverse, out=t)
            np.greater_equal(s, 0.0, out=hit)
            np.greater_equal(t, 0.0, out=ok)
            hit &= ok
            np.less_equal(t, 1.0, out=ok)
            hit &= ok
            np.minimum.reduce(s, axis=1, initial=self.sensor_range, where=hit, out=nearest)
            out[:, lo:hi] = nearest
        return out

    def _rays(self, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per ray set, what does not depend on the origin: ``1 / (d x e)`` as (K, E, 1), NaN where the ray is
        parallel to the edge (so that no comparison holds there), and the directions' x and y as (K, 1, 1)."""
        key = directions.tobytes()
        if key not in self._ray_cache:
            d = np.asarray(directions, dtype=float)
            denom = d[:, None, 0] * self.edge_vec[:, 1] - d[:, None, 1] * self.edge_vec[:, 0]
            valid = np.abs(denom) >= _EPS
            inverse = np.where(valid, 1.0 / np.where(valid, denom, 1.0), np.nan)[:, :, None]
            self._ray_cache[key] = (inverse, d[:, 0, None, None].copy(), d[:, 1, None, None].copy())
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
