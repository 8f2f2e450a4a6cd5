"""Tests for baselines.boundary_coverage: the emergence points, Lloyd's iteration along a ring, the circumcentre law
and the per-zone ExitCover."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from geometry_shapes import L_ZONE, U_ZONE
from shapely.geometry import Polygon

from baselines.boundary_coverage import ExitCover, boundary_lloyd, boundary_minimax, emergence_points
from pursuit_env.scenarios import PAPER_ZONE


# ------------------------------------------------------------------ the emergence density (coverage="boundary")


def _arc_positions(ring, points):
    return np.sort(shapely.line_locate_point(ring, shapely.points(points)))


def _arc_cost(ring, arcs, generators):
    """Summed squared arc distance from every sample to its nearest generator, along the closed ring."""
    s = arcs
    g = shapely.line_locate_point(ring, shapely.points(generators))
    d = np.abs((s[:, None] - g[None, :] + ring.length / 2) % ring.length - ring.length / 2)
    return float(np.sum(d.min(axis=1) ** 2))


@pytest.mark.parametrize("name", ["U", "L"])
@pytest.mark.parametrize("n", [2, 3, 5])
def test_boundary_lloyd_spreads_evenly_over_the_whole_ring(name, n):
    ring = {"U": U_ZONE, "L": L_ZONE}[name].buffer(0.15, quad_segs=8).exterior
    samples, arcs = emergence_points(ring, np.array([0.0, 0.0]), radius=100.0, spacing=0.005)
    assert np.allclose(shapely.line_locate_point(ring, shapely.points(samples)), arcs)
    rng = np.random.default_rng(n)
    start = shapely.get_coordinates(shapely.line_interpolate_point(ring, rng.uniform(0, ring.length, n)))
    targets, labels = boundary_lloyd(ring, arcs, start, max_iter=2000, tol=1e-7)
    s = _arc_positions(ring, targets)
    gaps = np.diff(np.concatenate([s, [s[0] + ring.length]]))
    # even spacing in arc length, up to the sample spacing (each generator is the mean of whole samples)
    assert np.allclose(gaps, ring.length / n, atol=2 * 0.005)
    assert np.all(np.abs(np.bincount(labels, minlength=n) - len(samples) / n) <= 2)  # equal cells, +-2 samples
    assert np.allclose(shapely.distance(shapely.points(targets), ring), 0, atol=1e-9)  # on the ring


@pytest.mark.parametrize("name", ["U", "L"])
def test_boundary_lloyd_on_a_partial_arc_is_its_even_partition_and_the_cost_never_increases(name):
    zone = {"U": U_ZONE, "L": L_ZONE}[name]
    ring = zone.buffer(0.15, quad_segs=8).exterior
    entry = np.array(ring.interpolate(0.3 * ring.length).coords[0])
    samples, arcs = emergence_points(ring, entry, radius=0.6, spacing=0.002)
    assert np.all(np.linalg.norm(samples - entry, axis=1) <= 0.6)
    start = np.repeat(entry[None], 3, axis=0) + np.array([[0.0, 0.0], [1e-3, 0.0], [0.0, 1e-3]])  # nearly coincident
    costs, g = [], start
    for _ in range(60):  # one step at a time: the cost is monotone
        g, _ = boundary_lloyd(ring, arcs, g, max_iter=1)
        costs.append(_arc_cost(ring, arcs, g))
    assert all(b <= a + 1e-9 for a, b in itertools.pairwise(costs))
    targets, _ = boundary_lloyd(ring, arcs, g, max_iter=5000, tol=1e-8)
    s_samples = np.sort(arcs)
    if s_samples[-1] - s_samples[0] < ring.length / 2:  # the arc does not wrap around s = 0
        lo, hi = s_samples[0], s_samples[-1]
        expected = lo + (hi - lo) * (2 * np.arange(3) + 1) / 6  # the 1-D CVT of an interval
        assert np.allclose(_arc_positions(ring, targets), expected, atol=0.01)
    assert np.all(np.linalg.norm(targets - entry, axis=1) <= 0.6 + 1e-6)


def test_boundary_lloyd_restarts_empty_cells_deterministically():
    ring = L_ZONE.buffer(0.15, quad_segs=8).exterior
    _, arcs = emergence_points(ring, np.array([0.6, 0.0]), radius=100.0)
    start = np.repeat([[0.6, 0.0]], 4, axis=0)  # all coincident: three cells are empty at first
    a, labels = boundary_lloyd(ring, arcs, start)
    b, _ = boundary_lloyd(ring, arcs, start)
    assert np.array_equal(a, b)
    assert len(np.unique(labels)) == 4  # every generator ends with a cell
    assert np.min(np.linalg.norm(a[:, None] - a[None], axis=2) + np.eye(4) * 9) > 0.5


def test_emergence_points_fall_back_to_the_nearest_ring_point():
    ring = U_ZONE.buffer(0.15, quad_segs=8).exterior
    far = np.array([2.4, 1.9])
    points, arcs = emergence_points(ring, far, radius=0.1)
    assert points.shape == (1, 2) and arcs.shape == (1,)
    assert points[0] == pytest.approx(shapely.get_coordinates(shapely.shortest_line(ring, shapely.Point(far)))[0])


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda r: emergence_points(r, np.zeros(2), radius=-1.0), "radius must be"),
        (lambda r: emergence_points(r, np.zeros(2), radius=1.0, spacing=0.0), "spacing must be"),
        (lambda r: emergence_points(r, np.zeros(3), radius=1.0), "entry must have shape"),
        (lambda r: boundary_lloyd(r, np.zeros(2), np.zeros((2, 2)), max_iter=0), "max_iter must be"),
        (lambda r: boundary_lloyd(r, np.zeros(2), np.zeros((2, 2)), tol=np.nan), "tol must be"),
        (lambda r: boundary_lloyd(r, np.full(2, np.inf), np.zeros((2, 2))), "arcs must be finite"),
        (lambda r: boundary_lloyd(r, np.zeros((2, 2)), np.zeros((2, 2))), "arcs must have shape"),
    ],
)
def test_boundary_coverage_rejects_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call(L_ZONE.exterior)


# ------------------------------------------------------------------ the worst-case exit (coverage="minimax")


def _largest_distance(exits, spots):
    return float(np.min(np.linalg.norm(exits[:, None] - spots[None], axis=2), axis=1).max())


@pytest.mark.parametrize("name", ["U", "L"])
@pytest.mark.parametrize("n", [2, 3, 4])
def test_boundary_minimax_never_increases_the_largest_distance_and_ends_at_every_cells_circumcentre(name, n):
    zone = {"U": U_ZONE, "L": L_ZONE}[name]
    ring = zone.buffer(0.15, quad_segs=8).exterior
    exits, _ = emergence_points(zone.exterior, np.array([0.0, 0.0]), radius=100.0, spacing=0.05)
    start = np.repeat(np.array(ring.coords[0])[None], n, axis=0)  # coincident: all but one cell empty at first
    largest, g = [], start
    for _ in range(100):  # one step at a time
        g, labels = boundary_minimax(ring, exits, g, max_iter=1, restart=False)
        largest.append(_largest_distance(exits, g))
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(largest))
    final, labels = boundary_minimax(ring, exits, g, restart=False)
    assert np.array_equal(final, g)  # a fixed point was reached within the 100 steps
    assert len(np.unique(labels)) == n  # every generator covers some exits
    candidates = shapely.get_coordinates(shapely.line_interpolate_point(ring, np.linspace(0, 1, 400), normalized=True))
    for k in range(n):  # no ring point (finer than the search's) covers a cell much better than its generator
        own = exits[labels == k]
        best = np.min(np.max(np.linalg.norm(candidates[:, None] - own[None], axis=2), axis=1))
        assert _largest_distance(own, final[k : k + 1]) <= best + 0.05
    assert np.allclose(shapely.distance(shapely.points(final), ring), 0, atol=1e-9)  # on the ring
    assert largest[-1] < largest[0]


def test_boundary_minimax_beats_the_even_spread_on_the_paper_zone():
    """On the L-shaped zone of ``paper`` an even spread of three pursuers along the waiting ring leaves the farthest
    exit 0.98-1.13 m away depending on its phase; from each of those spreads the circumcentre law gets closer."""
    zone = Polygon(PAPER_ZONE)
    ring = zone.buffer(0.164, quad_segs=8).exterior
    exits, _ = emergence_points(zone.exterior, np.array([0.1, -0.7]), radius=100.0, spacing=0.05)
    for phase in np.linspace(0, ring.length / 3, 6, endpoint=False):
        even = shapely.get_coordinates(shapely.line_interpolate_point(ring, phase + np.arange(3) * ring.length / 3))
        spots, _ = boundary_minimax(ring, exits, even)
        assert _largest_distance(exits, spots) <= min(0.97, _largest_distance(exits, even) - 0.02)


def test_boundary_minimax_covers_a_partial_boundary_and_is_deterministic():
    ring = L_ZONE.buffer(0.15, quad_segs=8).exterior
    entry = np.array(L_ZONE.exterior.interpolate(0.3 * L_ZONE.exterior.length).coords[0])
    exits, _ = emergence_points(L_ZONE.exterior, entry, radius=0.8, spacing=0.05)
    start = np.array([[-2.0, -2.0], [2.0, 2.0], [2.0, -2.0]])
    a, labels = boundary_minimax(ring, exits, start)
    b, _ = boundary_minimax(ring, exits, start)
    assert np.array_equal(a, b)
    single, _ = boundary_minimax(ring, exits, start[:1])
    assert _largest_distance(exits, a) < _largest_distance(exits, single)  # three share what one covers
    # within 5 cm of the best placement of three on the same ring samples (brute force over those near the exits)
    candidates = np.asarray(emergence_points(ring, entry, radius=100.0, spacing=0.05)[0])
    near = candidates[np.linalg.norm(candidates[:, None] - exits[None], axis=2).min(axis=1) < 0.6]
    best = min(_largest_distance(exits, near[list(t)]) for t in itertools.combinations(range(len(near)), 3))
    assert _largest_distance(exits, a) <= best + 0.05


def test_exit_cover_gives_what_boundary_minimax_gives_on_the_emergence_points():
    """The per-zone cover keeps the spot-to-exit distances; its answers must be the plain function's, bit for bit,
    from a growing reachable radius (the fallback to the nearest boundary point at radius 0 included), warm-started
    like the reference does."""
    ring = L_ZONE.buffer(0.15, quad_segs=8).exterior
    cover = ExitCover(ring, L_ZONE.exterior, spacing=0.05)
    entry = np.array(L_ZONE.exterior.interpolate(0.2 * L_ZONE.exterior.length).coords[0]) + 0.01
    spots = np.repeat(entry[None], 3, axis=0)
    for radius in (0.0, 0.1, 0.4, 0.9, 1.7, 3.0, 100.0):
        want_exits, _ = emergence_points(L_ZONE.exterior, entry, radius, spacing=0.05)
        want, _ = boundary_minimax(ring, want_exits, spots, spacing=0.05)
        got, exits = cover.cover(entry, radius, spots)
        assert got.tobytes() == want.tobytes() and exits.tobytes() == want_exits.tobytes()
        spots = got
    with pytest.raises(ValueError, match="radius"):
        cover.cover(entry, -1.0, spots)
    with pytest.raises(ValueError, match="spacing"):
        ExitCover(ring, L_ZONE.exterior, spacing=0.0)


def test_exit_cover_placement_is_the_best_whole_boundary_worst_case():
    """Three spots on the waiting ring of ``paper``'s zone: the placement's farthest exit is within the discretisation
    of the brute-force optimum over every triple of ring samples, and at least 5 cm nearer than any even spread."""
    zone = Polygon(PAPER_ZONE)
    cover = ExitCover(zone.buffer(0.164, quad_segs=8).exterior, zone.exterior, spacing=0.05)
    spots = cover.placement(3)
    assert spots.shape == (3, 2)
    largest = _largest_distance(cover.samples, spots)
    best = math.inf
    for i in range(len(cover.candidates)):  # every triple of ring samples i < j < k, vectorised over k
        pair = np.minimum(cover.distance[i][None, :], cover.distance[i + 1 :])  # (j, exits)
        for j in range(len(pair)):
            triple = np.minimum(pair[j][None, :], cover.distance[i + j + 2 :])
            if len(triple):
                best = min(best, float(triple.max(axis=1).min()))
    assert largest <= best + cover.spacing / 2 + 1e-12
    for phase in np.linspace(0, cover.ring.length / 3, 7, endpoint=False):  # and beats an even spread by far
        arcs = phase + np.arange(3) * cover.ring.length / 3
        even = shapely.get_coordinates(shapely.line_interpolate_point(cover.ring, arcs))
        assert largest <= _largest_distance(cover.samples, even) - 0.05
    # deterministic, and a fixed point of the law on the whole boundary
    assert cover.placement(3).tobytes() == spots.tobytes()
    whole, _ = cover.cover(np.zeros(2), 100.0, spots, restart=False)
    assert whole.tobytes() == spots.tobytes()
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        cover.placement(0)
    with pytest.raises(ValueError, match="phases must be an integer >= 1"):
        cover.placement(3, phases=0)


def test_boundary_minimax_names_bad_arguments():
    ring = L_ZONE.buffer(0.15).exterior
    exits = np.array([[0.0, 0.0]])
    with pytest.raises(ValueError, match="exits"):
        boundary_minimax(ring, np.zeros((0, 2)), exits)
    with pytest.raises(ValueError, match="spacing"):
        boundary_minimax(ring, exits, exits, spacing=0.0)
    with pytest.raises(ValueError, match="max_iter"):
        boundary_minimax(ring, exits, exits, max_iter=0)
    with pytest.raises(ValueError, match="generators"):
        boundary_minimax(ring, exits, np.zeros(3))
