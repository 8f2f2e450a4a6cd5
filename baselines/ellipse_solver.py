"""A dedicated solver of the safety-ellipse SDP (2), compiled with numba: :func:`solve_ellipse`.

``min trace Q  s.t.  d_k^T Q d_k >= 1 + eps,  d_p^T Q d_p <= 1 - eps,  I / r_max^2 <= Q <= I / r_min^2`` for
``Q = [[a, b], [b, c]]``, the samples ``d_k = v_k - e`` and the pursuer ``d_p = p - e`` relative to the centre.  Why
a solver of its own: with three unknowns a general conic solver spends far more time on set-up (and Python on calling
it) than on arithmetic; compiled, a solve takes tens of microseconds, and compiled callers can call it directly.

Form solved: in ``x = (t, u_1, u_2) = (a + c, a - c, 2 b)``, ``d^T Q d = |d|^2 (t + u_1 cos 2 theta + u_2 sin 2
theta) / 2`` (``theta`` the angle of ``d``), so each sample or the pursuer is a linear row ``(1, cos 2 theta, sin 2
theta)`` with right-hand side ``2 (1 +- eps) / |d|^2``, and the eigenvalue bounds are the 3-D second-order cones
``||u|| <= t - 2 / r_max^2`` and ``||u|| <= 2 / r_min^2 - t``; the objective is ``t``.  That is the cone program
``min c^T x  s.t.  G x + s = h,  s in R_+^m x Q^3 x Q^3``.

Method: a primal-dual interior-point method from an infeasible start (CVXOPT's ``coneqp`` without quadratic term or
equalities): Nesterov-Todd scaling, Mehrotra's predictor-corrector, the 3 x 3 normal matrix ``G^T W^-2 G`` formed in
O(m) and factored by Cholesky, steps to the cones' boundary computed in the scaled variables, where the iterate is well
centred.  Feasible problems take 7-25 iterations.  It stops when every primal residual is at most ``FEASIBILITY_TOL
max(1, max |h|)``, every dual residual at most ``FEASIBILITY_TOL max(1, sum |z|)`` (the size of the terms of ``G^T
z``, as ``|G_ij| <= 1``) and the gap ``s . z`` at most ``GAP_TOL max(1, t)``.  The iteration does not detect
infeasibility: an infeasible problem runs into ``MAX_ITERATIONS``.  Infeasibility is proved two ways:

* the exact distance tests (a sample nearer than ``r_min sqrt(1 + eps)``, the pursuer farther than ``r_max
  sqrt(1 - eps)``), before iterating;
* after an unsolved run, :func:`certified_infeasible`'s dual certificate that one sample and the pursuer alone rule
  (2) out (a sample between the centre and the pursuer, or beside the line to it, where no ellipse within the
  radius bounds can bend between them).  On the reference's own infeasible problems one such pair exists almost
  always; without it they went to Clarabel only to be called infeasible.

What neither proves is reported unsolved.  Callers verify an answer and fall back to a general solver, which
certifies the rest (``ellipsoid_sdp.SafetyEllipsoidSDP.solve``).  No fast-math, so the answer does not depend on
the caller.
"""

from __future__ import annotations

import math

import numpy as np

from pursuit_env.compiled import compiled

__all__ = [
    "CHECK_TOL", "FEASIBILITY_TOL", "GAP_TOL", "INFEASIBLE", "MAX_ITERATIONS", "NOT_SOLVED", "SOLVED", "certified_infeasible",
    "solve_ellipse",
]  # fmt: skip

SOLVED = 0
"""Status of an optimum to the tolerances."""
INFEASIBLE = 1
"""Status of a problem proved infeasible (the distance tests, or the certificate of :func:`certified_infeasible`)."""
NOT_SOLVED = 2
"""Status of no answer: the iteration cap was reached or the arithmetic broke down."""

MAX_ITERATIONS = 40
FEASIBILITY_TOL = 1e-10
GAP_TOL = 1e-10
STEP_FRACTION = 0.99
"""Fraction of the step to the cones' boundary that is taken."""


#: ``pursuit_env.compiled.compiled`` with NumPy's floating-point error model: a division by zero gives inf or NaN,
#: which the solver detects, rather than raising
_compiled = compiled(error_model="numpy")


@_compiled
def solve_ellipse(d, dp, r_min, r_max, eps):  # pragma: no cover - compiled
    """``(status, q)`` with ``q = (Q00, Q01, Q11)`` the minimum-trace solution of (2), shape (3,).

    :param d: the boundary samples relative to the centre, ``v_k - e``, shape (n, 2), n >= 0 (samples beyond
        ``r_max sqrt(1 + eps)`` may be left in: their constraints are implied and only cost time).
    :param dp: the pursuer relative to the centre, ``p - e``, shape (2,).  Both float64 and C-contiguous: numba
        compiles (and caches) one specialization per dtype and layout.
    :param r_min: smallest semi-axis, ``0 < r_min < r_max``.
    :param r_max: largest semi-axis.
    :param eps: margin, ``0 < eps < 1``.
    :returns: ``SOLVED`` and the optimum, or ``INFEASIBLE`` / ``NOT_SOLVED`` and ``q`` all NaN.
    """
    q = np.empty(3)
    q[:] = np.nan
    G, h = _cone_program(d, dp, r_min, r_max, eps)
    if G.shape[0] == 0:
        return INFEASIBLE, q
    m = G.shape[0] - 6
    x, s, z = _start(G, h, m)
    rx, rz = np.empty(3), np.empty(m + 6)
    for _ in range(MAX_ITERATIONS):
        if _converged(G, h, x, s, z, rx, rz):
            q[0], q[1], q[2] = 0.5 * (x[0] + x[1]), 0.5 * x[2], 0.5 * (x[0] - x[1])
            return SOLVED, q
        if not _iterate(G, x, s, z, rx, rz, m):
            break
    if _pair_certificate(G, h, d.shape[0], r_min, r_max):
        return INFEASIBLE, q
    return NOT_SOLVED, q


@_compiled
def certified_infeasible(d, dp, r_min, r_max, eps):  # pragma: no cover - compiled
    """Whether (2) for ``d``, ``dp`` (as for :func:`solve_ellipse`) is proved infeasible by the distance tests or by
    one sample and the pursuer alone.

    In ``x = (t, u)`` the radius bounds make the spindle ``S = {||u|| <= t - 2 lo, ||u|| <= 2 hi - t}`` (``lo = 1 /
    r_max^2``, ``hi = 1 / r_min^2``), the convex hull of its apexes ``(2 lo, 0)``, ``(2 hi, 0)`` and the circle of
    radius ``hi - lo`` at ``t = lo + hi``; the pursuer's row is ``t + u . a <= 2 A`` and a sample's ``t + u . b >= 2 B``
    (unit ``a``, ``b``).  For every ``lambda >= 0`` weak duality bounds what the sample's row can reach:
    ``max {t + u . b : x in S, t + u . a <= 2 A} <= g(lambda) = 2 A lambda + h_S(1 - lambda, b - lambda a)``, with
    the support function ``h_S(c0, c) = max(2 lo c0, 2 hi c0, (lo + hi) c0 + (hi - lo) |c|)``.  So any ``lambda`` with
    ``g(lambda) < 2 B`` proves the pair, and so (2), infeasible, however it was found: here by golden-section search
    of the convex ``g``, a proof being accepted only below ``2 B`` by a relative ``1e-9`` (far above rounding).  The
    proof is for (2) with every bound relaxed by ``CHECK_TOL``, the tolerance to which callers accept an answer: what
    it rules out, no solver's answer could have passed their check either."""
    G, h = _cone_program(d, dp, r_min, r_max, eps)
    return G.shape[0] == 0 or _pair_certificate(G, h, d.shape[0], r_min, r_max)


CHECK_TOL = 1e-6
"""The relative tolerance to which an answer of (2) is accepted, on each bound (``ellipsoid_sdp.satisfies_constraints``
and the compiled planner's check use this one)."""
GOLDEN_STEPS = 60
"""Golden-section steps of the certificate's search (the bracket shrinks to 0.618^60 ~ 3e-13 of itself)."""


@_compiled
def _pair_certificate(G, h, n, r_min, r_max):  # pragma: no cover - compiled
    """:func:`certified_infeasible`'s pair test on the rows of :func:`_cone_program` (``n`` samples; False when the
    pursuer's row was left out, as ``Q <= I / r_min^2`` implies it)."""
    if G.shape[0] - 6 == n:
        return False
    lo, hi = (1.0 - CHECK_TOL) / (r_max * r_max), (1.0 + CHECK_TOL) / (r_min * r_min)
    a0, a1, two_a = G[n, 1], G[n, 2], h[n] * (1.0 + CHECK_TOL)
    # g(lambda) >= 2 lo + 2 (A - lo) lambda and g(0) = 2 hi: no lambda beyond this bound does better than 0
    span = (hi - lo) / (0.5 * two_a - lo) if 0.5 * two_a - lo > 1e-12 * hi else 1e6
    ratio = 0.5 * (math.sqrt(5.0) - 1.0)
    for k in range(n):
        b0, b1, two_b = -G[k, 1], -G[k, 2], -h[k] * (1.0 - CHECK_TOL)
        cos_ab = a0 * b0 + a1 * b1
        left, right = 0.0, min(span, 1e6)
        best = 2.0 * hi  # g(0)
        x1, x2 = right - ratio * right, ratio * right
        g1 = _pair_bound(x1, two_a, cos_ab, lo, hi)
        g2 = _pair_bound(x2, two_a, cos_ab, lo, hi)
        for _ in range(GOLDEN_STEPS):
            if g1 <= g2:
                right, x2, g2 = x2, x1, g1
                x1 = right - ratio * (right - left)
                g1 = _pair_bound(x1, two_a, cos_ab, lo, hi)
            else:
                left, x1, g1 = x1, x2, g2
                x2 = left + ratio * (right - left)
                g2 = _pair_bound(x2, two_a, cos_ab, lo, hi)
            best = min(best, g1, g2)
        if best < two_b - 1e-9 * max(1.0, abs(two_b)):
            return True
    return False


@_compiled
def _pair_bound(lam, two_a, cos_ab, lo, hi):  # pragma: no cover - compiled
    """``g(lambda)`` of :func:`certified_infeasible` (``|b - lambda a|^2 = 1 - 2 lambda cos + lambda^2``)."""
    c0 = 1.0 - lam
    norm = math.sqrt(max(0.0, 1.0 - 2.0 * lam * cos_ab + lam * lam))
    return two_a * lam + max(2.0 * lo * c0, 2.0 * hi * c0, (lo + hi) * c0 + (hi - lo) * norm)


@_compiled
def _cone_program(d, dp, r_min, r_max, eps):  # pragma: no cover - compiled
    """``(G, h)``: m linear rows (the samples, then the pursuer unless ``Q <= I / r_min^2`` implies its row), then the
    two cones ``(t - 2 / r_max^2, u)`` and ``(2 / r_min^2 - t, -u)``.  Row ``k`` is ``sign (t + u . (cos 2 theta,
    sin 2 theta)) <= sign 2 bound / |d|^2``.  No rows when a sample is nearer than ``r_min sqrt(1 + eps)`` (``Q <= I /
    r_min^2`` keeps it inside) or the pursuer farther than ``r_max sqrt(1 - eps)`` (``Q >= I / r_max^2`` keeps it
    outside): (2) is then infeasible."""
    n = d.shape[0]
    pursuer2 = dp[0] * dp[0] + dp[1] * dp[1]
    m = n + 1 if pursuer2 > r_min * r_min * (1.0 - eps) else n
    G, h = np.zeros((m + 6, 3)), np.zeros(m + 6)
    for k in range(m):
        dx, dy = (d[k, 0], d[k, 1]) if k < n else (dp[0], dp[1])
        sign, bound = (-1.0, 1.0 + eps) if k < n else (1.0, 1.0 - eps)
        r2 = dx * dx + dy * dy
        if k < n and r2 < r_min * r_min * (1.0 + eps):
            return np.zeros((0, 3)), h
        G[k, 0], G[k, 1], G[k, 2] = sign, sign * (dx * dx - dy * dy) / r2, sign * 2.0 * dx * dy / r2
        h[k] = sign * 2.0 * bound / r2
    if pursuer2 > r_max * r_max * (1.0 - eps):
        return np.zeros((0, 3)), h
    for i in range(3):
        G[m + i, i], G[m + 3 + i, i] = -1.0, 1.0
    h[m], h[m + 3] = -2.0 / (r_max * r_max), 2.0 / (r_min * r_min)
    return G, h


@_compiled
def _start(G, h, m):  # pragma: no cover - compiled
    """CVXOPT's starting point: ``x`` the least-squares solution of ``G x = h`` with ``s = h - G x``, ``z`` the
    least-norm solution of ``G^T z = -c``; each of ``s`` and ``z`` shifted by ``(1 + a) e`` into the cones when its
    smallest cone eigenvalue ``-a`` is not clearly positive."""
    H, y = _gram(G), np.zeros(3)  # H positive definite: the cone rows hold I
    y[0] = -1.0
    x = _solve3(H, _tmul(G, h))
    s, z = _mul(G, x), _mul(G, _solve3(H, y))
    for i in range(m + 6):
        s[i] = h[i] - s[i]
    for v in (s, z):
        a = max(math.hypot(v[m + 1], v[m + 2]) - v[m], math.hypot(v[m + 4], v[m + 5]) - v[m + 3])
        norm = 0.0
        for k in range(m + 6):
            norm += v[k] * v[k]
            a = max(a, -v[k]) if k < m else a
        if a >= -1e-8 * max(1.0, math.sqrt(norm)):
            for k in range(m + 4):
                v[k] += 1.0 + a if k <= m or k == m + 3 else 0.0
    return x, s, z


@_compiled
def _converged(G, h, x, s, z, rx, rz):  # pragma: no cover - compiled
    """Fill in ``rx = G^T z + c`` and ``rz = G x + s - h``; whether the stopping rule of the module docstring holds
    (False on NaN)."""
    gz, gx = _tmul(G, z), _mul(G, x)
    dual = primal = scale = size = gap = 0.0
    for j in range(3):
        rx[j] = gz[j] + (1.0 if j == 0 else 0.0)
        dual = max(dual, abs(rx[j]))
    for i in range(s.shape[0]):
        rz[i] = gx[i] + s[i] - h[i]
        primal, scale, size, gap = max(primal, abs(rz[i])), max(scale, abs(h[i])), size + abs(z[i]), gap + s[i] * z[i]
    ok = primal <= FEASIBILITY_TOL * max(1.0, scale) and dual <= FEASIBILITY_TOL * max(1.0, size)
    return ok and gap <= GAP_TOL * max(abs(x[0]), 1.0) and math.isfinite(primal + dual + gap + x[0] + x[1] + x[2])


@_compiled
def _iterate(G, x, s, z, rx, rz, m):  # pragma: no cover - compiled
    """One predictor-corrector step, in place; False when it cannot be taken (no finite step: the normal matrix not
    positive definite, or the iterate at the cones' boundary)."""
    w, winv, W, Winv, lam, B = _scaling(G, s, z, m)
    H = _gram(B)  # the normal matrix G^T W^-2 G
    y = _scale(winv, Winv, rz, m)  # W^-1 rz
    zero = np.zeros_like(lam)
    dx, dst, dzt = _direction(B, H, lam, rx, y, _target(lam, zero, zero, 0.0, m), m)
    alpha = min(1.0, _max_step(lam, dst, m), _max_step(lam, dzt, m))
    gap = after = 0.0
    for i in range(lam.shape[0]):
        gap, after = gap + lam[i] * lam[i], after + (lam[i] + alpha * dst[i]) * (lam[i] + alpha * dzt[i])
    mu = (after / gap) ** 3 * gap / (m + 2)  # Mehrotra's centring sigma = (gap after the predictor / gap)^3
    dx, dst, dzt = _direction(B, H, lam, rx, y, _target(lam, dst, dzt, mu, m), m)
    alpha = min(1.0, STEP_FRACTION * min(_max_step(lam, dst, m), _max_step(lam, dzt, m)))
    if not (alpha > 0.0 and math.isfinite(dx[0] + dx[1] + dx[2])):
        return False
    ds, dz = _scale(w, W, dst, m), _scale(winv, Winv, dzt, m)
    for i in range(s.shape[0]):
        s[i], z[i] = s[i] + alpha * ds[i], z[i] + alpha * dz[i]
    for j in range(3):
        x[j] += alpha * dx[j]
    return True


@_compiled
def _target(lam, dst, dzt, mu, m):  # pragma: no cover - compiled
    """Right-hand side of the linearized complementarity, ``-lam o lam - dst o dzt + mu e``, with the cones' Jordan
    product ``u o v``: entrywise on the linear part, ``(u^T v, u_0 v_1 + v_0 u_1)`` per cone."""
    out = np.empty_like(lam)
    for k in range(m):
        out[k] = mu - lam[k] * lam[k] - dst[k] * dzt[k]
    for j in (m, m + 3):
        out[j] = mu
        for i in range(3):
            out[j] -= lam[j + i] * lam[j + i] + dst[j + i] * dzt[j + i]
        for i in (1, 2):
            out[j + i] = -2.0 * lam[j] * lam[j + i] - dst[j] * dzt[j + i] - dzt[j] * dst[j + i]
    return out


@_compiled
def _direction(B, H, lam, rx, y, ds, m):  # pragma: no cover - compiled
    """``(dx, W^-1 ds, W dz)`` solving ``G^T dz = -rx``, ``G dx + ds = -rz``, ``lam o (W^-1 ds + W dz) = ds``.

    With ``y = W^-1 rz``, ``r = lam \\ ds`` (the ``r`` with ``lam o r = ds``), ``B = W^-1 G`` and ``H = B^T B``:
    ``dx = H^-1 (-rx - B^T (y + r))``, ``W dz = B dx + y + r``, ``W^-1 ds = r - W dz``."""
    r = np.empty_like(ds)
    for k in range(m):
        r[k] = ds[k] / lam[k]
    for j in (m, m + 3):
        l0, l1, l2 = lam[j], lam[j + 1], lam[j + 2]
        r[j] = (l0 * ds[j] - l1 * ds[j + 1] - l2 * ds[j + 2]) / _det(l0, l1, l2)
        r[j + 1], r[j + 2] = (ds[j + 1] - r[j] * l1) / l0, (ds[j + 2] - r[j] * l2) / l0
    for i in range(r.shape[0]):
        r[i] += y[i]
    g = _tmul(B, r)
    dx = _solve3(H, np.array([-rx[0] - g[0], -rx[1] - g[1], -rx[2] - g[2]]))
    dzt = _mul(B, dx)
    dst = np.empty_like(dzt)
    for i in range(r.shape[0]):
        dzt[i] += r[i]
        dst[i] = r[i] - y[i] - dzt[i]
    return dx, dst, dzt


@_compiled
def _scaling(G, s, z, m):  # pragma: no cover - compiled
    """Nesterov-Todd scaling ``(w, 1 / w, W, W^-1, lam, W^-1 G)`` with ``W z = W^-1 s = lam``: the diagonal ``w =
    sqrt(s / z)`` of the linear part, and per cone ``W = eta [[v_0, v_1^T], [v_1, I + v_1 v_1^T / (1 + v_0)]]``
    (shape (2, 3, 3)), ``v`` the scaling point with ``det v = 1``.  ``G``'s cone blocks are ``-I`` and ``I``."""
    w, winv, B = np.empty(m), np.empty(m), np.empty_like(G)
    W, Winv = np.empty((2, 3, 3)), np.empty((2, 3, 3))
    for k in range(m):
        w[k] = math.sqrt(s[k] / z[k])
        winv[k] = 1.0 / w[k]
        B[k, 0], B[k, 1], B[k, 2] = G[k, 0] * winv[k], G[k, 1] * winv[k], G[k, 2] * winv[k]
    for i in range(2):
        j = m + 3 * i
        _cone_scaling(s[j], s[j + 1], s[j + 2], z[j], z[j + 1], z[j + 2], W[i], Winv[i])
        for a in range(9):
            B[j + a // 3, a % 3] = (2 * i - 1) * Winv[i, a // 3, a % 3]
    return w, winv, W, Winv, _scale(w, W, z, m), B


@_compiled
def _cone_scaling(s0, s1, s2, z0, z1, z2, W, Winv):  # pragma: no cover - compiled
    """The Nesterov-Todd scaling of one 3-D cone into ``W`` and ``Winv`` (3 x 3)."""
    s_det, z_det = _det(s0, s1, s2), _det(z0, z1, z2)
    sr, zr = math.sqrt(s_det), math.sqrt(z_det)
    g2 = 2.0 * math.sqrt(0.5 * (1.0 + (s0 * z0 + s1 * z1 + s2 * z2) / (sr * zr)))  # twice gamma
    v0, v1, v2 = (s0 / sr + z0 / zr) / g2, (s1 / sr - z1 / zr) / g2, (s2 / sr - z2 / zr) / g2
    eta = (s_det / z_det) ** 0.25
    W[0, 0], W[0, 1], W[0, 2] = v0, v1, v2
    W[1, 1], W[1, 2], W[2, 2] = 1.0 + v1 * v1 / (1.0 + v0), v1 * v2 / (1.0 + v0), 1.0 + v2 * v2 / (1.0 + v0)
    W[1, 0], W[2, 0], W[2, 1] = v1, v2, W[1, 2]
    for a in range(3):
        for b in range(3):
            Winv[a, b] = (-W[a, b] if (a == 0) != (b == 0) else W[a, b]) / eta
            W[a, b] *= eta


@_compiled
def _det(v0, v1, v2):  # pragma: no cover - compiled
    """``v_0^2 - v_1^2 - v_2^2``, as ``(v_0 - n) (v_0 + n)`` with ``n = hypot(v_1, v_2)``."""
    norm = math.hypot(v1, v2)
    return (v0 - norm) * (v0 + norm)


@_compiled
def _scale(w, W, v, m):  # pragma: no cover - compiled
    """``W v`` for the block scaling of diagonal ``w`` (the linear part) and cone blocks ``W`` (2, 3, 3)."""
    out = np.zeros_like(v)
    for k in range(m):
        out[k] = w[k] * v[k]
    for i in range(2):
        for a in range(3):
            for b in range(3):
                out[m + 3 * i + a] += W[i, a, b] * v[m + 3 * i + b]
    return out


@_compiled
def _max_step(lam, v, m):  # pragma: no cover - compiled
    """The largest ``alpha`` with ``lam + alpha v`` in the cones (``inf`` if none bounds it).  Per cone it is the
    smallest positive root of ``det(lam + alpha v) = a alpha^2 + 2 b alpha + c`` (``lam`` inside, so ``c > 0``), in
    the forms free of cancellation."""
    alpha = np.inf
    for k in range(m):
        if v[k] < 0.0:
            alpha = min(alpha, -lam[k] / v[k])
    for j in (m, m + 3):
        a = v[j] * v[j] - v[j + 1] * v[j + 1] - v[j + 2] * v[j + 2]
        b = lam[j] * v[j] - lam[j + 1] * v[j + 1] - lam[j + 2] * v[j + 2]
        c = _det(lam[j], lam[j + 1], lam[j + 2])
        disc = b * b - a * c
        if b < 0.0 and disc >= 0.0:
            alpha = min(alpha, c / (-b + math.sqrt(disc)))
        elif b >= 0.0 and a < 0.0:
            alpha = min(alpha, (b + math.sqrt(disc)) / -a)
    return alpha


@_compiled
def _solve3(H, b):  # pragma: no cover - compiled
    """``H^-1 b`` for a symmetric positive-definite 3 x 3 ``H``, by Cholesky; NaN where ``H`` is not (numerically)
    positive definite."""
    L, y = np.zeros((3, 3)), b.copy()
    for j in range(3):
        for i in range(j, 3):
            entry = H[i, j]
            for k in range(j):
                entry -= L[i, k] * L[j, k]
            L[i, j] = (math.sqrt(entry) if entry > 0.0 else np.nan) if i == j else entry / L[j, j]
    for i in range(3):
        for k in range(i):
            y[i] -= L[i, k] * y[k]
        y[i] /= L[i, i]
    for i in range(2, -1, -1):
        for k in range(i + 1, 3):
            y[i] -= L[k, i] * y[k]
        y[i] /= L[i, i]
    return y


@_compiled
def _mul(M, v):  # pragma: no cover - compiled
    """``M v`` for ``M`` of shape (r, 3)."""
    out = np.zeros(M.shape[0])
    for i in range(M.shape[0]):
        for j in range(3):
            out[i] += M[i, j] * v[j]
    return out


@_compiled
def _tmul(M, v):  # pragma: no cover - compiled
    """``M^T v`` for ``M`` of shape (r, 3)."""
    out = np.zeros(3)
    for i in range(M.shape[0]):
        for j in range(3):
            out[j] += M[i, j] * v[i]
    return out


@_compiled
def _gram(M):  # pragma: no cover - compiled
    """``M^T M`` for ``M`` of shape (r, 3)."""
    out = np.zeros((3, 3))
    for i in range(M.shape[0]):
        for a in range(3):
            for b in range(3):
                out[a, b] += M[i, a] * M[i, b]
    return out
