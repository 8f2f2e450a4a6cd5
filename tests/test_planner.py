"""Tests for the planner's layers: los and boundary samples, E_Z, the safety-ellipsoid SDP (2) and Algorithm 1."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from geometry_shapes import ARENA_HI, ARENA_LO, L_ZONE, U_ZONE, ZONES, free_points, rectangle
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon

from baselines.ellipses import Ellipse, bounding_ellipse
from baselines.ellipsoid_sdp import DEFAULT_EPS, DEFAULT_R_MAX, DEFAULT_R_MIN, SafetyEllipsoidSDP, safety_ellipsoid
from baselines.planner import Planner
from baselines.zone_queries import line_of_sight, sample_boundary
from pursuit_env.geometry import ZoneMap

R_MIN, R_MAX, EPS = DEFAULT_R_MIN, DEFAULT_R_MAX, DEFAULT_EPS
CHECK = 1e-6  # the planner's verification tolerance on the SDP constraints
UNION = shapely.union_all(ZONES)


@pytest.fixture(scope="module", params=[True, False], ids=["detour", "literal"])
def planner(request) -> Planner:
    return Planner(ZONES, detour=request.param)


def quad(Q, center, points):
    d = np.atleast_2d(points) - center
    return np.einsum("ij,jk,ik->i", d, Q, d)


# ---------------------------------------------------------------------------------------------------------------
# line of sight
# ---------------------------------------------------------------------------------------------------------------


def test_line_of_sight_cases():
    cases = [
        ((0.0, 0.0), (2.0, 0.0), False),  # through the L's bar
        ((0.0, 0.0), (0.0, 1.5), True),
        ((0.3, 1.2), (0.9, 0.9), True),  # ends on the L's top edge
        ((0.3, 1.2), (0.9, 0.6), False),  # ends inside
        ((0.6, 0.9), (0.6, -1.3), True),  # along the left edge
        ((0.2, 1.3), (1.0, 0.5), False),  # cuts the top-left corner
        ((-1.2, 0.5), (-1.2, 1.5), True),  # out of the U's pocket, upwards
        ((-1.2, 0.5), (-2.2, 0.5), False),  # through the U's left arm
        ((0.8, 0.0), (0.8, 0.0), False),  # a point inside a zone
        ((2.0, 0.0), (2.0, 0.0), True),
    ]
    for p, q, expected in cases:
        assert line_of_sight(np.array(p), np.array(q), ZONES) == expected, (p, q)
    p = np.array([[c[0][0], c[0][1]] for c in cases])
    q = np.array([[c[1][0], c[1][1]] for c in cases])
    np.testing.assert_array_equal(line_of_sight(p, q, ZONES), [c[2] for c in cases])


# A small L with binary-exact coordinates, so that "touches" is decided exactly; its reflex corner is (0.25, 0.5).
SMALL_L = Polygon([(0, 0), (1, 0), (1, 0.5), (0.25, 0.5), (0.25, 1), (0, 1)])
GRAZING = [
    ((-0.5, 0.0), (1.5, 0.0), True),  # along the bottom edge, past both of its ends
    ((0.25, 1.0), (0.25, 0.75), True),  # along part of an edge
    ((0.5, 0.5), (0.75, 0.5), True),  # along the top edge of the foot
    ((0.5, 1.0), (1.5, 0.0), True),  # through the vertex (1, 0.5) and nothing else
    ((-0.5, 1.5), (0.5, 0.5), False),  # in through the vertex (0, 1), then across the bar
    ((-0.5, -0.5), (1.5, 1.5), False),  # in through the vertex (0, 0)
    ((1.5, 1.0), (0.25, 0.5), True),  # ends on the reflex corner
    ((0.5, 1.0), (0.0, 0.0), False),  # through the reflex corner into the bar
    ((0.5, 1.0), (0.5, 0.5), True),  # ends on the boundary
    ((0.5, 1.0), (0.5, 0.25), False),  # ends inside
    ((0.0, 1.0), (0.0, 1.0), True),  # a point on a vertex
    ((0.125, 0.25), (0.125, 0.25), False),  # a point inside
    ((0.5, 0.25), (0.5 + 1e-13, 0.25 + 1e-13), False),  # point-like, inside
]


@pytest.mark.parametrize(("p", "q", "expected"), GRAZING)
def test_both_geometry_layers_agree_on_segments_that_graze_a_zone(p, q, expected):
    """Touching is not crossing, for the planner's ``los`` and for the env's line-of-sight sensing alike."""
    zones = ZoneMap([SMALL_L], sensor_range=5.0)
    p, q = np.array(p, dtype=float), np.array(q, dtype=float)
    for a, b in ((p, q), (q, p)):
        assert line_of_sight(a, b, SMALL_L) is expected
        assert bool(zones.segment_clear(a, b)) is expected


def test_both_geometry_layers_agree_between_zone_vertices_and_on_random_segments():
    corners = np.concatenate([np.asarray(z.exterior.coords)[:-1] for z in ZONES])
    a = np.repeat(corners, len(corners), axis=0)  # every vertex pair: edges, chords through zones, hull edges, points
    b = np.tile(corners, (len(corners), 1))
    rng = np.random.default_rng(8)
    a = np.concatenate([a, rng.uniform(ARENA_LO, ARENA_HI, (400, 2)), corners])
    b = np.concatenate([b, rng.uniform(ARENA_LO, ARENA_HI, (400, 2)), rng.uniform(ARENA_LO, ARENA_HI, (len(corners), 2))])
    planner_view = line_of_sight(a, b, ZONES)
    env_view = ZoneMap(ZONES, sensor_range=6.0).segment_clear(a, b)
    np.testing.assert_array_equal(env_view, planner_view)
    assert planner_view.any() and not planner_view.all()


def test_line_of_sight_is_not_symmetric_in_x_and_y():
    # (1.5, -1.0) is inside the L's foot; its mirror image (-1.0, 1.5) is free.
    assert not line_of_sight(np.array([2.0, -1.0]), np.array([1.5, -1.0]), L_ZONE)
    assert line_of_sight(np.array([-1.0, 2.0]), np.array([-1.0, 1.5]), L_ZONE)


# ---------------------------------------------------------------------------------------------------------------
# bounding ellipse E_Z
# ---------------------------------------------------------------------------------------------------------------


def brute_force_min_area(points: np.ndarray) -> float:
    """Smallest area of an ellipse centred at 0 containing ``points``, by a grid over the axis angle and ratio."""
    best = math.inf
    for theta in np.linspace(0, np.pi, 360, endpoint=False):
        u = points @ np.array([math.cos(theta), math.sin(theta)])
        v = points @ np.array([-math.sin(theta), math.cos(theta)])
        alpha = np.linspace(1e-6, 1.0, 2000)[:, None] / np.max(u**2)
        beta = np.min((1.0 - alpha * u[None, :] ** 2) / np.maximum(v[None, :] ** 2, 1e-300), axis=1)
        ok = beta[:, None] > 0
        area = np.where(ok[:, 0], np.pi / np.sqrt(alpha[:, 0] * np.where(ok[:, 0], beta, 1.0)), np.inf)
        best = min(best, float(np.min(area)))
    return best


def test_bounding_ellipse_of_a_rotated_rectangle():
    # Min-area ellipse centred on a 2a x 2b rectangle: semi-axes sqrt(2) a and sqrt(2) b along the sides.
    a, b, angle = 0.6, 0.25, 30.0
    rect = affinity.translate(affinity.rotate(rectangle(-a, -b, a, b), angle, origin=(0, 0)), 0.7, -0.4)
    ell = bounding_ellipse(rect, 0.0)
    np.testing.assert_allclose(ell.center, [0.7, -0.4], atol=1e-12)
    np.testing.assert_allclose(ell.semi_axes, [math.sqrt(2) * a, math.sqrt(2) * b], rtol=1e-9)
    values, vectors = np.linalg.eigh(ell.shape)
    major = vectors[:, np.argmin(values)]
    assert abs(major @ [math.cos(math.radians(angle)), math.sin(math.radians(angle))]) == pytest.approx(1.0, abs=1e-6)


def test_bounding_ellipse_of_a_disk_is_the_dilated_disk():
    radius, r_min = 0.5, 0.15
    disk = Point(-0.3, 0.8).buffer(radius, quad_segs=64)
    ell = bounding_ellipse(disk, r_min)
    upper = radius + r_min / math.cos(math.pi / 64)
    assert np.all(ell.semi_axes >= radius + r_min - 1e-6)
    assert np.all(ell.semi_axes <= upper + 1e-6)


@pytest.mark.parametrize("zone", [L_ZONE, U_ZONE], ids=["L", "U"])
def test_bounding_ellipse_keeps_r_min_from_the_zone_and_is_minimal(zone):
    ell = bounding_ellipse(zone, R_MIN)
    np.testing.assert_allclose(ell.center, zone.centroid.coords[0], atol=1e-12)
    ring = ell.boundary_points(4000)
    dist = shapely.distance(zone, shapely.points(ring))
    assert dist.min() >= R_MIN * (1 - 1e-9)
    assert dist.min() <= R_MIN / math.cos(math.pi / 64) + 1e-4  # it touches the (circumscribed) dilation
    assert np.all(quad(ell.shape, ell.center, shapely.get_coordinates(zone.buffer(R_MIN, quad_segs=64))) <= 1.0)
    hull = zone.convex_hull.buffer(R_MIN / math.cos(math.pi / 64), quad_segs=16)
    points = np.asarray(hull.exterior.coords)[:-1] - ell.center
    assert ell.area <= brute_force_min_area(points) * (1 + 1e-4)


# ---------------------------------------------------------------------------------------------------------------
# boundary samples
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("center", [(1.2, 0.2), (-1.2, 0.4), (0.0, -1.0)])
def test_sample_boundary(center):
    center = np.array(center)
    radius, spacing = R_MAX * math.sqrt(1 + EPS), 0.05
    v = sample_boundary(ZONES, center, radius, spacing)
    assert v.ndim == 2 and v.shape[1] == 2 and len(v) > 0
    assert np.all(np.linalg.norm(v - center, axis=1) <= radius + 1e-12)
    assert np.all(shapely.distance(shapely.boundary(UNION), shapely.points(v)) < 1e-12)
    assert np.min(np.linalg.norm(v - center, axis=1)) == pytest.approx(UNION.distance(Point(center)), abs=1e-12)
    verts = np.vstack([np.asarray(z.exterior.coords) for z in ZONES])
    near = verts[np.linalg.norm(verts - center, axis=1) <= radius]
    for vert in near:
        assert np.min(np.linalg.norm(v - vert, axis=1)) < 1e-12
    # every boundary point within the disk, away from its rim, has a sample within spacing / 2
    probe = shapely.get_coordinates(shapely.segmentize(shapely.boundary(UNION), 0.003))
    probe = probe[np.linalg.norm(probe - center, axis=1) <= radius - spacing]
    gaps = np.min(np.linalg.norm(probe[:, None, :] - v[None, :, :], axis=2), axis=1)
    assert gaps.max() <= spacing / 2 + 1e-9


def test_sample_boundary_far_away_is_empty():
    assert sample_boundary(ZONES, np.array([2.4, 1.9]), 0.5).shape == (0, 2)


# ---------------------------------------------------------------------------------------------------------------
# safety ellipsoid, equation (2)
# ---------------------------------------------------------------------------------------------------------------


def test_problem_is_dpp_and_built_once():
    sdp = SafetyEllipsoidSDP(128, R_MIN, R_MAX, EPS)
    assert sdp.problem.is_dcp(dpp=True)
    assert len(sdp.problem.parameters()) == 2
    e, p = np.array([1.3, 0.1]), np.array([1.35, 0.6])  # 0.25 m right of the L's bar: an ellipse long in y
    v = sample_boundary(ZONES, e, R_MAX * math.sqrt(1 + EPS))
    a = sdp.solve(e, p, v)
    assert 32 < len(v) <= 128
    b = SafetyEllipsoidSDP(128, R_MIN, R_MAX, EPS).solve(e, p, v)
    with pytest.raises(ValueError, match="max_samples"):
        SafetyEllipsoidSDP(32, R_MIN, R_MAX, EPS).solve(e, p, v)
    assert a is not None and b is not None
    np.testing.assert_array_equal(a, b)  # the same data give the same answer, whatever the instance solved before
    # the functional form pads to another size: min trace Q does not fix Q's off-diagonal, so compare the objective
    c = safety_ellipsoid(e, p, v)
    assert np.trace(c) == pytest.approx(np.trace(a), rel=1e-7)


def test_direct_clarabel_call_solves_the_cvxpy_problem():
    """The second-order-cone form handed to Clarabel has the optimum of the compiled cvxpy SDP (min trace Q fixes
    the trace, not always the off-diagonal) and the same feasibility, on random placements near both zones."""
    rng = np.random.default_rng(7)
    sdp = SafetyEllipsoidSDP(128, R_MIN, R_MAX, EPS)
    compared = infeasible = 0
    for e in free_points(ZONES, 300, rng):
        p = e + rng.uniform(-0.6, 0.6, 2)
        v = sample_boundary(ZONES, e, R_MAX * math.sqrt(1 + EPS))
        d2 = np.sum((v - e) ** 2, axis=1)
        d2 = d2[d2 <= R_MAX**2 * (1 + EPS)]
        if (len(d2) and d2.min() < R_MIN**2 * (1 + EPS)) or np.sum((p - e) ** 2) > R_MAX**2 * (1 - EPS):
            continue  # infeasibility certified before any solver runs
        sdp.solve(e, p, v)  # sets the parameters to this placement
        status, q = sdp._solve_clarabel()
        sdp.problem.solve(solver="CLARABEL", warm_start=False)
        assert (status == "optimal") == (sdp.problem.status == "optimal"), (e, p)
        if status == "optimal":
            assert q[0] + q[2] == pytest.approx(sdp.problem.value, rel=1e-6, abs=1e-7)
            compared += 1
        else:
            infeasible += 1
    assert compared > 100 and infeasible > 0


@pytest.mark.parametrize("samples", [np.zeros((0, 2)), np.array([[2.3, 1.8], [-2.0, -1.9]])])
def test_open_space_gives_the_largest_circle(samples):
    Q = safety_ellipsoid(np.array([0.0, 1.5]), np.array([0.4, 1.2]), samples)
    np.testing.assert_allclose(Q, np.eye(2) / R_MAX**2, atol=1e-7)


def test_single_wall_has_the_analytic_optimum():
    # A wall y = e_y - h under the evader: Q = diag(1 / r_max^2, (1 + eps) / h^2) (the problem is symmetric in x).
    h = 0.4
    e = np.array([0.3, -1.5])
    xs = np.arange(-1.2, 1.2 + 1e-9, 0.01)
    wall = np.stack([e[0] + xs, np.full_like(xs, e[1] - h)], axis=1)
    Q = safety_ellipsoid(e, e + np.array([0.5, 0.0]), wall)
    np.testing.assert_allclose(Q, np.diag([1 / R_MAX**2, (1 + EPS) / h**2]), atol=1e-5)


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.filter_too_much])
@given(
    st.floats(-2.5, 2.5), st.floats(-2.0, 2.0), st.floats(0.0, 2 * math.pi), st.floats(0.0, 0.97), st.sampled_from(["L", "U"])
)
def test_safety_ellipsoid_constraints_hold(x, y, angle, dist, which):
    zone = L_ZONE if which == "L" else U_ZONE
    e = np.array([x, y])
    assume(not shapely.intersects_xy(zone, x, y))
    p = e + dist * np.array([math.cos(angle), math.sin(angle)])
    v = sample_boundary(zone, e, R_MAX * math.sqrt(1 + EPS))
    Q = safety_ellipsoid(e, p, v)
    if Q is None:
        return
    values = np.linalg.eigvalsh(Q)
    assert values.min() >= 1 / R_MAX**2 - 1e-9 and values.max() <= 1 / R_MIN**2 + 1e-9
    assert quad(Q, e, p)[0] <= (1 - EPS) * (1 + CHECK)
    if len(v):
        assert quad(Q, e, v).min() >= (1 + EPS) * (1 - CHECK)


def test_infeasible_cases_return_none():
    e = np.array([1.5, 0.3])
    assert safety_ellipsoid(e, e + np.array([0.99, 0.0]), np.zeros((0, 2))) is None  # pursuer beyond r_max sqrt(1 - eps)
    assert safety_ellipsoid(e, e, np.array([e + np.array([0.15, 0.0])])) is None  # sample inside r_min sqrt(1 + eps)
    # A sample on the segment from e to p: no convex set holds e and p but not the sample (needs the solver).
    assert safety_ellipsoid(e, e + np.array([0.6, 0.0]), np.array([e + np.array([0.3, 0.0])])) is None


@pytest.mark.parametrize(
    "double",
    [
        lambda self, solver: (_ for _ in ()).throw(RuntimeError("solver crashed")),
        lambda self, solver: ("optimal", np.array([np.nan, 0.0, 1.0])),
        lambda self, solver: ("optimal", np.array([1.0, 0.0, 1.0])),  # I / r_max^2: violates the sample constraint
        lambda self, solver: ("solver_error", None),
    ],
    ids=["raises", "nan", "wrong", "no-answer"],
)
def test_solver_failures_give_none(monkeypatch, double):
    monkeypatch.setattr(SafetyEllipsoidSDP, "_solve_problem", double)
    e = np.array([1.3, 0.1])
    v = sample_boundary(ZONES, e, R_MAX * math.sqrt(1 + EPS))
    assert safety_ellipsoid(e, e + np.array([0.2, 0.2]), v) is None


@pytest.mark.parametrize(
    ("args", "match"),
    [((0.2, 0.1, 0.05), "r_min"), ((0.0, 1.0, 0.05), "r_min"), ((0.15, 1.0, 1.0), "eps"), ((0.15, 1.0, -0.1), "eps")],
)
def test_bad_parameters_are_rejected(args, match):
    with pytest.raises(ValueError, match=match):
        safety_ellipsoid(np.zeros(2), np.zeros(2), np.zeros((0, 2)), *args)
    with pytest.raises(ValueError, match=match):
        Planner(ZONES, *args)


# ---------------------------------------------------------------------------------------------------------------
# Algorithm 1
# ---------------------------------------------------------------------------------------------------------------


def check_plan(planner: Planner, p: np.ndarray, e: np.ndarray) -> None:
    result = planner.plan(p, e)
    t = result.target
    assert t.shape == (2,) and np.all(np.isfinite(t))
    assert not np.any(shapely.intersects_xy(np.array(ZONES, dtype=object), t[0], t[1])), result
    assert line_of_sight(p, t, ZONES), result
    if result.fallback is None:
        assert result.Q is not None
        assert UNION.distance(Point(t)) >= R_MIN * math.sqrt(1 + EPS) - 1e-9
        assert quad(result.Q, t, p)[0] <= (1 - EPS) * (1 + CHECK)
        v = planner.space.samples(t)
        if len(v):
            assert quad(result.Q, t, v).min() >= (1 + EPS) * (1 - CHECK)
    else:
        assert result.fallback in ("retreat", "hold")
    return result


@settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.floats(ARENA_LO[0], ARENA_HI[0]),
    st.floats(ARENA_LO[1], ARENA_HI[1]),
    st.floats(ARENA_LO[0], ARENA_HI[0]),
    st.floats(ARENA_LO[1], ARENA_HI[1]),
)
def test_plan_target_is_free_and_visible_hypothesis(planner, px, py, ex, ey):
    assume(not shapely.intersects_xy(UNION, px, py))
    check_plan(planner, np.array([px, py]), np.array([ex, ey]))


def test_plan_over_seeded_placements(planner):
    rng = np.random.default_rng(2024)
    pursuers = free_points(ZONES, 300, rng)
    targets = rng.uniform(ARENA_LO, ARENA_HI, size=(300, 2))  # about 8 % of them inside a zone
    fallbacks = 0
    for p, e in zip(pursuers, targets, strict=True):
        result = check_plan(planner, p, e)
        if result.Q is not None:
            # (2) only keeps the samples out; with 5 cm spacing the whole ellipse misses the zones here as well.
            ellipse = shapely.Polygon(Ellipse(result.target, result.Q).boundary_points(720))
            assert ellipse.intersection(UNION).area == 0.0, (p, e, result)
        if UNION.distance(Point(p)) >= planner.clearance:
            assert result.fallback is None, (p, e, result)
        fallbacks += result.fallback is not None
    assert fallbacks <= 0.05 * len(pursuers)  # only pursuers closer than `clearance` to a zone may need one


def test_plan_caps_and_a_failing_solver_keep_the_invariants(monkeypatch):
    capped = Planner(ZONES, max_outer=1, max_backoff=0)
    rng = np.random.default_rng(5)
    for p, e in zip(free_points(ZONES, 60, rng), rng.uniform(ARENA_LO, ARENA_HI, (60, 2)), strict=True):
        check_plan(capped, p, e)
    monkeypatch.setattr(SafetyEllipsoidSDP, "_solve_problem", lambda self, solver: ("solver_error", None))
    failing = Planner(ZONES)
    for p, e in zip(free_points(ZONES, 20, rng), rng.uniform(ARENA_LO, ARENA_HI, (20, 2)), strict=True):
        result = check_plan(failing, p, e)
        assert result.Q is None and result.fallback in ("retreat", "hold")


def test_in_free_space_with_line_of_sight_the_target_is_the_evader(planner):
    p, e = np.array([1.9, 1.5]), np.array([1.6, 0.9])
    result = planner.plan(p, e)
    assert result.fallback is None and result.iterations == 1 and result.backoffs == 0
    np.testing.assert_array_equal(result.target, e)


def test_far_evader_backs_off_towards_the_pursuer(planner):
    # 3 m apart in open space: (2) needs ||p - e|| <= r_max sqrt(1 - eps); step 21 halves the distance each time.
    p, e = np.array([-2.4, 1.9]), np.array([0.5, 1.9])
    result = planner.plan(p, e)
    assert result.backoffs == math.ceil(math.log2(np.linalg.norm(e - p) / (R_MAX * math.sqrt(1 - EPS))))
    np.testing.assert_allclose(result.target, p + 0.5**result.backoffs * (e - p), atol=1e-12)


def test_target_inside_a_zone_becomes_a_point_of_its_bounding_ellipse(planner):
    # (0.9, 0.0) is in the L's bar, nearer its right edge; the pursuer waits on E_L, on that side.
    p = np.array([1.6, 0.5])
    result = planner.plan(p, np.array([0.9, 0.0]))
    ell = planner.ellipses[1]
    assert result.fallback is None
    assert quad(ell.shape, ell.center, result.target)[0] <= 1.0 + 1e-9
    assert not quad(ell.shape, ell.center, result.target)[0] <= 1.0 - 1e-3  # on it, not inside
    assert result.target[0] > 1.05


def test_pursuer_inside_a_zone_escapes(planner):
    result = planner.plan(np.array([0.8, 0.2]), np.array([2.0, 1.0]))
    assert result.fallback == "escape" and result.Q is None
    assert UNION.distance(Point(result.target)) >= planner.clearance


@pytest.mark.parametrize(
    ("start", "evader"),
    [
        ((0.25, -1.89), (1.27, 0.15)),  # behind the L's bar, close to it
        ((-1.70, 1.88), (0.08, -1.54)),  # round the U's right arm
        ((-2.42, -0.03), (2.36, -0.86)),  # across the arena, past both zones
        ((-1.2, 1.6), (-1.2, 0.35)),  # down into the U's pocket
    ],
)
def test_closed_loop_pursuer_reaches_the_evader_without_entering_a_zone(start, evader):
    # A kinematic pursuer moving at most 2 cm per step towards its dummy evader (the detour planner).
    planner = Planner(ZONES)
    p, e = np.array(start), np.array(evader)
    for _ in range(400):
        target = planner.plan(p, e).target
        step = target - p
        length = float(np.linalg.norm(step))
        q = p + (step if length <= 0.02 else 0.02 * step / length)
        if np.any(q != p):
            assert not UNION.intersects(LineString([p, q])) or UNION.touches(LineString([p, q]))
        p = q
        if np.linalg.norm(p - e) < 1e-3:
            break
    assert np.linalg.norm(p - e) < 1e-3


def test_without_zones_the_planner_only_limits_the_reach():
    result = Planner([]).plan(np.array([-2.0, 0.0]), np.array([2.0, 0.0]))
    assert result.fallback is None and result.backoffs == 3  # 4 m -> 0.5 m after three halvings
    np.testing.assert_allclose(result.Q, np.eye(2) / R_MAX**2, atol=1e-7)


def test_both_variants_plan_from_behind_the_l():
    p, e = np.array([0.2, -1.8]), np.array([1.4, 0.2])
    for detour in (True, False):
        assert Planner(ZONES, detour=detour).plan(p, e).fallback is None


def test_planner_rejects_bad_input():
    with pytest.raises(ValueError, match="theta_p"):
        Planner(ZONES, theta_p=1.0)
    with pytest.raises(ValueError, match="clearance"):
        Planner(ZONES, clearance=0.1)
    with pytest.raises(ValueError, match=r"zones\[1\]"):
        Planner([L_ZONE, "U"])
    with pytest.raises(ValueError, match="pursuer"):
        Planner(ZONES).plan(np.zeros(3), np.zeros(2))


def test_plan_reuses_a_previous_ellipse_only_where_it_satisfies_equation_2():
    planner = Planner([Polygon([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])])
    pursuer, target = np.array([-1.2, 0.4]), np.array([-0.6, 0.5])
    first = planner.plan(pursuer, target)
    assert first.Q is not None and first.fallback is None
    again = planner.plan(pursuer, target + np.array([0.0, 0.01]), reuse=first.Q)
    assert np.array_equal(again.Q, first.Q) or not planner.ellipse_valid(first.Q, again.target, pursuer)
    assert planner.ellipse_valid(again.Q, again.target, pursuer)
    shrunk_far = first.Q * 100.0  # a tiny ellipse no longer holds the pursuer: it must not be reused
    third = planner.plan(pursuer, target, reuse=shrunk_far)
    assert not np.array_equal(third.Q, shrunk_far) and planner.ellipse_valid(third.Q, third.target, pursuer)
    too_large = np.eye(2) / (2.0 * R_MAX) ** 2  # holds the pursuer, keeps the samples out, but breaks Q >= I / r_max^2
    assert not planner.ellipse_valid(too_large, np.array([-1.5, 0.5]), np.array([-1.4, 0.5]))
    open_space = planner.plan(np.array([-2.0, 1.8]), np.array([-1.9, 1.8]), reuse=too_large)
    assert not np.array_equal(open_space.Q, too_large)
    assert planner.ellipse_valid(open_space.Q, open_space.target, np.array([-2.0, 1.8]))
