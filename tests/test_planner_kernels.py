"""The compiled Algorithm 1's ring searches against plain formulations of what they compute."""

from __future__ import annotations

import numpy as np
import pytest

import pursuit_env
from baselines import planner_kernels as pk
from baselines import segment_kernels as sk
from baselines import zone_kernels as zk
from baselines.planner import Planner


def _brute_route(planner: Planner, k: int, p: np.ndarray, e: np.ndarray) -> tuple[int, float]:
    """``route``'s answer by trying every start and goal pair: ``(index, cost)``, (-1, inf) if none."""
    g, c = planner.geometry, planner.clearance
    lo, hi = g.ring_start[k], g.ring_start[k + 1]
    free = [i for i in range(lo, hi) if g.ring_free[i]]
    pts = g.ring_points

    def clear(a, b):
        return sk.clear(a[0], a[1], b[0], b[1], c, g.edges, g.zone_start)

    goals = [t for t in free if clear(pts[t], e)]
    if not goals and free:
        j = pk.nearest_visible(g, k, e[0], e[1])
        goals = [j if j >= 0 else min(free, key=lambda t: np.hypot(*(pts[t] - e)))]

    def ring(a, b):
        d = abs(g.ring_arc[a] - g.ring_arc[b])
        if g.ring_closed[k]:
            return min(d, g.ring_length[k] - d)
        return d if g.ring_piece[a] == g.ring_piece[b] else np.inf

    best, best_cost = -1, np.inf
    for s in free:
        if not clear(p, pts[s]):
            continue
        for t in goals:
            cost = np.hypot(*(pts[s] - p)) + ring(s, t) + np.hypot(*(pts[t] - e))
            if cost < best_cost:
                best, best_cost = s, cost
    return best, best_cost


@pytest.mark.parametrize("scenario", ["paper", "two_zones", "urban"])
def test_route_takes_the_cheapest_clear_start(scenario):
    zones = list(pursuit_env.load_scenario(scenario).polygons)
    planner = Planner(zones)
    g = planner.geometry
    rng = np.random.default_rng(4)
    lo, hi = np.min(g.ring_points, axis=0) - 0.5, np.max(g.ring_points, axis=0) + 0.5
    found = 0
    for _ in range(80):
        p, e = rng.uniform(lo, hi), rng.uniform(lo, hi)
        if zk.holder(p[0], p[1], g.edges, g.zone_start) >= 0:
            continue
        k = int(rng.integers(len(zones)))
        got = pk.route(g, k, p[0], p[1], e[0], e[1], planner.clearance)
        want, cost = _brute_route(planner, k, p, e)
        assert (got < 0) == (want < 0)
        if got >= 0:
            found += 1
            pts = g.ring_points
            got_cost = np.hypot(*(pts[got] - p)) + _brute_cost_from(planner, k, got, p, e)
            assert got == want or got_cost == pytest.approx(cost, rel=1e-12, abs=1e-12)
    assert found >= 20


def _brute_cost_from(planner: Planner, k: int, s: int, p: np.ndarray, e: np.ndarray) -> float:
    """The cheapest ring distance plus final leg from start ``s`` (the goals as ``_brute_route`` picks them)."""
    g, c = planner.geometry, planner.clearance
    lo, hi = g.ring_start[k], g.ring_start[k + 1]
    pts = g.ring_points
    free = [i for i in range(lo, hi) if g.ring_free[i]]
    goals = [t for t in free if sk.clear(pts[t, 0], pts[t, 1], e[0], e[1], c, g.edges, g.zone_start)]
    if not goals:
        j = pk.nearest_visible(g, k, e[0], e[1])
        goals = [j if j >= 0 else min(free, key=lambda t: np.hypot(*(pts[t] - e)))]
    best = np.inf
    for t in goals:
        d = abs(g.ring_arc[s] - g.ring_arc[t])
        d = min(d, g.ring_length[k] - d) if g.ring_closed[k] else (d if g.ring_piece[s] == g.ring_piece[t] else np.inf)
        best = min(best, d + np.hypot(*(pts[t] - e)))
    return best


def test_constraint_generation_finds_the_optimum_of_all_the_samples():
    """``_solve_generated`` solves (2) on a few samples at a time; its answer is the full problem's optimum (same
    trace to the solver's accuracy) and satisfies every sample's constraint."""
    from baselines.ellipse_solver import SOLVED, solve_ellipse
    from baselines.zone_queries import sample_boundary

    zones = list(pursuit_env.load_scenario("urban").polygons)
    planner = Planner(zones)
    prm = planner.parameters
    rng = np.random.default_rng(8)
    solved = 0
    for _ in range(600):
        e = rng.uniform(-2.5, 2.5, 2)
        p = e + rng.normal(scale=0.4, size=2)
        d = sample_boundary(zones, e, prm.sample_radius) - e
        d = np.ascontiguousarray(d[np.einsum("ij,ij->i", d, d) <= prm.r_max**2 * (1 + prm.eps)])
        if len(d) < 20:
            continue
        full_status, full = solve_ellipse(d, p - e, prm.r_min, prm.r_max, prm.eps)
        status, q = pk._solve_generated(d, p - e, prm)
        assert status == full_status
        if status == SOLVED:
            solved += 1
            assert q[0] + q[2] == pytest.approx(full[0] + full[2], rel=1e-7)
            values = d[:, 0] * (q[0] * d[:, 0] + q[1] * d[:, 1]) + d[:, 1] * (q[1] * d[:, 0] + q[2] * d[:, 1])
            assert values.min() >= (1 + prm.eps) * (1 - 1e-8)
    assert solved >= 30
