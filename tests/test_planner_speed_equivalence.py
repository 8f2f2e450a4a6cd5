"""The planner's shortcuts give the answers of the plain computations they replace, bit for bit.

The planner remembers answers (``free_space.Memo``), decides segment clearances by compiled kernels instead of
shapely's ``dwithin`` (``FreeSpace.clear``), tests one segment's line of sight without array bookkeeping
(``zone_queries.visible_segment``), builds Clarabel's sparse matrix directly (``ellipsoid_sdp._csc``) and sets the
SDP's cvxpy Parameters lazily.  Each test runs the shortcut against the plain computation it stands for, and whole
plans with the memos switched off.  The kernels' agreement with shapely on every geometric question is tested in
``test_zone_kernels.py``.
"""

from __future__ import annotations

import math

import cvxpy as cp
import numpy as np
import pytest
import shapely
from geometry_shapes import ARENA_HI, ARENA_LO, L_ZONE, ZONES, free_points
from scipy import sparse

from baselines import ellipsoid_sdp
from baselines.ellipsoid_sdp import DEFAULT_EPS, DEFAULT_R_MAX, DEFAULT_R_MIN, SafetyEllipsoidSDP
from baselines.free_space import Memo
from baselines.planner import Planner
from baselines.zone_queries import sample_boundary, visible_segment, visible_segments

DONUT = shapely.Polygon(
    [(-2.2, -1.6), (-0.3, -1.6), (-0.3, 0.9), (-2.2, 0.9)], holes=[[(-1.7, -1.0), (-0.8, -1.0), (-0.8, 0.3), (-1.7, 0.3)]]
)
ZONE_SETS = {"U+L": ZONES, "hole+L": [DONUT, L_ZONE]}


def plain_clear(planner: Planner, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """``FreeSpace.clear`` computed by shapely: ``dwithin`` on every proper segment, the start of a point-like one."""
    starts, ends = np.broadcast_arrays(np.atleast_2d(starts), np.atleast_2d(ends))
    out = np.zeros(len(starts), dtype=bool)
    proper = np.linalg.norm(starts - ends, axis=1) > 1e-12
    if proper.any():
        lines = shapely.linestrings(np.stack([starts[proper], ends[proper]], axis=1))
        out[proper] = ~shapely.dwithin(planner.space.union, lines, planner.clearance)
    if not proper.all():
        out[~proper] = ~shapely.dwithin(planner.space.union, shapely.points(starts[~proper]), planner.clearance)
    return out


def same_plan(a, b) -> bool:
    def same(x, y):
        return (x is None and y is None) or (x is not None and y is not None and np.array_equal(x, y))

    return (
        same(a.target, b.target)
        and same(a.Q, b.Q)
        and (a.iterations, a.backoffs, a.fallback, a.reason) == (b.iterations, b.backoffs, b.fallback, b.reason)
    )


def walks(zones, n: int, seed: int):
    """Pursuer-target pairs, each followed for a few steps towards the plan's target (so ``reuse`` is exercised)."""
    rng = np.random.default_rng(seed)
    pursuers = free_points(zones, n, rng)
    targets = rng.uniform(ARENA_LO, ARENA_HI, size=(n, 2))
    targets[::5] = pursuers[::5]  # a pursuer on its own target
    return [(p, t, rng.normal(0.0, 0.01, (6, 2))) for p, t in zip(pursuers, targets, strict=True)]


def run_walks(planner: Planner, cases) -> list:
    results = []
    for p, t, noise in cases:
        x, reuse = p.copy(), None
        for step in noise:
            result = planner.plan(x, t, reuse)
            results.append(result)
            reuse = result.Q
            x = x + 0.15 * (result.target - x) + step
    return results


# ---------------------------------------------------------------------------------------------------------------
# the single helpers
# ---------------------------------------------------------------------------------------------------------------


def test_single_segment_line_of_sight_matches_the_vectorised_one():
    rng = np.random.default_rng(11)
    zones = [*ZONES, DONUT]
    corners = np.concatenate([shapely.get_coordinates(z) for z in zones])
    a = np.concatenate([rng.uniform(ARENA_LO, ARENA_HI, (400, 2)), corners, corners[:10]])
    b = np.concatenate([rng.uniform(ARENA_LO, ARENA_HI, (400, 2)), np.roll(corners, 1, axis=0), corners[:10] + 1e-13])
    b[::17] = a[::17]  # points
    expected = visible_segments(a, b, zones)
    got = [visible_segment(x, y, zones) for x, y in zip(a, b, strict=True)]
    np.testing.assert_array_equal(got, expected)
    assert visible_segment(a[0], b[0], []) is True


@pytest.mark.parametrize("zones", ZONE_SETS.values(), ids=ZONE_SETS.keys())
def test_clear_matches_dwithin_on_every_segment(zones):
    planner = Planner(zones)
    rng = np.random.default_rng(3)
    ends = rng.uniform(ARENA_LO, ARENA_HI, (600, 2))
    for start in rng.uniform(ARENA_LO, ARENA_HI, (6, 2)):
        np.testing.assert_array_equal(planner.space.clear(start, ends), plain_clear(planner, start, ends))
    for ring in planner._rings:
        for e in rng.uniform(ARENA_LO, ARENA_HI, (6, 2)):
            np.testing.assert_array_equal(planner.space.clear(ring.points, e), plain_clear(planner, ring.points, e))
    assert planner.space.clear(np.zeros((0, 2)), np.zeros((0, 2))).shape == (0,)


def test_direct_csc_matches_scipy():
    rng = np.random.default_rng(5)
    for trial in range(300):
        A = rng.normal(size=(int(rng.integers(1, 50)), 3)) * (rng.random((1, 3)) < 0.8) * (rng.random((1, 1)) < 0.95)
        A[rng.random(A.shape) < 0.3] = 0.0
        A[rng.random(A.shape) < 0.1] = -0.0
        ours, theirs = ellipsoid_sdp._csc(A), sparse.csc_matrix(A)
        assert ours.shape == theirs.shape
        for name in ("data", "indices", "indptr"):
            x, y = getattr(ours, name), getattr(theirs, name)
            assert x.dtype == y.dtype and np.array_equal(x, y), (trial, name)


def test_memo_returns_the_computed_value_and_evicts_the_oldest():
    memo = Memo(2)
    calls = []

    def compute(value):
        calls.append(value)
        return np.array([value])

    first = memo.get("a", lambda: compute(1.0))
    assert memo.get("a", lambda: compute(2.0)) is first and calls == [1.0]
    assert not first.flags.writeable
    memo.get("b", lambda: compute(3.0))
    memo.get("c", lambda: compute(4.0))  # evicts "a"
    assert memo.get("a", lambda: compute(5.0))[0] == 5.0 and calls == [1.0, 3.0, 4.0, 5.0]


def test_remembered_boundary_samples_cannot_be_altered():
    planner = Planner(ZONES)
    e = np.array([1.3, 0.1])
    v = planner.space.samples(e)
    np.testing.assert_array_equal(v, sample_boundary(ZONES, e, planner.sample_radius, planner.spacing))
    with pytest.raises(ValueError, match="read-only"):
        v[:] = 0.0
    np.testing.assert_array_equal(planner.space.samples(e), sample_boundary(ZONES, e, planner.sample_radius))


def test_sdp_parameters_follow_the_last_solve_and_scs_still_runs():
    e, p = np.array([1.3, 0.1]), np.array([1.5, 0.3])
    v = sample_boundary(ZONES, e, DEFAULT_R_MAX * math.sqrt(1 + DEFAULT_EPS))
    sdp = SafetyEllipsoidSDP(128, DEFAULT_R_MIN, DEFAULT_R_MAX, DEFAULT_EPS)
    Q = sdp.solve(e, p, v)
    assert Q is not None
    rows, pursuer = sdp._data
    problem = sdp.problem
    np.testing.assert_array_equal(sdp._rows.value, rows)
    np.testing.assert_array_equal(sdp._pursuer_row.value, pursuer)
    assert problem is sdp.problem
    scs = SafetyEllipsoidSDP(128, DEFAULT_R_MIN, DEFAULT_R_MAX, DEFAULT_EPS)
    scs.SOLVERS = (cp.SCS,)
    Q_scs = scs.solve(e, p, v)
    assert Q_scs is not None
    np.testing.assert_allclose(np.trace(Q_scs), np.trace(Q), rtol=1e-3)


# ---------------------------------------------------------------------------------------------------------------
# whole plans with the memos switched off
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("detour", [True, False], ids=["detour", "literal"])
@pytest.mark.parametrize("zones", ZONE_SETS.values(), ids=ZONE_SETS.keys())
def test_plans_do_not_depend_on_the_memos(monkeypatch, zones, detour):
    cases = walks(zones, 40, seed=17)
    fast = run_walks(Planner(zones, detour=detour), cases)
    monkeypatch.setattr(Memo, "get", lambda self, key, compute: compute())
    plain = run_walks(Planner(zones, detour=detour), cases)
    assert len(fast) == len(plain) == 240
    mismatches = [k for k, (a, b) in enumerate(zip(fast, plain, strict=True)) if not same_plan(a, b)]
    assert not mismatches, [(fast[k], plain[k]) for k in mismatches[:3]]
    assert sum(r.fallback is None for r in fast) > 100  # the normal path is exercised, not only fallbacks


def test_one_planner_answers_the_same_in_any_call_order():
    planner = Planner(ZONES)
    rng = np.random.default_rng(23)
    pursuers = free_points(ZONES, 60, rng)
    targets = rng.uniform(ARENA_LO, ARENA_HI, size=(60, 2))
    forward = [planner.plan(p, t) for p, t in zip(pursuers, targets, strict=True)]
    backward = [planner.plan(p, t) for p, t in zip(pursuers[::-1], targets[::-1], strict=True)][::-1]
    fresh = [Planner(ZONES).plan(p, t) for p, t in zip(pursuers[:10], targets[:10], strict=True)]
    assert all(same_plan(a, b) for a, b in zip(forward, backward, strict=True))
    assert all(same_plan(a, b) for a, b in zip(forward[:10], fresh, strict=True))
