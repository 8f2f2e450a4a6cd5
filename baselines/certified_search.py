"""The certified search, compiled: which stored RMPC solution certifies a step at the smallest scale.

A stored feasible solution ``k`` of Theorem 1 certifies the deviation ``x`` and the safety ellipse
``Q_eps = Le Le^T`` once rescaled to ``alpha_k = x^T Q_k^-1 x`` when ``alpha_k u_k <= 1 + tol`` (``u_k`` its input
usage on ``E(Q_k)``) and ``alpha_k g_k <= 1 + tol`` (``g_k`` Proposition 2's output gain at ``Q_eps``); see
``baselines.certificate.RobustModel.rescaled``, whose checks these are.  :func:`smallest_certified` finds, among
the candidates of a stored set (and of its images under the problem's symmetries, as mirrored states and ellipse
factors), the one that passes at the smallest ``alpha`` (the first of equal ones, in candidate order), in one
compiled loop:

* ``alpha_k = ||L_k^-1 y||^2`` is summed row by row, and a candidate is dropped as soon as the partial sum reaches
  the best scale found so far: the sum of non-negative terms only grows (also in floating point), so a dropped
  candidate could not have won.  Most candidates of a large library cost a row or two of the product;
* the output gain (a few multiplications per vertex of the box) is computed only for the candidates that would
  win on their scale and pass their input limits.

So a library search costs about what its product ``L^-1 y`` over all images costs, or less, without the array
bookkeeping of the numpy formulation (sorting, chunks, masks), and the answer is the same candidate: the numpy
code in ``baselines.solution_library`` stays for the cases this does not cover (outputs of dimension other than 2,
or boxes with too many vertices for the exact output check).

Arrays: ``inverse_factors`` (K, n_x, n_x), ``L_k^-1`` with ``L_k L_k^T = Q_k``; ``usage`` (K,); ``gram`` (K, V, 2, 2),
``RobustModel.output_data``; ``states`` (M, n_x), the deviation seen by each image (``T_m^T x``); ``factors``
(M, 2, 2), the lower Cholesky factor of the ellipse seen by each image (``R_m^T Q_eps R_m``).  Candidate ``m K + k``
is image ``m`` of stored solution ``k``.
"""

from __future__ import annotations

import math

import numpy as np

from pursuit_env.compiled import compiled

__all__ = ["ellipse_factors", "output_gain", "smallest_certified", "smallest_certified_many"]


@compiled(inline="always")
def output_gain(factor, gram):  # pragma: no cover - compiled
    """``max_v lambda_max(Le^T W_v Le)`` for ``Le = factor`` (lower, 2 x 2) and ``W = gram`` (V, 2, 2), the formula
    of ``RobustModel.output_gains`` for ``n_y = 2`` with its operations in the same order."""
    p, q, r = factor[0, 0], factor[1, 0], factor[1, 1]
    best = -np.inf
    for v in range(gram.shape[0]):
        a, b, c = gram[v, 0, 0], gram[v, 0, 1], gram[v, 1, 1]
        s00 = p * p * a + 2.0 * p * q * b + q * q * c
        s01 = (p * b + q * c) * r
        s11 = r * r * c
        gain = 0.5 * (s00 + s11) + math.hypot(0.5 * (s00 - s11), s01)
        if gain > best:
            best = gain
    return best


@compiled()
def ellipse_factors(ellipse, rotations, out):  # pragma: no cover - compiled
    """``out[m]`` = the lower Cholesky factor of ``R_m^T E R_m`` (``R = rotations``, (M, 2, 2) signed permutations;
    ``E = ellipse``, symmetric positive definite, symmetrised first); False if one is not positive definite."""
    e00, e01, e11 = ellipse[0, 0], 0.5 * (ellipse[0, 1] + ellipse[1, 0]), ellipse[1, 1]
    for m in range(rotations.shape[0]):
        R = rotations[m]
        # (R^T E R)_ij = sum_kl R_ki E_kl R_lj: with one non-zero per column of R, a permutation with signs of E
        a = R[0, 0] * R[0, 0] * e00 + 2.0 * R[0, 0] * R[1, 0] * e01 + R[1, 0] * R[1, 0] * e11
        b = R[0, 0] * R[0, 1] * e00 + (R[0, 0] * R[1, 1] + R[1, 0] * R[0, 1]) * e01 + R[1, 0] * R[1, 1] * e11
        c = R[0, 1] * R[0, 1] * e00 + 2.0 * R[0, 1] * R[1, 1] * e01 + R[1, 1] * R[1, 1] * e11
        if not a > 0.0:
            return False
        p = math.sqrt(a)
        q = b / p
        d = c - q * q
        if not d > 0.0:
            return False
        out[m, 0, 0], out[m, 0, 1], out[m, 1, 0], out[m, 1, 1] = p, 0.0, q, math.sqrt(d)
    return True


@compiled()
def smallest_certified(inverse_factors, usage, gram, states, factors, check_output, tol, skip):  # pragma: no cover
    """``(index, alpha)`` of the candidate (``m K + k``) that certifies at the smallest scale, ``(-1, inf)`` if none.

    :param check_output: test Proposition 2's output condition (False: no safety ellipse given, ``factors`` unused).
    :param tol: relative slack of both inequalities.
    :param skip: a candidate index not to consider (-1: none).
    """
    heads = np.full(inverse_factors.shape[0], -np.inf)
    return _pass(inverse_factors, usage, gram, states, factors, check_output, tol, skip, heads, np.inf)


LEAD_ROWS = 2  # rows of every candidate's scale that smallest_certified_many sums at once, before the visits


@compiled()
def smallest_certified_many(inverse_factors, lead_rows, usage, gram, states, factors, check_output, tol):  # pragma: no cover
    """:func:`smallest_certified` for a large set (no ``skip``), given also the first ``LEAD_ROWS`` rows of the
    ``L^-1`` as columns, ``lead_rows`` (LEAD_ROWS, n_x, K) (``inverse_factors[:, i, :].T``): for each image the first
    terms of every candidate's scale are summed at once (vectorised loops over the candidates), and the candidates
    they already rule out are never visited one by one.  The same arithmetic per candidate, so the same answer."""
    K = inverse_factors.shape[0]
    best, best_index = np.inf, -1
    head, row = np.empty(K), np.empty(K)
    for m in range(states.shape[0]):
        for k in range(K):
            head[k] = 0.0
        for i in range(lead_rows.shape[0]):
            for k in range(K):
                row[k] = 0.0
            for j in range(lead_rows.shape[1]):
                c, column = states[m, j], lead_rows[i, j]
                for k in range(K):  # over the candidates: the loop the compiler vectorises
                    row[k] += column[k] * c
            for k in range(K):
                head[k] += row[k] * row[k]
        k, alpha = _pass(
            inverse_factors, usage, gram, states[m : m + 1], factors[m : m + 1], check_output, tol, -1, head, best
        )
        if k >= 0 and alpha < best:
            best, best_index = alpha, m * K + k
    return best_index, best


@compiled()
def _pass(inverse_factors, usage, gram, states, factors, check_output, tol, skip, heads, best):  # pragma: no cover
    """Every candidate in order: the first with the smallest certifying scale below ``best``.  ``heads[k]``: a lower
    bound of candidate ``k``'s scale (the square of its first row's term; ``-inf``: none) that rules it out without a
    visit when it reaches the best so far."""
    K, n = inverse_factors.shape[0], inverse_factors.shape[1]
    limit = 1.0 + tol
    best_index = -1
    for m in range(states.shape[0]):
        y = states[m]
        for k in range(K):
            if heads[k] >= best or m * K + k == skip:
                continue
            alpha = _partial_scale(inverse_factors[k], y, n, best)
            if alpha >= best or alpha * usage[k] > limit:
                continue
            if check_output and alpha * output_gain(factors[m], gram[k]) > limit:
                continue
            best, best_index = alpha, m * K + k
    return best_index, best


@compiled(inline="always")
def _partial_scale(inverse_factor, y, n, bound):  # pragma: no cover - compiled
    """``max(||inverse_factor y||^2, 1e-12)``, or any number ``>= bound`` as soon as the partial sum reaches it."""
    alpha = 0.0
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += inverse_factor[i, j] * y[j]
        alpha += s * s
        if alpha >= bound:
            return alpha
    return max(alpha, 1e-12)
