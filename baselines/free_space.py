"""The free space around a fixed set of no-fly zones, with a clearance: the geometry Algorithm 1 asks about.

A :class:`FreeSpace` prepares the zones once and answers the planner's questions: which zone holds a point, how far
a point is from the zones, whether a segment keeps the clearance from every zone, which zone a segment crosses
first, which zone a segment comes closer to than the clearance and where (Procedure 1's ``x_z``), the boundary
samples ``v_kappa`` around a point, and where a pursuer that stands in or next to a zone can step out.

Conventions: points are float64 numpy arrays in metres, shape (2,) or (n, 2), already checked by the caller; zones
are shapely Polygons, and free space means outside every closed zone.  The per-step questions are answered by the
compiled kernels of :mod:`baselines.zone_kernels` and :mod:`baselines.segment_kernels` on the zones' edge table (with
their touching rule: a point within ~1e-12 of a boundary, relative, is on it); shapely builds the data once and
answers the rare stepping-out questions.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from . import segment_kernels as sk
from . import zone_kernels as zk
from .zone_kernels import ZoneTable, sample_table
from .zone_queries import samples_within, segmentized

__all__ = ["FreeSpace", "Memo"]


class Memo:
    """The last ``size`` results of a pure function, keyed by the exact bytes of its float64 inputs (FIFO).

    Algorithm 1 asks the same costly geometric questions several times in one call (the boundary samples of the
    same dummy evader for the reuse check and for the SDP) and across the pursuers of one control step (the clear
    ring points towards the same evader).  A key is the exact float64 bytes of the inputs, so a hit returns
    precisely what the computation would return; a point that is equal but differently represented (``-0.0`` for
    ``0.0``) is merely a miss.  Cached arrays are made read-only so that no caller can alter a later answer.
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


class FreeSpace:
    """The complement of the zones, with the clearance a planned segment must keep from them.

    :param zones: the no-fly zones, already checked (private prepared copies are kept).
    :param clearance: the distance a clear segment keeps from every zone, metres (> 0).
    :param spacing: boundary sample spacing, metres (> 0).
    :param sample_radius: radius of the boundary samples :meth:`samples` returns, metres (> 0).
    """

    def __init__(self, zones: Sequence[Polygon], clearance: float, spacing: float, sample_radius: float):
        polygons = [shapely.from_wkb(shapely.to_wkb(z)) for z in zones]  # private copies, prepared below
        for poly in polygons:
            shapely.prepare(poly)
        self.zones: tuple[Polygon, ...] = tuple(polygons)
        self.union = shapely.union_all(polygons) if polygons else Polygon()
        shapely.prepare(self.union)
        self.clearance = clearance
        self.sample_radius = sample_radius
        self.table = ZoneTable.from_polygons(polygons)
        self._edges, self._zone_start = self.table.edges, self.table.zone_start
        self.sample_points, self.sample_start = sample_table([segmentized(poly, spacing) for poly in polygons])
        self._samples_memo = Memo(16)

    # --- points ----------------------------------------------------------------------------------------------

    def holder(self, at: np.ndarray) -> int | None:
        """The first zone holding the point ``at`` (closed), or None."""
        k = zk.holder(float(at[0]), float(at[1]), self._edges, self._zone_start)
        return None if k < 0 else k

    def distance(self, at: np.ndarray) -> float:
        """Distance from the point ``at`` to the nearest zone (0 inside a zone; inf without zones)."""
        return float(zk.distance(float(at[0]), float(at[1]), self._edges, self._zone_start))

    def nearest_boundary_point(self, k: int, at: np.ndarray) -> np.ndarray:
        """The point of zone ``k``'s boundary nearest to ``at`` (the first edge wins on ties)."""
        return np.array(zk.nearest_boundary_point(k, float(at[0]), float(at[1]), self._edges, self._zone_start))

    def samples(self, center: np.ndarray) -> np.ndarray:
        """The samples ``v_kappa`` within ``sample_radius`` of ``center``, shape (n, 2), read-only and remembered:
        the reuse check, the SDP and the other pursuers of a step often need the samples around the same point."""
        return self._samples_memo.get(
            center.tobytes(),
            lambda: samples_within(self.table, self.sample_points, self.sample_start, center, self.sample_radius),
        )

    # --- segments --------------------------------------------------------------------------------------------

    def visible(self, p: np.ndarray, q: np.ndarray) -> bool:
        """``los(p, q)``: ``line(p, q)`` meets no zone's interior."""
        return bool(sk.visible(float(p[0]), float(p[1]), float(q[0]), float(q[1]), self._edges, self._zone_start))

    def clear(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """Whether each segment keeps more than ``clearance`` from every zone (implies line of sight); (n,) bool.
        A point-like segment (length <= ``zone_kernels.POINT_LIKE``) is its start point."""
        shape = np.broadcast_shapes(np.shape(np.atleast_2d(starts)), np.shape(np.atleast_2d(ends)))
        starts, ends = np.broadcast_to(starts, shape), np.broadcast_to(ends, shape)  # read-only views
        out = np.zeros(len(starts), dtype=bool)
        sk.clear_many(starts, ends, self.clearance, self._edges, self._zone_start, out)
        return out

    def too_close(self, p: np.ndarray, e: np.ndarray) -> tuple[int, np.ndarray] | None:
        """Procedure 1's step 2 and test: ``(k, x_z)`` when ``line(p, e)`` comes closer than ``clearance`` to a zone,
        ``k`` the nearest zone and ``x_z`` its point nearest to the segment; None when the segment keeps clear."""
        k, x, y = sk.too_close(
            float(p[0]), float(p[1]), float(e[0]), float(e[1]), self.clearance, self._edges, self._zone_start
        )
        return None if k < 0 else (k, np.array([x, y]))

    def first_obstacle(self, p: np.ndarray, e: np.ndarray) -> int:
        """Algorithm 1's step 12: the zone whose interior ``line(p, e)`` meets nearest to ``p`` (0 if none does)."""
        return int(sk.first_obstacle(float(p[0]), float(p[1]), float(e[0]), float(e[1]), self._edges, self._zone_start))

    # --- stepping out ----------------------------------------------------------------------------------------

    def retreat_point(self, p: np.ndarray) -> np.ndarray | None:
        """``p`` moved away from its nearest zone point to distance ``clearance`` from it; None when ``p`` already keeps
        ``clearance`` or lies on a zone (no direction away)."""
        if self.distance(p) >= self.clearance:
            return None
        nearest = np.array(shapely.get_coordinates(shapely.shortest_line(self.union, Point(p)))[0])
        away = p - nearest
        norm = float(np.linalg.norm(away))
        return nearest + self.clearance * away / norm if norm > 0 else None

    def escape_point(self, p: np.ndarray) -> np.ndarray:
        """The first point keeping ``clearance`` from every zone on rings of growing radius around ``p``.

        Radii grow from ``clearance / 4`` by a factor 1.5, 64 directions each, up to a radius beyond which every point
        of the ring is more than ``clearance`` from the zones' bounding box, so the search always ends with a point.
        """
        x0, y0, x1, y1 = self.union.bounds
        corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        r_last = float(np.max(np.linalg.norm(corners - p, axis=1))) + 2.0 * self.clearance
        angles = 2.0 * np.pi * np.arange(64) / 64
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        radius = self.clearance / 4.0
        while True:
            radius = min(radius, r_last)
            ring = p + radius * directions
            ok = ~shapely.dwithin(self.union, shapely.points(ring), self.clearance)
            if np.any(ok):
                return ring[int(np.argmax(ok))]
            if radius >= r_last:  # pragma: no cover - unreachable: that ring is outside the zones' bounding box
                return ring[0]
            radius *= 1.5
