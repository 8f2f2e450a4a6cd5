"""The semidefinite program the robust MPC solves: Theorem 1 (13), Proposition 2 and the input-limit LMI, as one
cvxpy problem built once with Parameters (the state, ``Q_eps^-1`` and the squared limits), so a step only re-solves.

The variables are ``gamma``, ``Q`` and ``G``; ``F = G Q^-1`` (14).  The constraints:

* containment ``[[1, x^T], [x, Q]] >= 0``, i.e. ``x^T Q^-1 x <= 1``, so ``V(x) = x^T P x <= gamma`` with ``P = gamma
  Q^-1``: with Theorem 1's decrease (12) of ``V`` this bounds the worst-case cost (10)-(11) by ``gamma``;
* Theorem 1's ``L(D) >= 0`` and Proposition 2's ``M(D) >= 0`` for every model ``D = [A | B]`` of the box (8);
* our addition, not in the paper (with input limits): the LMI input constraint of Kothare, Balakrishnan and Morari
  (1996), ``[[X, G], [G^T, Q]] >= 0`` and ``X_jj <= u_max_j^2``, which guarantees ``|u_j(k + i)| <= u_max_j`` for all
  ``i >= 0`` because ``max_{x in E} |F_j x|^2 = (G Q^-1 G^T)_jj <= X_jj``.

By the decomposition (9), ``D = D-bar + sum_l zeta_l U_l`` with ``|zeta_l| <= 1``, so each robust LMI is ``M(zeta) =
M0 + sum_l zeta_l M_l >= 0`` for all ``zeta`` in the unit box (``M_l`` the uncertain part of Theorem 1's ``L`` or
Proposition 2's ``M``).  :func:`robust_constraints` imposes it in one of three ways (``formulation=``):

``"fast"`` (default)
    Every ``M_l = u_l w_l^T + w_l u_l^T`` is a rank-one dilation: ``u_l`` is the constant selector of row
    ``i_l`` of the uncertain block and ``w_l = delta_l * (row j_l of [Q; G])`` sits in its column block.  With
    ``u w^T + w u^T <= lambda u u^T + w w^T / lambda`` (``lambda > 0``), which is lossless for one scalar uncertainty
    (Petersen's lemma), the paper's condition ``exists Z_l >= +-M_l, sum Z_l <= M0`` is equivalent to
    ``M0 - sum lambda_l u_l u_l^T - sum w_l w_l^T / lambda_l >= 0`` and, by a Schur complement, to the single LMI
    ``[[M0 - sum_l lambda_l u_l u_l^T, W], [W^T, diag(lambda)]] >= 0`` with ``W = [w_1 ... w_n]``: one scalar per
    uncertain entry instead of one full symmetric matrix, and one cone of size ``21 + n_delta`` instead of
    ``2 n_delta + 2`` cones of size 21.  Terms that vanish (``C e_i = 0`` in Proposition 2) are dropped.
``"paper"``
    The literal problem (13) and Proposition 2: ``Z_l = Z_l^T``, ``Z_l >= L_l``, ``Z_l >= -L_l``,
    ``sum Z_l <= L0``, ``L0 >= 0`` (and the same with its own ``Z~_l`` for ``M``).  Same optimum as ``"fast"``,
    kept to prove the equivalence.
``"vertex"``
    ``M(zeta) >= 0`` at each of the ``2^n_delta`` vertices of the box (exact for the box because ``M`` is affine
    in ``zeta``, so its gamma is never larger than the other two; the size grows exponentially).  For Proposition 2
    only the entries with ``C e_i != 0`` are enumerated.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np

from .certificate import RobustModel

FORMULATIONS = ("fast", "paper", "vertex")
#: Largest number of uncertain entries the vertex formulation accepts (2**12 = 4096 LMIs).
MAX_VERTEX_N_DELTA = 12


@dataclass
class CompiledProblem:
    """The cvxpy problem with the handles a solve sets (``x``, ``qeps_inv``, ``umax_sq``) and reads (``Q``, ``G``,
    ``gamma``); ``qeps_inv`` is ``None`` without Proposition 2, ``umax_sq`` without input limits."""

    problem: cp.Problem
    Q: cp.Variable
    G: cp.Variable
    gamma: cp.Variable
    x: cp.Parameter
    qeps_inv: cp.Parameter | None
    umax_sq: cp.Parameter | None


@dataclass(frozen=True)
class RobustLMI:
    """``M(D) = base + place(Cm D Z) >= 0`` for all ``D = [A | B]`` in the box, ``Z = [Q; G]``.

    ``place(Y)`` puts ``Y`` (shape ``(Cm.shape[0], n_x)``) at ``rows`` x ``cols`` and its transpose at
    ``cols`` x ``rows``, so ``M`` is symmetric whenever ``base`` is.
    """

    size: int
    base: cp.Expression
    rows: slice
    cols: slice
    Cm: np.ndarray
    name: str = field(default="")


def containment_lmi(x: cp.Parameter, Q: cp.Variable) -> cp.Constraint:
    """``[[1, x^T], [x, Q]] >= 0``: ``x^T Q^-1 x <= 1``, so ``x^T P x <= gamma`` (the cost bound of Theorem 1)."""
    n_x = x.shape[0]
    xc = cp.reshape(x, (n_x, 1), order="F")
    return cp.bmat([[np.ones((1, 1)), xc.T], [xc, Q]]) >> 0


def theorem1_lmi(Q: cp.Variable, G: cp.Variable, gamma: cp.Variable, Qh: np.ndarray, Rh: np.ndarray) -> RobustLMI:
    """Theorem 1's ``L(D)`` of (13): ``L0 = [[Q, *, *, *], [A Q + B G, Q, *, *], [Q_inf^1/2 Q, 0, gamma I, *],
    [R_inf^1/2 G, 0, 0, gamma I]]`` with its model-dependent block at rows ``n_x:2 n_x``, columns ``0:n_x``
    (``Qh``, ``Rh``: factors of the weights, ``Rh`` with one row per non-zero eigenvalue of ``R_inf``)."""
    n_x = Q.shape[0]
    r_q, r_r = Qh.shape[0], Rh.shape[0]
    zq = np.zeros((n_x, n_x))
    blocks = [
        [Q, zq, (Qh @ Q).T],
        [zq, Q, np.zeros((n_x, r_q))],
        [Qh @ Q, np.zeros((r_q, n_x)), gamma * np.eye(r_q)],
    ]
    if r_r:
        blocks[0].append((Rh @ G).T)
        blocks[1].append(np.zeros((n_x, r_r)))
        blocks[2].append(np.zeros((r_q, r_r)))
        blocks.append([Rh @ G, np.zeros((r_r, n_x)), np.zeros((r_r, r_q)), gamma * np.eye(r_r)])
    size = 2 * n_x + r_q + r_r
    return RobustLMI(size, cp.bmat(blocks), slice(n_x, 2 * n_x), slice(0, n_x), np.eye(n_x), "theorem1")


def proposition2_lmi(Q: cp.Variable, qeps_inv: cp.Parameter, C: np.ndarray) -> RobustLMI:
    """Proposition 2's ``M(D)``: ``M0 = [[Q, *], [C (A Q + B G), Q_eps^-1]]``, the model-dependent block at rows
    ``n_x:n_x + n_y``, columns ``0:n_x``; the solve's form of the condition that ``baselines.certificate``'s
    ``RobustModel.output_gains`` checks for a given solution."""
    n_x, n_y = Q.shape[0], C.shape[0]
    base = cp.bmat([[Q, np.zeros((n_x, n_y))], [np.zeros((n_y, n_x)), qeps_inv]])
    return RobustLMI(n_x + n_y, base, slice(n_x, n_x + n_y), slice(0, n_x), C, "proposition2")


def input_limit_lmi(Q: cp.Variable, G: cp.Variable, limited: np.ndarray) -> tuple[list[cp.Constraint], cp.Parameter]:
    """Our addition (Kothare et al. 1996): ``[[X, G], [G^T, Q]] >= 0``, ``X_jj <= u_max_j^2`` for the ``limited``
    inputs; returns the constraints and the Parameter ``umax_sq`` (the squared limits)."""
    n_u = G.shape[0]
    X = cp.Variable((n_u, n_u), symmetric=True, name="X")
    umax_sq = cp.Parameter(limited.size, nonneg=True, name="umax_sq")
    return [cp.bmat([[X, G], [G.T, Q]]) >> 0, cp.diag(X)[limited] <= umax_sq], umax_sq


def place(lmi: RobustLMI, Y: cp.Expression) -> cp.Expression:
    """The symmetric ``size x size`` expression holding ``Y`` at (rows, cols) and ``Y^T`` at (cols, rows)."""
    Er = np.zeros((lmi.size, Y.shape[0]))
    Er[lmi.rows, :] = np.eye(Y.shape[0])
    Ec = np.zeros((lmi.size, Y.shape[1]))
    Ec[lmi.cols, :] = np.eye(Y.shape[1])
    return Er @ Y @ Ec.T + Ec @ Y.T @ Er.T


def _terms(lmi: RobustLMI, model: RobustModel) -> list[tuple[int, np.ndarray, int, float]]:
    """Uncertain terms of ``lmi``: ``(l, u_l, j_l, delta_l)`` with ``M_l = u_l w_l^T + w_l u_l^T``,
    ``w_l = delta_l * (row j_l of Z placed at cols)``; terms with ``Cm e_i = 0`` are omitted."""
    out = []
    for l, (i, j) in enumerate(model.entries):  # noqa: E741 - the paper's index
        ci = lmi.Cm[:, i]
        if np.any(ci != 0):
            u = np.zeros(lmi.size)
            u[lmi.rows] = ci
            out.append((l, u, j, float(model.delta[i, j])))
    return out


def robust_constraints(lmi: RobustLMI, Z: cp.Expression, model: RobustModel, formulation: str) -> list[cp.Constraint]:
    """``lmi`` imposed for every model of the box, by (9), in ``formulation`` (see the module docstring)."""
    if formulation == "vertex":
        return _vertex_constraints(lmi, Z, model)
    M0 = lmi.base + place(lmi, lmi.Cm @ model.nominal @ Z)
    if formulation == "paper":
        return _paper_constraints(lmi, Z, model, M0)
    return _fast_constraints(lmi, Z, model, M0)


def _paper_constraints(lmi: RobustLMI, Z: cp.Expression, model: RobustModel, M0: cp.Expression) -> list[cp.Constraint]:
    """The paper's multipliers: one symmetric ``Z_l >= +-M_l`` per uncertain entry, ``sum Z_l <= M0``, ``M0 >= 0``."""
    constraints = [M0 >> 0]
    Zsum = 0
    for l in range(model.n_delta):  # noqa: E741 - the paper's index: one Z_l per uncertain entry, literal
        i, j = model.entries[l]
        U = np.zeros_like(model.delta)
        U[i, j] = model.delta[i, j]
        L_l = place(lmi, lmi.Cm @ U @ Z)
        Z_l = cp.Variable((lmi.size, lmi.size), symmetric=True, name=f"Z_{lmi.name}_{l}")
        constraints += [Z_l >> L_l, Z_l >> -L_l]
        Zsum = Zsum + Z_l
    if model.n_delta:
        constraints.append(M0 - Zsum >> 0)
    return constraints


def _fast_constraints(lmi: RobustLMI, Z: cp.Expression, model: RobustModel, M0: cp.Expression) -> list[cp.Constraint]:
    """One scalar multiplier per uncertain entry: ``[[M0 - sum_l lambda_l u_l u_l^T, W], [W^T, diag(lambda)]] >= 0``."""
    terms = _terms(lmi, model)
    if not terms:
        return [M0 >> 0]
    lam = cp.Variable(len(terms), name=f"lambda_{lmi.name}")
    S = sum(lam[k] * np.outer(u, u) for k, (_, u, _, _) in enumerate(terms))
    Ec = np.zeros((lmi.size, model.n_x))
    Ec[lmi.cols, :] = np.eye(model.n_x)
    W = cp.hstack([cp.reshape(d * (Ec @ Z[j, :]), (lmi.size, 1), order="F") for (_, _, j, d) in terms])
    return [cp.bmat([[M0 - S, W], [W.T, cp.diag(lam)]]) >> 0]


def _vertex_constraints(lmi: RobustLMI, Z: cp.Expression, model: RobustModel) -> list[cp.Constraint]:
    """``M(D_v) >= 0`` at every vertex ``v`` of the entries that reach ``lmi``."""
    terms = _terms(lmi, model)
    constraints = []
    for signs in itertools.product((-1.0, 1.0), repeat=len(terms)):
        D = model.nominal.copy()
        for s, (k, _, _, d) in zip(signs, terms, strict=True):
            i, j = model.entries[k]
            D[i, j] += s * d
        constraints.append(lmi.base + place(lmi, lmi.Cm @ D @ Z) >> 0)
    return constraints


def build_problem(model: RobustModel, Qh: np.ndarray, Rh: np.ndarray, formulation: str, with_output: bool) -> CompiledProblem:
    """The problem of the module docstring for ``model`` with weight factors ``Qh = Q_inf^1/2`` and ``Rh``
    (``Rh^T Rh = R_inf``), minimising ``gamma``; with Proposition 2 if ``with_output``, with the input-limit LMI if
    ``model`` has finite limits."""
    n_x, n_u, n_y = model.n_x, model.n_u, model.n_y
    Q = cp.Variable((n_x, n_x), symmetric=True, name="Q")
    G = cp.Variable((n_u, n_x), name="G")
    gamma = cp.Variable(name="gamma")
    x = cp.Parameter(n_x, name="x")
    Z = cp.vstack([Q, G])  # [Q; G], so that [A | B] Z = A Q + B G
    constraints: list[cp.Constraint] = [containment_lmi(x, Q)]
    lmis = [theorem1_lmi(Q, G, gamma, Qh, Rh)]
    qeps_inv = None
    if with_output:
        qeps_inv = cp.Parameter((n_y, n_y), symmetric=True, name="qeps_inv")
        lmis.append(proposition2_lmi(Q, qeps_inv, model.C))
    for lmi in lmis:
        constraints += robust_constraints(lmi, Z, model, formulation)
    umax_sq = None
    if model.limited.size:
        limits, umax_sq = input_limit_lmi(Q, G, model.limited)
        constraints += limits
    problem = cp.Problem(cp.Minimize(gamma), constraints)
    return CompiledProblem(problem, Q, G, gamma, x, qeps_inv, umax_sq)
