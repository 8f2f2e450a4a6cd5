"""Algorithm 1 with Procedure 1, compiled: the dummy evader ``e_i*`` and ``Q_eps`` of one pursuer in one call.

The reading of the algorithm is :class:`baselines.planner.Planner`'s (its docstring lists every choice); this module
is its per-step loop as numba code on arrays, so that one call plans a pursuer without Python in between, and a
batched controller can plan the pursuers of many worlds in one loop.  The zone geometry is
``baselines.zone_kernels``' and ``baselines.segment_kernels``', the SDP (2) ``baselines.ellipse_solver``'s dedicated solver.

What stays in Python, signalled by the status :func:`plan` returns:

* ``ESCAPE``: the pursuer is in a zone (its escape point is a search with shapely);
* ``FALLBACK``: a cap was hit or no point of ``E_Z`` is visible (the "retreat" / "hold" results, rare);
* ``NEEDS_SDP``: the dedicated solver neither solved (2) at a point nor proved it infeasible.  The caller solves it
  there with Clarabel (``SafetyEllipsoidSDP``) and calls :func:`plan` again with the answer among the
  ``overrides``: the computation is deterministic, so the second call reaches the same point and takes the given
  answer.  A plan thus depends on its inputs only, whichever solver answered.

Geometry (:class:`PlanGeometry`, built once per planner): the zones' edge table, their boundary samples, and each
zone's ring ``E_Z`` as points with their arc length, whether each is free (keeps the clearance from every zone),
the run of free points holding it, the perimeter and whether every point is free; and one memo, the ring points
with a clear segment to the last evader asked about (the pursuers of a world chase the same one), keyed by the exact
bits of the ring and point, so that an answer never depends on whether it was remembered.  A geometry is not to be
shared between threads.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from pursuit_env.compiled import compiled

from .ellipse_solver import CHECK_TOL, INFEASIBLE, NOT_SOLVED, SOLVED, certified_infeasible, solve_ellipse
from .segment_kernels import clear, first_obstacle, too_close, visible
from .zone_kernels import holder, nearest_boundary_point, samples_near

__all__ = ["ESCAPE", "FALLBACK", "NEEDS_SDP", "OK", "PlanGeometry", "plan"]

OK, FALLBACK, ESCAPE, NEEDS_SDP = 0, 1, 2, 3
#: ``FALLBACK`` reasons (``PlanResult.reason``), by code
REASONS = ("outer_cap", "backoff_cap", "no_visible_point")
_OUTER_CAP, _BACKOFF_CAP, _NO_VISIBLE = 0, 1, 2
#: answers given in ``overrides`` (column 2): ``Q`` in columns 3-5 as ``(Q00, Q01, Q11)``, or none
OVERRIDE_SOLVED, OVERRIDE_NONE = 1.0, 0.0


class PlanGeometry(NamedTuple):
    """The arrays :func:`plan` reads: the zones (``edges``, ``zone_start``), their boundary samples (``samples``,
    ``sample_start``) and the rings ``E_Z`` (``ring_*``, ring ``k`` at rows ``ring_start[k]:ring_start[k + 1]``)."""

    edges: np.ndarray
    zone_start: np.ndarray
    samples: np.ndarray
    sample_start: np.ndarray
    ring_points: np.ndarray
    ring_free: np.ndarray
    ring_arc: np.ndarray
    ring_piece: np.ndarray
    ring_start: np.ndarray
    ring_length: np.ndarray
    ring_closed: np.ndarray
    goal_key: np.ndarray  # (4,): ring, e_x, e_y, found of the goals in goal_mask (a memo: the pursuers of a step
    goal_mask: np.ndarray  # share the evader); (max ring size,) bool


class PlanParameters(NamedTuple):
    """The planner's numbers (``Planner``'s attributes of the same names)."""

    r_min: float
    r_max: float
    eps: float
    clearance: float
    theta_p: float
    sample_radius: float
    max_outer: int
    max_backoff: int
    detour: bool
    dedicated: bool  # solve (2) here with the dedicated solver (False: every SDP goes to the caller)


# ------------------------------------------------------------------------------------------------ ring searches


@compiled()
def nearest_visible(g, k, x, y):  # pragma: no cover - compiled
    """Procedure 1's step 6: the index of ring ``k``'s free point nearest to ``(x, y)`` with ``los``, or -1 (of equal
    distances the lower index first)."""
    lo, hi = g.ring_start[k], g.ring_start[k + 1]
    tried = np.zeros(hi - lo, dtype=np.bool_)
    while True:
        best, best_d = -1, np.inf
        for i in range(lo, hi):
            if g.ring_free[i] and not tried[i - lo]:
                d = math.hypot(g.ring_points[i, 0] - x, g.ring_points[i, 1] - y)
                if d < best_d:
                    best, best_d = i, d
        if best < 0:
            return -1
        if visible(x, y, g.ring_points[best, 0], g.ring_points[best, 1], g.edges, g.zone_start):
            return best
        tried[best - lo] = True


@compiled()
def _goals(g, k, ex, ey, clearance, goal):  # pragma: no cover - compiled
    """Mark in ``goal`` the free points of ring ``k`` with a clear segment to ``e``; if there is none, step 6's point
    (nearest to ``e`` with ``los``), or else the free point nearest to ``e``.  False when the ring has no free point."""
    lo, hi = g.ring_start[k], g.ring_start[k + 1]
    count, nearest, nearest_d = 0, -1, np.inf
    for i in range(lo, hi):
        goal[i - lo] = False
        if g.ring_free[i]:
            px, py = g.ring_points[i, 0], g.ring_points[i, 1]
            if clear(px, py, ex, ey, clearance, g.edges, g.zone_start):
                goal[i - lo] = True
                count += 1
            d = math.hypot(px - ex, py - ey)
            if d < nearest_d:
                nearest, nearest_d = i, d
    if nearest < 0:
        return False
    if count == 0:
        j = nearest_visible(g, k, ex, ey)
        goal[(nearest if j < 0 else j) - lo] = True
    return True


@compiled()
def _goal_costs(g, k, goal, ex, ey, h):  # pragma: no cover - compiled
    """``h[i]`` = the shortest ``ring distance(i, t) + |t - e|`` over the goal points ``t`` of ring ``k`` (inf where none
    is reachable through free points): two sweeps each way round (one lap would miss the routes across the ring's
    start when it is closed), resetting at blocked points."""
    lo, hi = g.ring_start[k], g.ring_start[k + 1]
    m = hi - lo
    laps = 2 if g.ring_closed[k] else 1
    for i in range(m):
        h[i] = np.inf
    for direction in (1, -1):
        f = np.inf
        for step in range(laps * m):
            j = step % m if direction == 1 else (m - 1 - step % m)
            i = lo + j
            if not g.ring_free[i]:
                f = np.inf
                continue
            if step > 0:
                prev = lo + (j - direction) % m
                gap = abs(g.ring_arc[i] - g.ring_arc[prev])
                if (j == 0 and direction == 1) or (j == m - 1 and direction == -1):
                    gap = g.ring_length[k] - gap  # across the start of a closed ring
                f += gap
            if goal[j]:
                f = min(f, math.hypot(g.ring_points[i, 0] - ex, g.ring_points[i, 1] - ey))
            h[j] = min(h[j], f)


@compiled()
def route(g, k, px, py, ex, ey, clearance):  # pragma: no cover - compiled
    """The detour: the first waypoint ``a`` (an index of ring ``k``) of the shortest route
    ``p -> a -> (along the ring) -> goal -> e``, ``a`` a free point with a clear segment from ``p``; -1 if none.

    The cost of starting at ``a`` is ``|a - p|`` plus the cheapest way on from ``a`` (:func:`_goal_costs`); the
    points are tried in the order of that cost (of equal costs the lower index first) and the first with a clear
    segment from ``p`` wins, so only a few clearance tests are made (and the costs are never sorted: the first or
    second cheapest point usually wins)."""
    lo, hi = g.ring_start[k], g.ring_start[k + 1]
    goal = g.goal_mask[: hi - lo]
    key = g.goal_key
    if not (key[0] == k and key[1] == ex and key[2] == ey):  # the same ring and evader: the goals are those computed
        key[0], key[1], key[2] = k, ex, ey
        key[3] = 1.0 if _goals(g, k, ex, ey, clearance, goal) else 0.0
    if key[3] == 0.0:
        return -1
    h = np.empty(hi - lo)
    _goal_costs(g, k, goal, ex, ey, h)
    cost = np.empty(hi - lo)
    for j in range(hi - lo):
        i = lo + j
        lead = math.hypot(g.ring_points[i, 0] - px, g.ring_points[i, 1] - py)
        cost[j] = lead + h[j] if g.ring_free[i] else np.inf
    while True:  # the cheapest point left (the lowest index of equal costs): the order of a stable sort, unsorted
        j, best = -1, np.inf
        for c in range(hi - lo):
            if cost[c] < best:
                j, best = c, cost[c]
        if j < 0:
            return -1
        i = lo + j
        if clear(px, py, g.ring_points[i, 0], g.ring_points[i, 1], clearance, g.edges, g.zone_start):
            return i
        cost[j] = np.inf


@compiled()
def arc_search(g, k, px, py, ex, ey, clearance):  # pragma: no cover - compiled
    """Steps 13-15: from ring ``k``'s point nearest to ``e``, the free point nearest in arc (either way round) with a
    clear segment from ``p``, else the nearest with ``los``; -1 if none (of equal arcs the lower index first)."""
    lo, hi = g.ring_start[k], g.ring_start[k + 1]
    z, z_d = lo, np.inf
    for i in range(lo, hi):
        d = math.hypot(g.ring_points[i, 0] - ex, g.ring_points[i, 1] - ey)
        if d < z_d:
            z, z_d = i, d
    best_clear, best_visible, arc_clear, arc_visible = -1, -1, np.inf, np.inf
    for i in range(lo, hi):
        if not g.ring_free[i]:
            continue
        arc = abs(g.ring_arc[i] - g.ring_arc[z])
        arc = min(arc, g.ring_length[k] - arc)
        qx, qy = g.ring_points[i, 0], g.ring_points[i, 1]
        if (arc < arc_visible or arc < arc_clear) and visible(px, py, qx, qy, g.edges, g.zone_start):
            if arc < arc_visible:
                best_visible, arc_visible = i, arc
            if arc < arc_clear and clear(px, py, qx, qy, clearance, g.edges, g.zone_start):
                best_clear, arc_clear = i, arc
    return best_clear if best_clear >= 0 else best_visible


# ------------------------------------------------------------------------------------------------ Procedure 1


@compiled()
def proximity(g, px, py, ex, ey, clearance, detour):  # pragma: no cover - compiled
    """Procedure 1: the dummy evader for ``line(p, e)`` (see ``Planner.proximity``)."""
    k, zx, zy = too_close(px, py, ex, ey, clearance, g.edges, g.zone_start)
    if k < 0:
        return ex, ey
    if detour:
        a = route(g, k, px, py, ex, ey, clearance)
        if a >= 0:
            return g.ring_points[a, 0], g.ring_points[a, 1]
    i = nearest_visible(g, k, zx, zy)
    if i < 0:
        return ex, ey
    return g.ring_points[i, 0], g.ring_points[i, 1]


@compiled()
def round_obstacle(g, px, py, ex, ey, clearance, detour):  # pragma: no cover - compiled
    """Steps 12-15: ``(found, x, y)``, a point of ``E_Zr`` that ``p`` sees, ``Z_r`` the zone ``line(p, e)`` crosses
    first."""
    r = first_obstacle(px, py, ex, ey, g.edges, g.zone_start)
    a = route(g, r, px, py, ex, ey, clearance) if detour else -1
    if a < 0:
        a = arc_search(g, r, px, py, ex, ey, clearance)
    if a < 0:
        return False, ex, ey
    return True, g.ring_points[a, 0], g.ring_points[a, 1]


# ------------------------------------------------------------------------------------------------ the SDP (2)


@compiled(inline="always")
def _eigenvalues(a, b, c):  # pragma: no cover - compiled
    """The eigenvalues ``(low, high)`` of the symmetric ``[[a, b], [b, c]]``."""
    mean, radius = 0.5 * (a + c), math.hypot(0.5 * (a - c), b)
    return mean - radius, mean + radius


@compiled()
def satisfies(q0, q1, q2, samples, n, ex, ey, px, py, prm):  # pragma: no cover - compiled
    """Whether ``Q = [[q0, q1], [q1, q2]]`` centred at ``e`` satisfies every constraint of (2) for the first ``n``
    ``samples`` (absolute coordinates) and the pursuer ``p``, each to ``CHECK_TOL`` relative to its bound: the test
    of ``baselines.ellipsoid_sdp.satisfies_constraints``."""
    low_bound = (1.0 + prm.eps) * (1.0 - CHECK_TOL)
    for i in range(n):
        dx, dy = samples[i, 0] - ex, samples[i, 1] - ey
        if dx * (q0 * dx + q1 * dy) + dy * (q1 * dx + q2 * dy) < low_bound:
            return False
    dx, dy = px - ex, py - ey
    if dx * (q0 * dx + q1 * dy) + dy * (q1 * dx + q2 * dy) > (1.0 - prm.eps) * (1.0 + CHECK_TOL):
        return False
    low, high = _eigenvalues(q0, q1, q2)
    return low >= (1.0 - CHECK_TOL) / prm.r_max**2 and high <= (1.0 + CHECK_TOL) / prm.r_min**2


@compiled()
def clipped(q0, q1, q2, prm):  # pragma: no cover - compiled
    """``[[q0, q1], [q1, q2]]`` with its eigenvalues clipped into ``[1 / r_max^2, 1 / r_min^2]``, as ``(Q00, Q01,
    Q11)`` (what ``SafetyEllipsoidSDP`` does to a solver's answer before it checks it)."""
    low, high = 1.0 / prm.r_max**2, 1.0 / prm.r_min**2
    l1, l2 = _eigenvalues(q0, q1, q2)
    l1, l2 = min(max(l1, low), high), min(max(l2, low), high)
    if q1 == 0.0:  # diagonal: each entry its own eigenvalue
        return min(max(q0, low), high), 0.0, min(max(q2, low), high)
    vx, vy = (l2 - q2, q1) if q0 >= q2 else (q1, l2 - q0)  # eigenvector of the larger eigenvalue
    norm = math.hypot(vx, vy)
    vx, vy = vx / norm, vy / norm
    return l2 * vx * vx + l1 * vy * vy, (l2 - l1) * vx * vy, l2 * vy * vy + l1 * vx * vx


@compiled()
def ellipse_at(samples, n, ex, ey, px, py, prm, Q):  # pragma: no cover - compiled
    """The SDP (2) centred at ``e`` for the first ``n`` samples and ``p``: 1 with ``Q`` (3,) written, 0 when it is
    infeasible, -1 when the dedicated solver neither solved nor refuted it, or is not to be used (the caller decides
    with ``SafetyEllipsoidSDP``)."""
    if not prm.dedicated:
        return -1
    limit = prm.r_max**2 * (1.0 + prm.eps)
    d = np.empty((n, 2))
    m, closest = 0, np.inf
    for i in range(n):
        dx, dy = samples[i, 0] - ex, samples[i, 1] - ey
        d2 = dx * dx + dy * dy
        if d2 <= limit:
            d[m, 0], d[m, 1] = dx, dy
            m += 1
            closest = min(closest, d2)
    if m and closest < prm.r_min**2 * (1.0 + prm.eps):
        return 0  # a sample inside r_min sqrt(1 + eps): no Q <= I / r_min^2 keeps it out
    dpx, dpy = px - ex, py - ey
    if dpx * dpx + dpy * dpy > prm.r_max**2 * (1.0 - prm.eps):
        return 0  # the pursuer beyond r_max sqrt(1 - eps): no Q >= I / r_max^2 holds it
    status, q = _solve_generated(d[:m], np.array([dpx, dpy]), prm)
    if status == INFEASIBLE:
        return 0
    if status == SOLVED:
        Q[0], Q[1], Q[2] = clipped(q[0], q[1], q[2], prm)
        if satisfies(Q[0], Q[1], Q[2], d, m, 0.0, 0.0, dpx, dpy, prm):
            return 1
    return -1


SECTORS = 16  # the first constraints of :func:`_solve_generated`: the nearest sample in each of these angle sectors
ROUNDS = 6  # then at most this many rounds of adding the violated samples, before solving with all of them


@compiled()
def _solve_generated(d, dp, prm):  # pragma: no cover - compiled
    """(2) for the samples ``d`` (relative to the centre) by constraint generation: solve with the nearest sample of
    each angle sector, add every sample the answer violates, and again, until it violates none (then the answer of
    the relaxed problem is feasible for the whole one, so it is its optimum); all samples after ``ROUNDS`` rounds.
    Most samples are far from binding, so a solve sees a few dozen rows instead of all of them."""
    m = d.shape[0]
    chosen = np.zeros(m, dtype=np.bool_)
    nearest, nearest_r2 = np.full(SECTORS, -1), np.full(SECTORS, np.inf)
    for i in range(m):
        sector = min(int((math.atan2(d[i, 1], d[i, 0]) + math.pi) / (2.0 * math.pi) * SECTORS), SECTORS - 1)
        r2 = d[i, 0] * d[i, 0] + d[i, 1] * d[i, 1]
        if r2 < nearest_r2[sector]:
            nearest[sector], nearest_r2[sector] = i, r2
    for sector in range(SECTORS):
        if nearest[sector] >= 0:
            chosen[nearest[sector]] = True
    bound = 1.0 + prm.eps
    for _ in range(ROUNDS):
        status, q = solve_ellipse(d[chosen], dp, prm.r_min, prm.r_max, prm.eps)
        if status == NOT_SOLVED and certified_infeasible(d, dp, prm.r_min, prm.r_max, prm.eps):
            return INFEASIBLE, q  # a pair among the samples left out proves it
        if status != SOLVED:
            return status, q
        added = False
        for i in range(m):
            if not chosen[i]:
                dx, dy = d[i, 0], d[i, 1]
                if dx * (q[0] * dx + q[1] * dy) + dy * (q[1] * dx + q[2] * dy) < bound:
                    chosen[i] = True
                    added = True
        if not added:
            return status, q
    return solve_ellipse(d, dp, prm.r_min, prm.r_max, prm.eps)


@compiled(inline="always")
def _override(overrides, ex, ey, Q):  # pragma: no cover - compiled
    """The caller's answer for the SDP at ``e`` (1 with ``Q``, 0: infeasible), or -1 when it gave none."""
    for o in range(overrides.shape[0]):
        if overrides[o, 0] == ex and overrides[o, 1] == ey:
            if overrides[o, 2] == OVERRIDE_SOLVED:
                Q[0], Q[1], Q[2] = overrides[o, 3], overrides[o, 4], overrides[o, 5]
                return 1
            return 0
    return -1


# ------------------------------------------------------------------------------------------------ Algorithm 1


@compiled()
def back_off(g, prm, px, py, ex, ey, reuse, has_reuse, overrides, buffer, out):  # pragma: no cover - compiled
    """Steps 18-25 at ``e``: the SDP (2), or ``reuse`` where it satisfies (2)'s constraints, moving ``e`` towards
    ``p`` (step 21) while infeasible.  ``OK`` with ``out[:5] = (e_x, e_y, Q00, Q01, Q11)`` and ``out[6]`` the
    back-offs; ``NEEDS_SDP`` with ``out[:2]`` the point; ``FALLBACK`` at the cap."""
    Q = np.empty(3)
    for b in range(prm.max_backoff + 1):
        n = samples_near(ex, ey, prm.sample_radius, g.samples, g.sample_start, g.edges, g.zone_start, buffer)
        if has_reuse and satisfies(reuse[0, 0], reuse[0, 1], reuse[1, 1], buffer, n, ex, ey, px, py, prm):
            found = 1
            Q[0], Q[1], Q[2] = reuse[0, 0], reuse[0, 1], reuse[1, 1]
        else:
            found = _override(overrides, ex, ey, Q)
            if found < 0:
                found = ellipse_at(buffer, n, ex, ey, px, py, prm, Q)
        out[0], out[1] = ex, ey
        if found < 0:
            return NEEDS_SDP
        if found == 1:
            if holder(ex, ey, g.edges, g.zone_start) >= 0 or not visible(px, py, ex, ey, g.edges, g.zone_start):
                return FALLBACK  # not expected (the points tried lie on a visible segment): fall back defensively
            out[2], out[3], out[4], out[6] = Q[0], Q[1], Q[2], b
            return OK
        ex, ey = prm.theta_p * px + (1.0 - prm.theta_p) * ex, prm.theta_p * py + (1.0 - prm.theta_p) * ey
    return FALLBACK


@compiled()
def plan(g, prm, px, py, tx, ty, reuse, has_reuse, overrides, out):  # pragma: no cover - compiled
    """Algorithm 1 for the pursuer at ``p`` and its target ``t``: the status (``OK``, ``FALLBACK``, ``ESCAPE`` or
    ``NEEDS_SDP``) and ``out`` (8,): ``e_x, e_y, Q00, Q01, Q11, iterations, back-offs, reason`` (``REASONS`` index of
    a ``FALLBACK``).  ``reuse`` (2, 2): the previous ``Q_eps`` if ``has_reuse``; ``overrides`` (m, 6): the caller's
    answers to the SDP at points (``x, y, OVERRIDE_SOLVED or OVERRIDE_NONE, Q00, Q01, Q11``)."""
    out[:] = 0.0
    if holder(px, py, g.edges, g.zone_start) >= 0:
        return ESCAPE
    buffer = np.empty((g.samples.shape[0] + g.zone_start.shape[0], 2))
    ex, ey, reason, it = tx, ty, _OUTER_CAP, 0
    for it in range(1, prm.max_outer + 1):
        k = holder(ex, ey, g.edges, g.zone_start)
        if k >= 0:  # steps 5-6
            ex, ey = nearest_boundary_point(k, ex, ey, g.edges, g.zone_start)
        if visible(px, py, ex, ey, g.edges, g.zone_start):  # steps 8-10
            ex, ey = proximity(g, px, py, ex, ey, prm.clearance, prm.detour)
        if not visible(px, py, ex, ey, g.edges, g.zone_start):  # steps 11-16
            found, x, y = round_obstacle(g, px, py, ex, ey, prm.clearance, prm.detour)
            if not found:
                reason = _NO_VISIBLE
                break
            ex, ey = proximity(g, px, py, x, y, prm.clearance, False)
            continue
        status = back_off(g, prm, px, py, ex, ey, reuse, has_reuse, overrides, buffer, out)
        if status != FALLBACK:
            out[5] = it
            return status
        reason = _BACKOFF_CAP
        break
    out[5], out[7] = it, reason
    return FALLBACK
