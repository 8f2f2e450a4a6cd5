"""The certified tracker's step over many worlds, compiled: Algorithm 1, then a kept, pooled or stored RMPC solution.

:func:`track_worlds` runs ``baselines.tracking.SafeTracker``'s per-pursuer path for the pursuers of every world in
one loop: Algorithm 1 (``planner_kernels.plan``), the deviation from the hover point, and in the certified mode the
search for a solution that certifies the step (the pursuer's kept one, the team pool without it, the library's
images; ``certified_search.smallest_certified``), ``u = F x``.  A pursuer whose step needs Python -- a planner
fallback, an SDP for Clarabel, or an RMPC solve -- stops its world there: the loop records the event and goes on
with the next world; the caller handles the event and calls again from that pursuer (``cursor``), with the plan it
computed (``given``).  So a world's pursuers are always handled in order, each seeing the pool as its teammates
left it, and a world's numbers do not depend on the others.

Arrays (``W`` worlds, ``n`` pursuers, ``P`` pool slots, ``K`` stored solutions, ``M`` symmetries, ``V`` vertices):
:class:`Solutions` holds per solution ``L^-1`` (``x^T Q^-1 x = ||L^-1 x||^2``), the input usage, Proposition 2's
Gram matrices (a kept library image's turned by its output map, so that it is checked at the safety ellipse
itself), the gain ``F``, the output rotation its check is taken under (the identity for every kept or pooled
solution, and for the stored ones, whose images the search takes through the mirrored step and ellipse) and
``gamma``; the kept solutions have shape ``(W, n, ...)``, the pool ``(W, P, ...)`` (oldest
first) and the library ``(K, ...)`` with its maps ``T^T`` (M, n_x, n_x), ``S`` (M, n_u, n_u) and ``R`` (M, 2, 2).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pursuit_env.compiled import compiled

from .certified_search import ellipse_factors, smallest_certified, smallest_certified_many
from .planner_kernels import OK
from .planner_kernels import plan as plan_kernel

__all__ = ["EVENT_NONE", "EVENT_PLAN", "EVENT_SOLVE", "Library", "Solutions", "track_worlds"]

#: what stopped a world (``events[w, 0]``): nothing (done), a plan that needs Python, a solve
EVENT_NONE, EVENT_PLAN, EVENT_SOLVE = 0, 1, 2


class Solutions(NamedTuple):
    """Stored solutions' arrays (leading dimensions: ``(W, n)`` kept, ``(W, P)`` pool, ``(K,)`` library)."""

    inverse_factors: np.ndarray
    usage: np.ndarray
    gram: np.ndarray
    gains: np.ndarray
    rotations: np.ndarray
    gamma: np.ndarray


class Library(NamedTuple):
    """The shipped library: its solutions and the symmetries its images are taken under."""

    solutions: Solutions
    lead_rows: np.ndarray  # the first rows of the L^-1 as columns, (LEAD_ROWS, n_x, K): ``smallest_certified_many``
    mirrors: np.ndarray  # T^T of every map, (M, n_x, n_x)
    state_maps: np.ndarray  # T, (M, n_x, n_x)
    input_maps: np.ndarray  # S, (M, n_u, n_u)
    output_maps: np.ndarray  # R, (M, 2, 2)


class TrackState(NamedTuple):
    """Per-world state of the certified mode: the kept solutions (``kept``, ``has_kept`` (W, n), their pool serial
    ``kept_serial`` (W, n), -1 if not from the pool), the pool (``pool``, ``pool_count`` (W,), ``pool_serial`` (W, P)),
    the last safety ellipses (``ellipses`` (W, n, 2, 2), ``has_ellipse`` (W, n)), the scale of each kept solution
    at the last step (``scales`` (W, n)) and the serial the next pool entry gets (``next_serial`` (W,))."""

    kept: Solutions
    has_kept: np.ndarray
    kept_serial: np.ndarray
    pool: Solutions
    pool_count: np.ndarray
    pool_serial: np.ndarray
    ellipses: np.ndarray
    has_ellipse: np.ndarray
    scales: np.ndarray
    next_serial: np.ndarray


@compiled()
def _copy_solution(src, k, dst, w, i):  # pragma: no cover - compiled
    """``dst[w, i] = src[k]`` for every array of two :class:`Solutions` (a pool slot or a stored solution)."""
    dst.inverse_factors[w, i] = src.inverse_factors[k]
    dst.usage[w, i] = src.usage[k]
    dst.gram[w, i] = src.gram[k]
    dst.gains[w, i] = src.gains[k]
    dst.rotations[w, i] = src.rotations[k]
    dst.gamma[w, i] = src.gamma[k]


@compiled()
def _keep_image(lib, k, m, kept, w, i):  # pragma: no cover - compiled
    """Keep image ``m`` of library solution ``k`` for pursuer ``i`` of world ``w``: ``L^-1 T^T``, ``S F T^T``, ``R``
    (signed permutations: each entry is one entry of the original, exactly)."""
    s = lib.solutions
    _product(s.inverse_factors[k], lib.mirrors[m], kept.inverse_factors[w, i])
    SF = np.empty(s.gains[k].shape)
    _product(lib.input_maps[m], s.gains[k], SF)
    _product(SF, lib.mirrors[m], kept.gains[w, i])
    kept.usage[w, i] = s.usage[k]
    # the image's output check at E is the original's at R^T E R, that is the original's Gram matrices turned by R
    # at E itself (the same eigenvalues: W R^T E R and R W R^T E are similar)
    R = lib.output_maps[m]
    G = np.empty((2, 2))
    for v in range(s.gram.shape[1]):
        _product(R, s.gram[k, v], G)
        _product(G, R.T, kept.gram[w, i, v])
    kept.rotations[w, i] = np.eye(2)
    kept.gamma[w, i] = s.gamma[k]


@compiled(inline="always")
def _product(a, b, out):  # pragma: no cover - compiled
    """``out = a @ b`` for small matrices, summed in index order."""
    for r in range(a.shape[0]):
        for c in range(b.shape[1]):
            total = 0.0
            for j in range(a.shape[1]):
                total += a[r, j] * b[j, c]
            out[r, c] = total


@compiled()
def pool_insert(st, w, i):  # pragma: no cover - compiled
    """Offer pursuer ``i``'s kept solution to world ``w``'s pool (the oldest leaves a full pool) under a new serial,
    which the kept solution takes too."""
    size = st.pool_serial.shape[1]
    if size == 0:
        return
    count = st.pool_count[w]
    pool = st.pool
    if count == size:
        for j in range(size - 1):
            _copy_solution(_world(pool, w), j + 1, pool, w, j)
            st.pool_serial[w, j] = st.pool_serial[w, j + 1]
        count -= 1
    _copy_solution(_world(st.kept, w), i, pool, w, count)
    st.pool_serial[w, count] = st.next_serial[w]
    st.kept_serial[w, i] = st.next_serial[w]
    st.next_serial[w] += 1
    st.pool_count[w] = count + 1


@compiled(inline="always")
def _apply(a, x, out):  # pragma: no cover - compiled
    """``out = a @ x`` for a small matrix and vector, summed in index order."""
    for r in range(a.shape[0]):
        total = 0.0
        for j in range(a.shape[1]):
            total += a[r, j] * x[j]
        out[r] = total


@compiled()
def _search(x, ellipse, st, lib, use_library, w, i, tol):  # pragma: no cover - compiled
    """Certify pursuer ``i`` of world ``w`` at deviation ``x`` and ``ellipse``: its kept solution, else the pool
    (without the kept one), else the library; the one found becomes the kept one.  Returns ``(source, alpha)`` with
    source 0 kept, 1 pool, 2 library, -1 none (a solve is needed); -2 when ``ellipse`` is not positive definite."""
    factor = np.empty((1, 2, 2))
    if st.has_kept[w, i]:
        if not ellipse_factors(ellipse, st.kept.rotations[w, i : i + 1], factor):
            return -2, np.inf
        k, alpha = smallest_certified(
            st.kept.inverse_factors[w, i : i + 1], st.kept.usage[w, i : i + 1], st.kept.gram[w, i : i + 1],
            x.reshape(1, -1), factor, True, tol, -1,
        )  # fmt: skip
        if k == 0:
            return 0, alpha
    identity = np.eye(2).reshape(1, 2, 2)
    if not ellipse_factors(ellipse, identity, factor):
        return -2, np.inf
    count = st.pool_count[w]
    skip = -1
    for j in range(count):
        if st.pool_serial[w, j] == st.kept_serial[w, i] and st.has_kept[w, i]:
            skip = j
    pool = st.pool
    k, alpha = smallest_certified(
        pool.inverse_factors[w, :count], pool.usage[w, :count], pool.gram[w, :count], x.reshape(1, -1), factor, True,
        tol, skip,
    )  # fmt: skip
    if k >= 0:
        _copy_solution(_world(pool, w), k, st.kept, w, i)
        st.has_kept[w, i], st.kept_serial[w, i] = True, st.pool_serial[w, k]
        return 1, alpha
    if not use_library:
        return -1, np.inf
    M = lib.output_maps.shape[0]
    states = np.empty((M, x.shape[0]))
    for m in range(M):
        _apply(lib.mirrors[m], x, states[m])  # T^T x: the step as image m's original sees it
    factors = np.empty((M, 2, 2))
    if not ellipse_factors(ellipse, lib.output_maps, factors):
        return -2, np.inf
    s = lib.solutions
    index, alpha = smallest_certified_many(s.inverse_factors, lib.lead_rows, s.usage, s.gram, states, factors, True, tol)
    if index < 0:
        return -1, np.inf
    K = s.usage.shape[0]
    _keep_image(lib, index % K, index // K, st.kept, w, i)
    st.has_kept[w, i] = True
    pool_insert(st, w, i)  # the team tries it before the library from now on
    return 2, alpha


@compiled(inline="always")
def _world(pool, w):  # pragma: no cover - compiled
    """World ``w``'s pool as a :class:`Solutions` of leading dimension ``P``."""
    return Solutions(pool.inverse_factors[w], pool.usage[w], pool.gram[w], pool.gains[w], pool.rotations[w], pool.gamma[w])


@compiled()
def track_worlds(
    states,
    targets,
    altitudes,
    cursor,
    given,
    given_plan,
    g,
    prm,
    certified,
    keep_ellipse,
    use_library,
    st,
    lib,
    tol,
    u,
    dummy,
    alphas,
    sources,
    events,
):  # pragma: no cover - compiled
    """One step of every world's pursuers from ``cursor[w]`` on (see the module docstring).

    :param states: (W, n, 6) pursuer states; ``targets`` (W, n, 2) their targets; ``altitudes`` (n,).
    :param given: (W,) whether the plan of pursuer ``cursor[w]`` is ``given_plan[w]`` = ``(e_x, e_y, has_Q, Q00,
        Q01, Q11)`` (computed by the caller after an event) instead of being computed here.
    :param certified: search stored solutions (the certified mode); otherwise every pursuer ends in a solve event.
    :returns: in ``u`` (W, n, 3) the inputs, ``dummy`` (W, n, 2) the dummy evaders, ``alphas`` / ``sources`` the
        scale and source of each certified solution (0 kept, 1 pool, 2 library), ``events`` (W, 3): kind, pursuer
        and planner status of what stopped each world (``EVENT_NONE``: the world is done).
    """
    W, n = states.shape[0], states.shape[1]
    out = np.empty(8)
    overrides = np.zeros((0, 6))
    x = np.empty(states.shape[2])
    for w in range(W):
        events[w, 0], events[w, 1], events[w, 2] = EVENT_NONE, n, 0
        for i in range(cursor[w], n):
            if given[w] and i == cursor[w]:
                ex, ey, has_q = given_plan[w, 0], given_plan[w, 1], given_plan[w, 2] > 0.0
                q0, q1, q2 = given_plan[w, 3], given_plan[w, 4], given_plan[w, 5]
            else:
                reuse_ok = keep_ellipse and st.has_ellipse[w, i]
                status = plan_kernel(
                    g, prm, states[w, i, 0], states[w, i, 1], targets[w, i, 0], targets[w, i, 1], st.ellipses[w, i],
                    reuse_ok, overrides, out,
                )  # fmt: skip
                if status != OK:
                    events[w, 0], events[w, 1], events[w, 2] = EVENT_PLAN, i, status
                    break
                ex, ey, has_q, q0, q1, q2 = out[0], out[1], True, out[2], out[3], out[4]
            dummy[w, i, 0], dummy[w, i, 1] = ex, ey
            st.has_ellipse[w, i] = has_q
            E = st.ellipses[w, i]
            E[0, 0], E[0, 1], E[1, 0], E[1, 1] = q0, q1, q1, q2
            x[:] = states[w, i]
            x[0] -= ex
            x[1] -= ey
            x[2] -= altitudes[i]
            if certified and has_q:
                source, alpha = _search(x, E, st, lib, use_library, w, i, tol)
                if source >= 0:
                    _apply(st.kept.gains[w, i], x, u[w, i])
                    alphas[w, i], sources[w, i] = alpha, source
                    st.scales[w, i] = alpha
                    continue
            events[w, 0], events[w, 1], events[w, 2] = EVENT_SOLVE, i, 0
            break
