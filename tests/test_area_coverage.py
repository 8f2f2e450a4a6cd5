"""Tests for baselines.area_coverage: reachable set, Lloyd's iteration, cost of capture, assignment and Proposition 1."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from geometry_shapes import L_RECTS, L_ZONE, U_RECTS, U_ZONE, ZONES, random_points_in
from shapely.geometry import MultiPolygon, Polygon

from baselines.area_coverage import (
    assign_targets,
    capture_cost,
    cell_moments,
    centroidal_voronoi,
    hiding_zone,
    lloyd_steps,
    project_to_boundary,
    reachable_set,
    voronoi_cells,
)

TOL = 1e-4


def polygon_gap(r: float, quad_segs: int) -> float:
    """Area between a disk of radius r and its inscribed buffer polygon: n circular segments, n = 4 quad_segs."""
    n = 4 * quad_segs
    alpha = 2 * math.pi / n
    return 0.5 * r**2 * n * (alpha - math.sin(alpha))


def rect_second_moment(rect: tuple[float, float, float, float], p: np.ndarray) -> float:
    """Closed form of int_rect ||q - p||^2 dq."""
    x0, y0, x1, y1 = rect
    ix = ((x1 - p[0]) ** 3 - (x0 - p[0]) ** 3) / 3 * (y1 - y0)
    iy = ((y1 - p[1]) ** 3 - (y0 - p[1]) ** 3) / 3 * (x1 - x0)
    return ix + iy


def gauss_rect(rect: tuple[float, float, float, float], f, order: int = 8) -> float:
    """Tensor Gauss-Legendre quadrature on a rectangle (exact for polynomials of degree <= 2 order - 1 per variable)."""
    x0, y0, x1, y1 = rect
    t, w = np.polynomial.legendre.leggauss(order)
    xs, ys = (x0 + x1) / 2 + (x1 - x0) / 2 * t, (y0 + y1) / 2 + (y1 - y0) / 2 * t
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    W = np.outer(w, w) * (x1 - x0) * (y1 - y0) / 4
    return float(np.sum(W * f(np.stack([X.ravel(), Y.ravel()], axis=1)).reshape(X.shape)))


# ---------------------------------------------------------------------------------------------------------------
# reachable set
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("zone", "entry", "radius", "fraction"),
    [
        (L_ZONE, (0.8, 0.0), 0.1, 1.0),  # disk inside the bar
        (L_ZONE, (1.05, -0.2), 0.2, 0.5),  # on the bar's right edge: half disk
        (L_ZONE, (0.6, 0.9), 0.3, 0.25),  # convex corner: quarter disk
        (L_ZONE, (1.05, -0.85), 0.3, 0.75),  # reflex corner of the L: three quarters
        (U_ZONE, (-1.2, -0.2), 0.3, 0.5),  # on the U's bottom edge
        (U_ZONE, (-0.85, 0.15), 0.3, 0.75),  # reflex corner inside the U
        (U_ZONE, (-1.6, 0.6), 0.25, 0.25),  # top of the left arm's inner corner
    ],
)
def test_reachable_area_matches_disk_sectors(zone, entry, radius, fraction):
    speed, elapsed = 0.25, radius / 0.25
    region = reachable_set(zone, np.array(entry), speed, elapsed)
    exact = fraction * math.pi * radius**2
    gap = fraction * polygon_gap(radius, 64)
    assert exact - gap - 1e-12 <= region.area <= exact + 1e-12
    assert region.difference(zone).area < 1e-12


@pytest.mark.parametrize("h", [0.05, 0.12, 0.19])
def test_reachable_area_matches_circular_segment(h):
    # The disk's centre is h inside the L's left edge (x = 0.6) at mid-bar; r = 0.2 < every other edge distance.
    r = 0.2
    region = reachable_set(L_ZONE, np.array([0.6 + h, 0.1]), 1.0, r)
    segment = r**2 * math.acos(h / r) - h * math.sqrt(r**2 - h**2)
    exact = math.pi * r**2 - segment
    assert exact - polygon_gap(r, 64) - 1e-12 <= region.area <= exact + 1e-12


def test_reachable_set_can_be_disconnected_and_fills_the_zone():
    # From the top of the U's right arm, radius 1.0 reaches the left arm's top (0.946 m away) but not the bottom
    # bar under the left arm (1.13 m away): two pieces.
    region = reachable_set(U_ZONE, np.array([-0.675, 0.8]), 0.25, 4.0)
    assert isinstance(region, MultiPolygon) and len(region.geoms) == 2
    full = reachable_set(U_ZONE, np.array([-0.675, 0.8]), 0.25, 40.0)
    assert full.area == pytest.approx(U_ZONE.area, rel=1e-12)
    assert reachable_set(U_ZONE, np.array([-0.675, 0.8]), 0.25, 0.0).is_empty


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"evader_speed": -1.0}, "evader_speed"),
        ({"elapsed": float("nan")}, "elapsed"),
        ({"entry": np.zeros(3)}, "entry"),
        ({"zone": "not a polygon"}, "zone"),
    ],
)
def test_reachable_set_rejects_bad_input(kwargs, match):
    args = {"zone": L_ZONE, "entry": np.array([0.8, 0.0]), "evader_speed": 0.25, "elapsed": 1.0} | kwargs
    with pytest.raises(ValueError, match=match):
        reachable_set(**args)


# ---------------------------------------------------------------------------------------------------------------
# cost of capture
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("zone", "rects"), [(L_ZONE, L_RECTS), (U_ZONE, U_RECTS)])
def test_capture_cost_is_exact_for_one_point(zone, rects):
    for p in (np.array([0.3, -0.7]), np.array([-1.2, 0.4]), np.array([2.0, 1.5])):
        exact = sum(rect_second_moment(r, p) for r in rects)
        assert capture_cost(zone, p[None, :]) == pytest.approx(exact, rel=1e-12)


def test_capture_cost_with_given_cells_is_equation_4():
    # H(d) for cells fixed at pbar = C: parallel-axis theorem, H = H1 + sum M_i ||d_i||^2.
    pbar, cells = centroidal_voronoi(L_ZONE, np.array([[0.7, -1.2], [0.9, 0.5], [1.5, -1.0]]), tol=1e-9, max_iter=3000)
    d = np.array([[0.1, -0.05], [-0.2, 0.3], [0.0, 0.4]])
    centroids = np.array([c.centroid.coords[0] for c in cells])
    h1 = capture_cost(L_ZONE, centroids, cells=cells)
    masses = np.array([c.area for c in cells])
    moved = capture_cost(L_ZONE, centroids + d, cells=cells)
    assert moved == pytest.approx(h1 + np.sum(masses * np.sum(d**2, axis=1)), rel=1e-10)
    assert capture_cost(L_ZONE, pbar) == pytest.approx(h1, rel=1e-6)


def test_density_quadrature_is_exact_for_low_degree_polynomials():
    # degree 3 density: mass, first moments and capture cost (degree 5) integrate exactly with the 7-point rule.
    def rho(q):
        return 1.0 + 0.3 * q[:, 0] - 0.2 * q[:, 1] ** 2 + 0.05 * q[:, 0] ** 2 * q[:, 1] + 0.6

    p = np.array([0.2, -0.4])
    exact = sum(gauss_rect(r, lambda q: rho(q) * np.sum((q - p) ** 2, axis=1)) for r in L_RECTS)
    assert capture_cost(L_ZONE, p[None, :], density=rho, quad_subdivisions=0) == pytest.approx(exact, rel=1e-12)
    steps = list(lloyd_steps(L_ZONE, p[None, :], rho, max_iter=1, quad_subdivisions=0))
    mass = sum(gauss_rect(r, rho) for r in L_RECTS)
    mx = sum(gauss_rect(r, lambda q: rho(q) * q[:, 0]) for r in L_RECTS)
    my = sum(gauss_rect(r, lambda q: rho(q) * q[:, 1]) for r in L_RECTS)
    assert steps[0].masses[0] == pytest.approx(mass, rel=1e-12)
    np.testing.assert_allclose(steps[0].centroids[0], [mx / mass, my / mass], rtol=1e-12)


@pytest.mark.parametrize(("zone", "rects"), [(L_ZONE, L_RECTS), (U_ZONE, U_RECTS)])
def test_cell_moments_are_equation_3_exactly(zone, rects):
    """Masses and centroids of (3) in closed form (unions of rectangles), far from the reference point too; an
    empty cell keeps its reference point as centroid and has no mass."""
    refs = np.array([[0.3, -0.7], [40.0, -25.0]])
    moments = cell_moments([zone, Polygon()], refs)
    areas = np.array([(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in rects])
    centres = np.array([[(x0 + x1) / 2, (y0 + y1) / 2] for x0, y0, x1, y1 in rects])
    assert moments.masses[0] == pytest.approx(areas.sum(), rel=1e-12) and moments.masses[1] == 0.0
    np.testing.assert_allclose(moments.centroids[0], areas @ centres / areas.sum(), rtol=1e-12)
    assert moments.centroids[1].tobytes() == refs[1].tobytes()
    assert moments.costs[0] == pytest.approx(sum(rect_second_moment(r, refs[0]) for r in rects), rel=1e-12)
    far = cell_moments([zone], refs[1:])  # the same cell about a reference point 47 m away
    np.testing.assert_allclose(far.centroids[0], moments.centroids[0], rtol=0, atol=1e-10)
    with pytest.raises(ValueError, match="one geometry per reference point"):
        cell_moments([zone], refs)
    with pytest.raises(ValueError, match="quad_subdivisions must be an integer >= 0"):
        cell_moments([zone], refs[:1], quad_subdivisions=-1)


def test_uniform_density_function_agrees_with_closed_form():
    pts = np.array([[-1.7, 0.0], [-0.6, 0.5], [-1.2, -0.1]])
    exact = capture_cost(U_ZONE, pts)
    quad = capture_cost(U_ZONE, pts, density=lambda q: np.ones(len(q)))
    assert quad == pytest.approx(exact, rel=1e-12)


def test_smooth_density_converges_with_subdivision():
    def rho(q):
        return np.exp(-4.0 * np.sum((q - np.array([0.8, -0.9])) ** 2, axis=1))

    p = np.array([[0.9, -0.5]])
    reference = sum(gauss_rect(r, lambda q: rho(q) * np.sum((q - p[0]) ** 2, axis=1), order=30) for r in L_RECTS)
    errors = [abs(capture_cost(L_ZONE, p, rho, quad_subdivisions=s) - reference) for s in (0, 1, 2, 3)]
    assert errors[3] < errors[2] < errors[1] < errors[0]
    # Degree-5 rule: error O(h^6), a factor 64 per halving of h asymptotically; ask for half of that on average.
    assert (errors[0] / errors[3]) ** (1 / 3) > 32
    assert errors[3] < 1e-6 * reference


def test_density_must_be_valid():
    with pytest.raises(ValueError, match="non-negative"):
        capture_cost(L_ZONE, np.array([[0.8, 0.0]]), density=lambda q: -np.ones(len(q)))
    with pytest.raises(ValueError, match="shape"):
        capture_cost(L_ZONE, np.array([[0.8, 0.0]]), density=lambda q: np.ones(3))
    with pytest.raises(ValueError, match="positive integral"):
        centroidal_voronoi(L_ZONE, np.array([[0.8, 0.0], [1.2, -1.0]]), density=lambda q: np.zeros(len(q)))


# ---------------------------------------------------------------------------------------------------------------
# Voronoi cells and Lloyd's iteration
# ---------------------------------------------------------------------------------------------------------------


def regions():
    """The test regions: both zones and reachable sets of them (one of which is a MultiPolygon)."""
    return {
        "L": L_ZONE,
        "U": U_ZONE,
        "L-reach": reachable_set(L_ZONE, np.array([1.05, -0.5]), 0.25, 3.2),
        "U-reach": reachable_set(U_ZONE, np.array([-0.675, 0.8]), 0.25, 4.0),
    }


def check_partition(region, generators, cells):
    """Cells tile the region and each point of the region is in the cell of its nearest generator."""
    assert sum(c.area for c in cells) == pytest.approx(region.area, rel=1e-9)
    assert shapely.union_all(cells).symmetric_difference(region).area < 1e-9 * region.area
    for a, b in itertools.combinations(cells, 2):
        assert a.intersection(b).area < 1e-12
    pts = random_points_in(region, 300, np.random.default_rng(7))
    nearest = np.argmin(np.linalg.norm(pts[:, None, :] - generators[None, :, :], axis=2), axis=1)
    dist = np.sort(np.linalg.norm(pts[:, None, :] - generators[None, :, :], axis=2), axis=1)
    clear = dist[:, 1] - dist[:, 0] > 1e-9  # skip points on a bisector
    for q, i in zip(pts[clear], nearest[clear], strict=True):
        assert cells[i].distance(shapely.Point(q)) < 1e-12


@pytest.mark.parametrize("name", ["L", "U", "L-reach", "U-reach"])
@pytest.mark.parametrize("n", [3, 5, 8])
def test_lloyd_converges_to_centroids_and_cost_never_increases(name, n):
    region = regions()[name]
    rng = np.random.default_rng(100 + n)
    start = random_points_in(region, n, rng)
    start[1] = start[0]  # two coincident generators
    start[2] = [2.4, 1.9]  # one far outside the region (its cell starts empty)
    steps = list(lloyd_steps(region, start, max_iter=400))
    costs = np.array([s.cost for s in steps])
    assert np.all(np.diff(costs) <= 1e-12 * costs[0]), np.diff(costs).max()
    for s in steps[:5]:
        assert s.cost == pytest.approx(capture_cost(region, s.generators), rel=1e-12)

    gens, cells = centroidal_voronoi(region, start, max_iter=400, tol=TOL)
    assert gens.shape == (n, 2) and len(cells) == n
    centroids = np.array([c.centroid.coords[0] for c in cells])  # shapely's own centroid: an independent check
    assert np.all(np.linalg.norm(centroids - gens, axis=1) < TOL)
    assert all(c.area > 0 for c in cells)
    check_partition(region, gens, cells)
    assert capture_cost(region, gens) <= costs[0]


def test_voronoi_cells_of_a_nonconvex_region_can_be_multipolygons():
    # Bisector y = 0.3, above the U's bar (y <= 0.15): the upper generator owns the two arm tops, apart.
    gens = np.array([[-1.2, 1.5], [-1.2, -0.9]])
    cells = voronoi_cells(U_ZONE, gens)
    assert isinstance(cells[0], MultiPolygon) and len(cells[0].geoms) == 2
    assert cells[0].area == pytest.approx(0.3 * 0.3 + 0.35 * 0.5, rel=1e-12)
    check_partition(U_ZONE, gens, cells)


def test_empty_cells_keep_or_relocate():
    region = regions()["L-reach"]
    start = np.array([[1.1, -0.6], [-2.0, 1.9], [-2.2, -1.9]])  # two generators far away on the left
    assert sum(c.area > 0 for c in voronoi_cells(region, start)) == 1
    kept, cells = centroidal_voronoi(region, start, empty="keep")
    np.testing.assert_array_equal(kept[1:], start[1:])
    assert cells[1].is_empty and cells[2].is_empty
    moved, cells = centroidal_voronoi(region, start)
    assert all(c.area > 0 for c in cells)
    assert capture_cost(region, moved) < capture_cost(region, kept)


def test_all_generators_coincident_is_deterministic():
    start = np.tile([[0.8, -0.3]], (4, 1))
    a, cells_a = centroidal_voronoi(L_ZONE, start)
    b, _ = centroidal_voronoi(L_ZONE, start)
    np.testing.assert_array_equal(a, b)
    assert len(np.unique(np.round(a, 6), axis=0)) == 4
    assert all(c.area > 0 for c in cells_a)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"generators": np.zeros((3, 3))}, "generators"),
        ({"generators": np.zeros((0, 2))}, "generators"),
        ({"tol": 0.0}, "tol"),
        ({"max_iter": 0}, "max_iter"),
        ({"region": Polygon()}, "region"),
        ({"empty": "drop"}, "empty"),
    ],
)
def test_centroidal_voronoi_rejects_bad_input(kwargs, match):
    args = {"region": L_ZONE, "generators": np.array([[0.8, 0.0], [1.2, -1.0]])} | kwargs
    with pytest.raises(ValueError, match=match):
        centroidal_voronoi(**args)


# ---------------------------------------------------------------------------------------------------------------
# Proposition 1 and projection
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["L", "U", "L-reach", "U-reach"])
def test_projected_centroid_minimises_cost_4_over_the_boundary(name):
    region = regions()[name]
    zone = U_ZONE if name.startswith("U") else L_ZONE
    _, cells = centroidal_voronoi(region, random_points_in(region, 4, np.random.default_rng(3)), tol=1e-8, max_iter=3000)
    boundary = shapely.get_coordinates(shapely.segmentize(zone.boundary, 0.01))
    rng = np.random.default_rng(4)
    boundary = np.vstack(
        [
            boundary,
            shapely.get_coordinates(shapely.line_interpolate_point(zone.boundary, rng.uniform(0, 1, 400), normalized=True)),
        ]
    )
    moved = 0
    for cell in cells:
        centroid = np.array(cell.centroid.coords[0])
        projected = project_to_boundary(zone, centroid)
        moved += bool(np.any(projected != centroid))
        best = capture_cost(region, projected[None, :], cells=[cell])
        others = np.array([capture_cost(region, b[None, :], cells=[cell]) for b in boundary])
        assert best <= others.min() * (1 + 1e-12)
        # ... and it is feasible: on the boundary or outside the zone.
        assert not shapely.contains_xy(zone, *projected)
    assert moved > 0  # the constraint is active for some cell


def test_project_to_boundary_moves_only_interior_points():
    pts = np.array([[0.8, 0.0], [1.5, -1.0], [1.05, 0.5], [2.0, 1.0], [0.0, -1.0], [1.6, -0.9]])
    out = project_to_boundary(L_ZONE, pts)
    inside = shapely.contains_xy(L_ZONE, pts[:, 0], pts[:, 1])
    np.testing.assert_array_equal(out[~inside], pts[~inside])
    for q, o in zip(pts[inside], out[inside], strict=True):
        assert L_ZONE.boundary.distance(shapely.Point(o)) < 1e-12
        assert np.linalg.norm(o - q) == pytest.approx(L_ZONE.boundary.distance(shapely.Point(q)), abs=1e-12)
    # (0.8, 0.0) is 0.2 from the left edge x = 0.6 and 0.25 from the right edge x = 1.05: goes left.
    np.testing.assert_allclose(out[0], [0.6, 0.0], atol=1e-12)
    np.testing.assert_allclose(project_to_boundary(L_ZONE, np.array([1.5, -1.0])), [1.5, -0.85], atol=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# assignment and zone choice
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 3, 5, 6])
def test_assignment_is_the_brute_force_optimum(n):
    rng = np.random.default_rng(n)
    pursuers, targets = rng.uniform(-2, 2, (n, 2)), rng.uniform(-2, 2, (n, 2))
    a = assign_targets(pursuers, targets)
    assert sorted(a) == list(range(n))
    best = min(
        sum(np.linalg.norm(pursuers[i] - targets[perm[i]]) for i in range(n)) for perm in itertools.permutations(range(n))
    )
    assert sum(np.linalg.norm(pursuers[i] - targets[a[i]]) for i in range(n)) == pytest.approx(best, rel=1e-12)


def test_assignment_with_more_pursuers_than_targets():
    pursuers = np.array([[0.0, 0.0], [5.0, 0.0], [0.0, 3.0]])
    targets = np.array([[0.1, 2.9], [4.9, 0.2]])
    np.testing.assert_array_equal(assign_targets(pursuers, targets), [-1, 1, 0])


def test_hiding_zone():
    assert hiding_zone(ZONES, np.array([0.8, 0.0])) == 1
    assert hiding_zone(ZONES, np.array([-1.2, 0.0])) == 0
    assert hiding_zone(ZONES, np.array([-1.2, 0.5])) is None  # in the U's pocket: free space
    assert hiding_zone(ZONES, np.array([0.6, 0.0])) == 1  # on the boundary counts as inside


def test_hiding_zone_within_reach_is_the_nearest_zone():
    """The last seen point lies next to the zone the evader entered: the nearest zone, if within reach."""
    beside_l = np.array([0.5, 0.0])  # 0.1 m left of the L's bar, 0.75 m right of the U
    assert hiding_zone(ZONES, beside_l) is None
    assert hiding_zone(ZONES, beside_l, reach=0.1 + 1e-9) == 1
    assert hiding_zone(ZONES, beside_l, reach=5.0) == 1  # the nearer of two zones in reach
    assert hiding_zone(ZONES, np.array([-1.2, 0.5]), reach=0.4) == 0  # in the U's pocket, 0.35 m from its floor
    assert hiding_zone([], beside_l, reach=5.0) is None
    with pytest.raises(ValueError, match="reach must be >= 0"):
        hiding_zone(ZONES, beside_l, reach=-0.1)
