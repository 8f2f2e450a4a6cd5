"""The project's boundary coverage rules: the pursuers wait on a ring around the zone, and what they cover is the
part of the zone's boundary the hiding evader can come out through.

Capture can only happen after the evader crosses the zone's boundary ``dZ_j``, at a point it chooses among those it
can have reached, ``dZ_j ∩ R_j`` (:func:`emergence_points`: the reachable part of a closed curve, sampled).  Two
rules place the pursuers on a closed curve (the waiting ring: the zone dilated by the planner's clearance) against
those points:

* :func:`boundary_lloyd`: Lloyd's iteration (Algorithm 2) in arc length along the ring, on the uniform density over
  the reachable part of the ring (Remark 1 with the density of the emergence point), or on weighted samples (the
  goal rule's density): the mean-square cost.
* :func:`boundary_minimax`: the circumcentre law of Cortes and Bullo (2005): the largest distance from the
  reachable exits to their nearest pursuer, the worst case an evader that picks where it comes out can force.
  :class:`ExitCover` is the same law for one zone with the spot-to-exit distances computed once, and its
  whole-boundary :meth:`ExitCover.placement`.

Conventions as in :mod:`baselines.area_coverage`: points are arrays of shape (2,) or (n, 2) in metres; curves are
shapely LinearRings.  All functions are pure and deterministic.
"""

from __future__ import annotations

import functools

import numpy as np
import shapely

from pursuit_env import checks

__all__ = ["ExitCover", "boundary_lloyd", "boundary_minimax", "emergence_points"]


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
    centre = checks.point("entry", entry)
    radius = checks.number("radius", radius, low=0.0)
    points, arcs = _ring_samples(ring, checks.number("spacing", spacing, low=0.0, low_open=True))
    near = _within(points, centre, radius)
    if near.any():
        return points[near], arcs[near]
    return _nearest_ring_point(ring, centre)


def _within(points: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """Which ``points`` lie within ``radius`` of ``centre`` (the selection of :func:`emergence_points`)."""
    return np.linalg.norm(points - centre, axis=1) <= radius


def _nearest_ring_point(ring: shapely.LinearRing, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`emergence_points`' answer when no sample is near: the ring point nearest ``centre`` and its arc."""
    arc = ring.project(shapely.Point(centre))
    return shapely.get_coordinates(shapely.line_interpolate_point(ring, arc)), np.array([arc])


def boundary_lloyd(
    ring: shapely.LinearRing,
    arcs: np.ndarray,
    generators: np.ndarray,
    max_iter: int = 100,
    tol: float = 1e-4,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Lloyd's iteration (Algorithm 2) on a closed curve: the density is samples at arc positions ``arcs`` (equally
    weighted, or with ``weights``), the generators live on ``ring`` and distance is arc length along it (the
    distance a pursuer on the ring travels).

    Everything happens in the arc-length coordinate ``s in [0, L)`` of the ring, circularly.  Each step assigns
    every sample to its nearest generator and moves the generator to its cell's (weighted) mean (the minimiser of
    the summed weighted squared arc distances), so the cost never increases; with equal weights, on a single arc
    the fixed point is the even partition, and on the whole ring any evenly spaced placement.  A generator whose
    cell is empty (coincident starts, e.g. pursuers that were chasing together) is moved to the sample farthest
    from every generator.

    :param ring: the closed curve the generators are held on, e.g. the boundary of the zone dilated by the
        planner's clearance (Proposition 1: the nearest points a pursuer may hold).
    :param arcs: the samples' arc positions along ``ring``, shape (m,), m >= 1 (e.g. from :func:`emergence_points`).
    :param generators: starting positions, shape (n, 2) (located on the ring by their nearest ring point).
    :param max_iter: maximum number of steps (>= 1).
    :param tol: convergence tolerance on the largest move, metres (> 0).
    :param weights: each sample's density, shape (m,), finite and > 0 (None: equal weights, the uniform density).
    :returns: ``(targets, labels)``: final positions on the ring, shape (n, 2), and each sample's generator (m,).
    """
    s_samples = np.asarray(arcs, dtype=float)
    if s_samples.ndim != 1 or not len(s_samples):
        raise ValueError(f"arcs must have shape (m,) with m >= 1, got {s_samples.shape}")
    if not np.all(np.isfinite(s_samples)):
        raise ValueError("arcs must be finite")
    w = None if weights is None else _sample_weights(weights, len(s_samples))
    g = shapely.line_locate_point(ring, shapely.points(checks.points("generators", generators, single=False)))
    steps = checks.integer("max_iter", max_iter, low=1)
    tol = checks.number("tol", tol, low=0.0, low_open=True)
    length = ring.length
    n = len(g)

    def offsets(g: np.ndarray) -> np.ndarray:  # signed circular offset of every sample from every generator
        return (s_samples[:, None] - g[None, :] + length / 2) % length - length / 2

    for _ in range(steps):
        d = offsets(g)
        labels = np.argmin(np.abs(d), axis=1)
        counts = np.bincount(labels, minlength=n)
        shift = _cell_means(labels, d[np.arange(len(labels)), labels], counts, w)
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


def _sample_weights(weights: np.ndarray, m: int) -> np.ndarray:
    """:func:`boundary_lloyd`'s ``weights`` checked: shape (m,), finite and > 0."""
    w = np.asarray(weights, dtype=float)
    if w.shape != (m,) or not np.all(np.isfinite(w)) or not np.all(w > 0):
        raise ValueError(f"weights must be finite and > 0 with the shape of arcs ({m},), got shape {w.shape}")
    return w


def _cell_means(labels: np.ndarray, offsets: np.ndarray, counts: np.ndarray, w: np.ndarray | None) -> np.ndarray:
    """Each generator's move to its cell's mean: the mean of its samples' ``offsets`` (weighted by ``w``, if
    given); 0 for an empty cell."""
    n = len(counts)
    if w is None:
        return np.bincount(labels, weights=offsets, minlength=n) / np.maximum(counts, 1)
    mass = np.bincount(labels, weights=w, minlength=n)
    return np.bincount(labels, weights=w * offsets, minlength=n) / np.where(counts > 0, mass, 1.0)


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
    points = checks.points("exits", exits, single=False)
    if not len(points):
        raise ValueError("exits must hold at least one point")
    spacing = checks.number("spacing", spacing, low=0.0, low_open=True)
    candidates, _ = _ring_samples(ring, spacing)
    distance = _distances(candidates, points)
    g = _minimax(candidates, distance, generators, spacing, max_iter, restart)
    return candidates[g].copy(), np.argmin(distance[g], axis=0)


class ExitCover:
    """:func:`boundary_minimax` of the reachable exits of one zone, with what does not change from call to call
    computed once: the waiting spots (samples of ``ring``), the exit samples (of ``boundary``, the zone's own
    boundary, as :func:`emergence_points` takes them) and the distance from every spot to every exit sample.

    ``cover(entry, radius, generators)`` gives what ``boundary_minimax(ring, emergence_points(boundary, entry,
    radius, spacing)[0], generators, spacing)`` gives, bit for bit, without recomputing the distances at every call.

    :param ring: the closed curve the generators are held on (the waiting ring).
    :param boundary: the closed curve the exits lie on (the zone's exterior).
    :param spacing: arc length between the samples of both, metres (> 0).
    """

    def __init__(self, ring: shapely.LinearRing, boundary: shapely.LinearRing, spacing: float = 0.05) -> None:
        self.ring, self.boundary = ring, boundary
        self.spacing = checks.number("spacing", spacing, low=0.0, low_open=True)
        self.candidates, _ = _ring_samples(ring, self.spacing)
        self.samples, _ = _ring_samples(boundary, self.spacing)
        self.distance = _distances(self.candidates, self.samples)

    def cover(
        self, entry: np.ndarray, radius: float, generators: np.ndarray, max_iter: int = 100, restart: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(targets, exits)``: the spots on the ring, shape (n, 2), for the boundary samples within ``radius`` of
        ``entry`` (or the boundary point nearest it, when none is), which are returned too, shape (m, 2)."""
        centre = checks.point("entry", entry)
        radius = checks.number("radius", radius, low=0.0)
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
        distance from the exit samples to their nearest spot: several placements can share the worst case, and the
        mean separates them.  It runs the law ``phases`` times: compute it once per zone and number of spots.

        :param n: number of spots (>= 1).
        :param phases: number of even spreads to start from (>= 1).
        """
        n = checks.integer("n", n, low=1)
        phases = checks.integer("phases", phases, low=1)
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
    start = checks.points("generators", generators, single=False)
    if not len(start):
        raise ValueError("generators must hold at least one point")
    max_iter = checks.integer("max_iter", max_iter, low=1)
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
    for _ in range(max_iter):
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
