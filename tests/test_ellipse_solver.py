"""The dedicated solver of (2) against Clarabel, on random zones and the test shapes, and its place among the solvers.

Whenever Clarabel finds a verified optimum the dedicated solver must find one too (or, on a small fraction, leave it
to the fallback) with the same trace to 1e-6, and when Clarabel certifies infeasibility the dedicated solver must not
produce an answer that passes the verification.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
import shapely
from geometry_shapes import ZONES
from shapely import affinity
from shapely.geometry import Point, Polygon

from baselines.ellipse_solver import INFEASIBLE, NOT_SOLVED, SOLVED, certified_infeasible, solve_ellipse
from baselines.ellipsoid_sdp import (
    DEDICATED,
    DEFAULT_EPS,
    DEFAULT_R_MAX,
    DEFAULT_R_MIN,
    SafetyEllipsoidSDP,
    satisfies_constraints,
)
from baselines.zone_queries import sample_boundary

R_MIN, R_MAX, EPS = DEFAULT_R_MIN, DEFAULT_R_MAX, DEFAULT_EPS
RADIUS = R_MAX * math.sqrt(1 + EPS)


def random_zone(rng: np.random.Generator) -> Polygon:
    """A random rotated rectangle, convex hull of random points, or star-shaped (non-convex) polygon."""
    kind, centre, size = rng.integers(3), rng.uniform(-2.0, 2.0, 2), rng.uniform(0.1, 1.2)
    if kind == 0:
        w, h = size, rng.uniform(0.05, 1.0) * size
        zone = Polygon([(-w, -h), (w, -h), (w, h), (-w, h)])
        zone = affinity.rotate(zone, rng.uniform(0, 180), origin=(0, 0))
    elif kind == 1:
        zone = shapely.MultiPoint(rng.normal(0.0, size, (8, 2))).convex_hull
    else:
        angles = np.sort(rng.uniform(0, 2 * np.pi, 9))
        radii = size * rng.uniform(0.3, 1.0, 9)
        zone = Polygon(np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=1)).buffer(0)
        zone = zone if isinstance(zone, Polygon) else zone.convex_hull  # a star with a gap over pi can split
    return affinity.translate(zone, *centre)


def random_instance(rng: np.random.Generator, zones: list[Polygon]):
    """``(e, p, v)``: a centre outside the zones and within 1 m of them, a pursuer within r_max, their samples."""
    union = shapely.union_all(zones)
    while True:
        e = rng.uniform(-2.7, 2.7, 2)
        gap = union.distance(Point(e))
        if 0.0 < gap < 1.0:
            p = e + rng.uniform(0.0, R_MAX) * np.array([math.cos(a := rng.uniform(0, 2 * np.pi)), math.sin(a)])
            return e, p, sample_boundary(zones, e, RADIUS)


def relative(e, p, v):
    """The solver's inputs: the samples within ``r_max sqrt(1 + eps)`` and the pursuer, relative to ``e``."""
    d = v - e
    return np.ascontiguousarray(d[np.einsum("ij,ij->i", d, d) <= RADIUS**2]), p - e


def instances(n: int, seed: int):
    rng = np.random.default_rng(seed)
    for k in range(n):
        zones = ZONES if k % 4 == 0 else [random_zone(rng) for _ in range(rng.integers(1, 4))]
        yield random_instance(rng, zones)


def test_dedicated_solver_matches_clarabel_on_random_instances():
    sdp = SafetyEllipsoidSDP(512, R_MIN, R_MAX, EPS)
    solved = fallbacks = infeasible = certified = 0
    for e, p, v in instances(400, seed=11):
        d, dp = relative(e, p, v)
        status, q = solve_ellipse(d, dp, R_MIN, R_MAX, EPS)
        ruled_out = (len(d) and np.min(np.sum(d * d, axis=1)) < R_MIN**2 * (1 + EPS)) or dp @ dp > R_MAX**2 * (1 - EPS)
        if ruled_out:
            assert status == INFEASIBLE
            continue
        sdp.solve(e, p, v)  # sets the data Clarabel reads
        clarabel_status, clarabel_q = sdp._solve_clarabel()
        ours = sdp._verified(q, d, dp) if status == SOLVED else None
        if clarabel_status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
            assert ours is None, (e, p)
            infeasible += 1
            certified += status == INFEASIBLE
            continue
        assert status != INFEASIBLE, (e, p)  # the certificate never rules out what Clarabel solves
        theirs = sdp._verified(clarabel_q, d, dp) if clarabel_q is not None else None
        if theirs is None:
            continue
        if ours is None:
            fallbacks += 1
            continue
        solved += 1
        assert satisfies_constraints(np.array([[q[0], q[1]], [q[1], q[2]]]), d, dp, R_MIN, R_MAX, EPS)
        assert np.trace(ours) == pytest.approx(np.trace(theirs), rel=1e-6), (e, p)
    assert solved > 200 and infeasible > 10
    assert fallbacks <= 0.01 * solved
    assert certified >= 0.9 * infeasible  # most infeasible problems are proved so without Clarabel


def test_pair_certificate_is_sound_and_finds_what_one_sample_rules_out():
    """On problems of one sample and the pursuer (where a pair is all there is), ``certified_infeasible`` says True
    exactly when Clarabel finds (2) infeasible, but for problems within a hair of the boundary, where it may say
    False; it never says True for a problem Clarabel solves, here or on the random maps' full problems."""
    rng = np.random.default_rng(4)
    sdp = SafetyEllipsoidSDP(512, R_MIN, R_MAX, EPS)
    agree = infeasible = total = 0
    for _ in range(600):
        e = np.zeros(2)
        p = rng.uniform(-R_MAX, R_MAX, 2)
        v = (p * rng.uniform(0.2, 1.5) + rng.normal(0.0, 0.3, 2))[None]  # often near the line to the pursuer
        d, dp = relative(e, p, v)
        if (len(d) and np.min(np.sum(d * d, axis=1)) < R_MIN**2 * (1 + EPS)) or dp @ dp > R_MAX**2 * (1 - EPS):
            continue
        sdp.solve(e, p, v)
        status, _ = sdp._solve_clarabel()
        theirs = status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE)
        ours = certified_infeasible(d, dp, R_MIN, R_MAX, EPS)
        assert not (ours and not theirs), (p, v)
        total += 1
        infeasible += theirs
        agree += ours == theirs
    assert infeasible > 50 and agree >= 0.98 * total
    for e, p, v in instances(300, seed=12):
        d, dp = relative(e, p, v)
        if certified_infeasible(d, dp, R_MIN, R_MAX, EPS) and not (
            (len(d) and np.min(np.sum(d * d, axis=1)) < R_MIN**2 * (1 + EPS)) or dp @ dp > R_MAX**2 * (1 - EPS)
        ):
            sdp.solve(e, p, v)
            assert sdp._solve_clarabel()[0] in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE), (e, p)


def test_single_wall_has_the_analytic_optimum():
    # A wall at distance h below the centre: Q = diag(1 / r_max^2, (1 + eps) / h^2).
    h = 0.4
    xs = np.arange(-1.0, 1.0 + 1e-9, 0.01)
    wall = np.stack([xs, np.full_like(xs, -h)], axis=1)
    status, q = solve_ellipse(wall, np.array([0.5, 0.0]), R_MIN, R_MAX, EPS)
    assert status == SOLVED
    np.testing.assert_allclose(q, [1 / R_MAX**2, 0.0, (1 + EPS) / h**2], rtol=1e-8, atol=1e-8)


def test_open_space_gives_the_largest_circle():
    for dp in (np.zeros(2), np.array([0.3, -0.2]), np.array([0.0, R_MAX * math.sqrt(1 - EPS)])):
        status, q = solve_ellipse(np.zeros((0, 2)), dp, R_MIN, R_MAX, EPS)
        assert status == SOLVED
        np.testing.assert_allclose(q, [1 / R_MAX**2, 0.0, 1 / R_MAX**2], atol=1e-9)


def test_exact_infeasibility_tests_and_failures_give_nan():
    near = np.array([[R_MIN, 0.0]])  # inside r_min sqrt(1 + eps)
    for args, expected in [
        ((near, np.zeros(2)), INFEASIBLE),
        ((np.zeros((1, 2)), np.zeros(2)), INFEASIBLE),  # a sample at the centre
        ((np.zeros((0, 2)), np.array([R_MAX, 0.0])), INFEASIBLE),  # pursuer beyond r_max sqrt(1 - eps)
        ((np.array([[0.3, 0.0]]), np.array([0.6, 0.0])), INFEASIBLE),  # a sample between centre and pursuer: the pair
        ((np.array([[np.nan, 0.5]]), np.zeros(2)), NOT_SOLVED),
    ]:
        status, q = solve_ellipse(*args, R_MIN, R_MAX, EPS)
        assert status == expected, args
        assert np.isnan(q).all()


def test_dedicated_solver_is_first_and_goes_through_the_seam(monkeypatch):
    e = np.array([1.3, 0.1])
    v = sample_boundary(ZONES, e, RADIUS)
    assert SafetyEllipsoidSDP.SOLVERS[0] == DEDICATED
    calls = []
    real = SafetyEllipsoidSDP._solve_problem

    def recording(self, solver):
        calls.append(solver)
        return real(self, solver)

    monkeypatch.setattr(SafetyEllipsoidSDP, "_solve_problem", recording)
    sdp = SafetyEllipsoidSDP(128, R_MIN, R_MAX, EPS)
    first = sdp.solve(e, e + np.array([0.2, 0.2]), v)
    assert first is not None and calls == [DEDICATED]

    def dedicated_fails(self, solver):
        calls.append(solver)
        return ("solver_error", None) if solver == DEDICATED else real(self, solver)

    calls.clear()
    monkeypatch.setattr(SafetyEllipsoidSDP, "_solve_problem", dedicated_fails)
    second = sdp.solve(e, e + np.array([0.2, 0.2]), v)
    assert second is not None and calls == [DEDICATED, cp.CLARABEL]
    assert np.trace(second) == pytest.approx(np.trace(first), rel=1e-6)
