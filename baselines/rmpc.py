"""Robust model predictive control of the paper's Section IV-A (Theorem 1 and Proposition 2).

At every step the controller solves one semidefinite program in ``(gamma, Q, G)`` for the current state ``x(k)``
(the deviation from the hover target) and returns the state feedback ``F = G Q^-1`` of equation (14).  A feasible
solution certifies, for *every* model ``[A | B]`` of the interval box (8) and every time variation inside it:

* Theorem 1: the ellipsoid ``E = {x : x^T Q^-1 x <= 1}`` contains ``x(k)`` and is invariant under ``u = F x``, and
  ``V(x) = x^T P x`` with ``P = gamma Q^-1`` decreases by at least the stage cost (12), so the worst-case cost
  ``J_inf`` of (11) is at most ``x(k)^T P x(k) <= gamma``;
* Proposition 2 (when a safety ellipsoid ``Q_eps`` of equation (1) is given): ``y = C x`` stays in
  ``{y : y^T Q_eps y <= 1}`` for all ``k + i``, ``i >= 1``, with ``C = [I_2 | 0_{2x4}]``;
* our addition, not in the paper (``input_limits``): the LMI input constraint of Kothare, Balakrishnan and Morari
  (1996), ``[[X, G], [G^T, Q]] >= 0`` and ``X_jj <= u_max_j^2``, which guarantees ``|u_j(k + i)| <= u_max_j`` for
  all ``i >= 0`` because ``max_{x in E} |F_j x|^2 = (G Q^-1 G^T)_jj <= X_jj``.

The robust LMIs ``M(zeta) = M0 + sum_l zeta_l M_l >= 0`` for all ``|zeta_l| <= 1`` (``M_l`` the uncertain part of
Theorem 1's ``L`` or Proposition 2's ``M``) are imposed in one of three ways (``formulation=``):

``"fast"`` (default)
    Every ``M_l = u_l w_l^T + w_l u_l^T`` is a rank-one dilation: ``u_l`` is the constant selector of row
    ``i_l`` of the uncertain block and ``w_l = delta_l * (row j_l of [Q; G])`` sits in its column block.  With
    ``u w^T + w u^T <= lambda u u^T + w w^T / lambda`` (``lambda > 0``), which is lossless for one scalar uncertainty
    (Petersen's lemma), the paper's condition ``exists Z_l >= +-M_l, sum Z_l <= M0`` is equivalent to
    ``M0 - sum lambda_l u_l u_l^T - sum w_l w_l^T / lambda_l >= 0`` and, by a Schur complement, to the single LMI
    ``[[M0 - sum_l lambda_l u_l u_l^T, W], [W^T, diag(lambda)]] >= 0`` with ``W = [w_1 ... w_n]`` -- one scalar per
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

Numerics: the SDP is homogeneous in ``x``: ``(gamma, Q, G)`` solves it for ``x`` iff ``(gamma, Q, G) / s^2`` solves
it for ``x / s`` with ``Q_eps^-1 / s^2`` and ``u_max^2 / s^2``.  Every solve is done on ``x / ||x||`` (so near the
target, where ``gamma ~ ||x||^2`` would drown in the solver's absolute tolerances, the problem stays as well
conditioned as far away) and rescaled back; ``F`` is scale-free.  The problem is compiled once per controller and
output-constraint on/off (two lazily built cvxpy problems; the state, ``Q_eps^-1`` and the squared limits are DPP
Parameters), so each step only re-solves.

Failures: an infeasible, failed or unverifiable solve returns ``feasible=False``, ``F=None``, ``gamma=inf`` and a
status string; it never returns NaN.  ``"optimal"`` solutions are accepted as returned (Clarabel's tolerances are
1e-8, so the LMIs hold to about that relative accuracy) once ``Q`` is positive definite and ``F``, ``gamma`` are
finite; ``"optimal_inaccurate"`` ones only if every constraint of the problem, evaluated at the returned point,
is violated by at most ``verify_tol`` (default 1e-6) relative to the size of its expression -- otherwise the status
is ``"optimal_inaccurate_rejected"``.  Solver exceptions (``cvxpy.SolverError``, e.g. Clarabel stopping on
insufficient progress, which is how it often ends on infeasible instances) give ``"solver_error"``.  The caller
(the pursuit agent) must then fall back -- previous gain, Algorithm 1's back-off of the dummy evader, then hover --
and count the fallback; :meth:`RobustMPC.certificate_holds` tells cheaply whether a previous gain still carries the
guarantees for the current state and safety ellipsoid.  :attr:`RobustMPC.stats` counts the outcomes.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import cvxpy as cp
import numpy as np

if TYPE_CHECKING:
    from pursuit_env.dynamics import UncertaintySet

FORMULATIONS = ("fast", "paper", "vertex")
#: Largest number of uncertain entries the vertex formulation accepts (2**12 = 4096 LMIs).
MAX_VERTEX_N_DELTA = 12

#: Statuses accepted without further checks (beyond finiteness and ``Q > 0``).
_OPTIMAL = (cp.OPTIMAL,)
#: Accepted only if every constraint of the problem verifies within ``verify_tol`` at the returned point.
_INACCURATE = (cp.OPTIMAL_INACCURATE,)
#: Exceptions of a solver call that mean "no usable solution".  Any exception counts: solvers raise their own types
#: (and Rust panics surface as other exceptions), the inputs were validated before the call, and an unattended run
#: must fall back rather than crash; the type and message are kept in ``RMPCResult.message``.
_SOLVER_FAILURES = (Exception,)
#: Clarabel settings of the fast formulation unless overridden through ``solver_options`` (measured on the quadrotor
#: problem, 2 shared cores): one thread (faer's threading costs more than it gains on cones this small), no
#: equilibration and no iterative refinement (our own normalisation keeps the data O(1)).  Together they take a fast
#: solve from ~20 / ~45 ms to ~18 / ~25 ms (Theorem 1 only / with Proposition 2 and input limits), gamma unchanged to
#: ~1e-6 relative on a battery of random states, ellipsoids, boxes and sample times.  The paper and vertex forms keep
#: Clarabel's own settings: with these, the literal form's large degenerate problems end "optimal_inaccurate" more
#: often and sometimes fail verification (it gets ~1.6-1.8x faster, see ``benchmarks/rmpc.py``).
FAST_CLARABEL_SETTINGS: dict[str, object] = {
    "max_threads": 1,
    "equilibrate_enable": False,
    "iterative_refinement_enable": False,
}
#: States with a smaller norm are treated as being at the target (``gamma = 0``, ``u = 0``).
_ZERO_STATE = 1e-12
#: ... and are solved as if they were this far (in the units of x) along the first state axis.
_ZERO_REF = 1e-6
#: Above this many Proposition-2 vertices :meth:`RobustMPC.certificate_holds` uses the triangle-inequality bound.
_MAX_CERT_VERTICES = 4096


def default_weights() -> tuple[np.ndarray, np.ndarray]:
    """Stage-cost weights of (11) for the quadrotor of ``pursuit_env.dynamics.quadrotor_model``.

    ``Q_inf = diag(1, 1, 1, 0.5, 0.5, 0.5)`` (m^-2, (m/s)^-2) and ``R_inf = diag(1, 5, 5)`` (thrust deviation in
    units of ``U*``, roll and pitch in rad).  With ``T_s`` between 0.05 and 0.2 s the nominal LQR settles a 1 m
    offset to 5 % in about 2.4 s with a peak pitch of about 0.36 rad; all entries are O(1), like ``B`` (``g T_s ~ 1``),
    which keeps the SDP well scaled.

    :returns: ``(state_weight, input_weight)`` of shapes (6, 6) and (3, 3).
    """
    return np.diag([1.0, 1.0, 1.0, 0.5, 0.5, 0.5]), np.diag([1.0, 5.0, 5.0])


@dataclass(frozen=True)
class RMPCResult:
    """Outcome of one :meth:`RobustMPC.solve`.

    :param F: feedback gain ``G Q^-1``, shape (n_u, n_x), finite; ``None`` unless ``feasible``.
    :param gamma: the certified upper bound on the worst-case cost ``J_inf`` (``inf`` unless ``feasible``).
    :param feasible: whether a solution was found *and* accepted (see ``status``).
    :param status: the cvxpy status (``"optimal"``, ``"optimal_inaccurate"``, ``"infeasible"``, ...), or
        ``"solver_error"``, ``"optimal_inaccurate_rejected"``, ``"invalid_solution"`` for our own rejections.
    :param solve_time: wall-clock seconds of the solve (parameter update, cvxpy and the solver).
    :param Q: ``Q`` of (13), shape (n_x, n_x), in the units of ``x``; ``None`` unless ``feasible``.
    :param G: ``G`` of (13), shape (n_u, n_x); ``None`` unless ``feasible``.
    :param solver_time: seconds the solver itself reported (``nan`` if unknown).
    :param message: details for rejections and errors.
    """

    F: np.ndarray | None
    gamma: float
    feasible: bool
    status: str
    solve_time: float
    Q: np.ndarray | None = None
    G: np.ndarray | None = None
    solver_time: float = math.nan
    message: str = ""

    @property
    def P(self) -> np.ndarray | None:
        """Lyapunov matrix ``P = gamma Q^-1`` of (12), shape (n_x, n_x); ``None`` unless ``feasible``."""
        if self.Q is None:
            return None
        return self.gamma * np.linalg.inv(self.Q)


@dataclass
class SolveStats:
    """Counters of a controller's solves (the caller counts its own fallbacks)."""

    solves: int = 0
    feasible: int = 0
    infeasible: int = 0
    solver_errors: int = 0
    inaccurate_accepted: int = 0
    rejected: int = 0


@dataclass
class _Compiled:
    problem: cp.Problem
    Q: cp.Variable
    G: cp.Variable
    gamma: cp.Variable
    x: cp.Parameter
    qeps_inv: cp.Parameter | None
    umax_sq: cp.Parameter | None


@dataclass(frozen=True)
class _RobustLMI:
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


def _check_matrix(name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _check_symmetric(name: str, arr: np.ndarray, definite: bool) -> np.ndarray:
    scale = max(1.0, float(np.max(np.abs(arr))))
    if not np.allclose(arr, arr.T, rtol=0.0, atol=1e-8 * scale):
        raise ValueError(f"{name} must be symmetric")
    arr = 0.5 * (arr + arr.T)
    min_eig = float(np.linalg.eigvalsh(arr)[0])
    if definite and min_eig <= 1e-12 * scale:
        raise ValueError(f"{name} must be positive definite (smallest eigenvalue {min_eig:.3g} must be > 0)")
    if not definite and min_eig < -1e-10 * scale:
        raise ValueError(f"{name} must be positive semidefinite (smallest eigenvalue {min_eig:.3g} must be >= 0)")
    return arr


def scaled_result(result: RMPCResult, alpha: float) -> RMPCResult:
    """``result`` with ``(alpha Q, alpha G, alpha gamma)``: the same gain on the scaled ellipsoid ``E(alpha Q)``
    (see :meth:`RobustMPC.rescaled` for when that is certified)."""
    G = None if result.G is None else alpha * result.G
    return dataclasses.replace(result, Q=alpha * result.Q, G=G, gamma=alpha * result.gamma)


def _psd_factor(M: np.ndarray) -> np.ndarray:
    """``S`` with ``S^T S = M`` and only the rows of non-zero eigenvalues (shape (rank, n))."""
    w, V = np.linalg.eigh(M)
    keep = w > 1e-12 * max(1.0, float(w[-1]))
    return (V[:, keep] * np.sqrt(w[keep])).T


class RobustMPC:
    """Robust MPC of Theorem 1 (+ Proposition 2 when an ellipsoid is given) for ``x+ = A x + B u``, ``[A|B]`` in (8).

    :param A: nominal state matrix ``A-bar``, shape (n_x, n_x).
    :param B: nominal input matrix ``B-bar``, shape (n_x, n_u).
    :param delta: element-wise bound matrix ``Delta`` of (8), shape (n_x, n_x + n_u), finite and >= 0; its non-zero
        entries are the uncertain ones (``n_delta`` of them, ordered row-major as in ``UncertaintySet.entries``).
    :param state_weight: ``Q_inf`` of (11), shape (n_x, n_x), symmetric positive definite.
    :param input_weight: ``R_inf`` of (11), shape (n_u, n_u), symmetric positive semidefinite.
    :param input_limits: optional bounds ``u_max``, shape (n_u,), each > 0 (``inf`` = that input unbounded); adds
        the LMI input constraint (our addition, see the module docstring).  ``None`` (default): no limits, as in the
        paper.
    :param formulation: ``"fast"`` (default), ``"paper"`` or ``"vertex"`` -- see the module docstring.
    :param solver: a cvxpy conic solver with SDP support (default ``"CLARABEL"``; ``"SCS"`` works but is slow).
    :param solver_options: keyword arguments passed to ``Problem.solve``; for Clarabel they update
        :data:`FAST_CLARABEL_SETTINGS` for the fast formulation (pass e.g. ``{"equilibrate_enable": True}`` to undo
        one, or the same settings to use them with the other formulations).
    :param output_matrix: ``C`` of (7), shape (n_y, n_x); default ``[I_2 | 0]`` (horizontal position), as in
        Proposition 2.  The ellipsoid passed to :meth:`solve` is then n_y x n_y.
    :param verify_tol: relative tolerance used to verify ``"optimal_inaccurate"`` solutions (> 0).
    """

    def __init__(
        self,
        A: np.ndarray,
        B: np.ndarray,
        delta: np.ndarray,
        state_weight: np.ndarray,
        input_weight: np.ndarray,
        input_limits: np.ndarray | Sequence[float] | None = None,
        *,
        formulation: str = "fast",
        solver: str = "CLARABEL",
        solver_options: dict[str, Any] | None = None,
        output_matrix: np.ndarray | None = None,
        verify_tol: float = 1e-6,
    ) -> None:
        A = np.array(A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
            raise ValueError(f"A must be a non-empty square matrix (n_x, n_x), got shape {A.shape}")
        n_x = A.shape[0]
        A = _check_matrix("A", A, (n_x, n_x))
        B = np.array(B, dtype=float)
        if B.ndim != 2 or B.shape[0] != n_x or B.shape[1] == 0:
            raise ValueError(f"B must have shape (n_x={n_x}, n_u >= 1), got {B.shape}")
        n_u = B.shape[1]
        B = _check_matrix("B", B, (n_x, n_u))
        delta = _check_matrix("delta", delta, (n_x, n_x + n_u))
        if np.any(delta < 0):
            raise ValueError("delta must be >= 0 element-wise")
        Qw = _check_symmetric("state_weight", _check_matrix("state_weight", state_weight, (n_x, n_x)), definite=True)
        Rw = _check_symmetric("input_weight", _check_matrix("input_weight", input_weight, (n_u, n_u)), definite=False)
        if input_limits is not None:
            lim = np.array(input_limits, dtype=float)
            if lim.shape != (n_u,):
                raise ValueError(f"input_limits must have shape (n_u,) = ({n_u},), got {lim.shape}")
            if np.any(np.isnan(lim)) or np.any(lim <= 0):
                raise ValueError(f"input_limits must be > 0 element-wise (inf: that input unbounded), got {lim.tolist()}")
            input_limits = lim
        if output_matrix is None:
            if n_x < 2:
                raise ValueError("the default output matrix [I_2 | 0] needs n_x >= 2; pass output_matrix")
            output_matrix = np.eye(2, n_x)
        C = np.array(output_matrix, dtype=float)
        if C.ndim != 2 or C.shape[1] != n_x or C.shape[0] == 0:
            raise ValueError(f"output_matrix must have shape (n_y, n_x={n_x}), got {C.shape}")
        C = _check_matrix("output_matrix", C, C.shape)
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        n_delta = int(np.count_nonzero(delta))
        if formulation == "vertex" and n_delta > MAX_VERTEX_N_DELTA:
            raise ValueError(
                f"formulation='vertex' enumerates 2**n_delta vertices; n_delta={n_delta} exceeds {MAX_VERTEX_N_DELTA}"
            )
        if not (np.isfinite(verify_tol) and verify_tol > 0):
            raise ValueError(f"verify_tol must be a finite number > 0, got {verify_tol!r}")

        self.A, self.B, self.delta, self.C = A, B, delta, C
        self.state_weight, self.input_weight = Qw, Rw
        self.input_limits: np.ndarray | None = input_limits
        self.formulation = formulation
        self.solver = solver
        defaults = FAST_CLARABEL_SETTINGS if str(solver).upper() == "CLARABEL" and formulation == "fast" else {}
        self.solver_options = {**defaults, **(solver_options or {})}
        self.verify_tol = float(verify_tol)
        self.n_x, self.n_u, self.n_y = n_x, n_u, C.shape[0]
        rows, cols = np.nonzero(delta)
        self.entries: tuple[tuple[int, int], ...] = tuple(zip(rows.tolist(), cols.tolist(), strict=True))
        self._D = np.hstack([A, B])
        w, V = np.linalg.eigh(Qw)
        self._Qh = (V * np.sqrt(w)) @ V.T  # symmetric square root Q_inf^1/2 of the paper
        self._Rh = _psd_factor(Rw)
        self._limited = np.flatnonzero(np.isfinite(input_limits)) if input_limits is not None else np.zeros(0, int)
        self._compiled: dict[bool, _Compiled] = {}
        self.stats = SolveStats()
        # certificate_holds: the uncertain entries that reach y = C x, and the signs of their vertices
        out = [(i, j) for (i, j) in self.entries if np.any(C[:, i] != 0)]
        self._cert_terms = (
            np.array([i for i, _ in out], dtype=int),
            np.array([j for _, j in out], dtype=int),
            np.array([delta[i, j] for i, j in out], dtype=float),
        )
        self._cert_signs = (
            np.array(list(itertools.product((-1.0, 1.0), repeat=len(out)))) if 2 ** len(out) <= _MAX_CERT_VERTICES else None
        )
        # C [A_v | B_v] at each of those vertices, shape (V, n_y, n_x + n_u): the output maps of output_grams
        self._vertex_outputs = None
        if self._cert_signs is not None:
            rows, cols, bounds = self._cert_terms
            D = np.broadcast_to(self._D, (len(self._cert_signs), *self._D.shape)).copy()
            for m, (i, j) in enumerate(zip(rows, cols, strict=True)):
                D[:, i, j] += self._cert_signs[:, m] * bounds[m]
            self._vertex_outputs = C @ D

    def __getstate__(self) -> dict:
        """Pickle without the compiled problems (they hold solver objects); they are rebuilt on the next solve."""
        state = self.__dict__.copy()
        state["_compiled"] = {}
        return state

    @classmethod
    def from_uncertainty(
        cls, uncertainty: UncertaintySet, state_weight: np.ndarray, input_weight: np.ndarray, **kwargs: Any
    ) -> RobustMPC:
        """Build from a ``pursuit_env.dynamics.UncertaintySet`` (its ``A``, ``B`` and ``delta``); ``kwargs`` as
        for the constructor (``input_limits``, ``formulation``, ...)."""
        return cls(uncertainty.A, uncertainty.B, uncertainty.delta, state_weight, input_weight, **kwargs)

    @property
    def n_delta(self) -> int:
        """Number of uncertain entries of ``[A | B]``."""
        return len(self.entries)

    # ------------------------------------------------------------------ problem construction

    def problem(self, with_output: bool) -> cp.Problem:
        """The compiled cvxpy problem with or without Proposition 2's output constraint (built on first use)."""
        return self._get_compiled(with_output).problem

    def _get_compiled(self, with_output: bool) -> _Compiled:
        if with_output not in self._compiled:
            self._compiled[with_output] = self._build(with_output)
        return self._compiled[with_output]

    def _build(self, with_output: bool) -> _Compiled:
        n_x, n_u, n_y = self.n_x, self.n_u, self.n_y
        Q = cp.Variable((n_x, n_x), symmetric=True, name="Q")
        G = cp.Variable((n_u, n_x), name="G")
        gamma = cp.Variable(name="gamma")
        x = cp.Parameter(n_x, name="x")
        Z = cp.vstack([Q, G])  # [Q; G], so that [A | B] Z = A Q + B G

        # [[1, x^T], [x, Q]] >= 0, i.e. x^T Q^-1 x <= 1.
        xc = cp.reshape(x, (n_x, 1), order="F")
        constraints: list[cp.Constraint] = [cp.bmat([[np.ones((1, 1)), xc.T], [xc, Q]]) >> 0]

        # Theorem 1: L0 = [[Q, *, *, *], [AQ + BG, Q, *, *], [Q_inf^1/2 Q, 0, gamma I, *], [R_inf^1/2 G, 0, 0, gamma I]].
        r_q, r_r = self._Qh.shape[0], self._Rh.shape[0]
        zq = np.zeros((n_x, n_x))
        blocks = [
            [Q, zq, (self._Qh @ Q).T],
            [zq, Q, np.zeros((n_x, r_q))],
            [self._Qh @ Q, np.zeros((r_q, n_x)), gamma * np.eye(r_q)],
        ]
        if r_r:
            blocks[0].append((self._Rh @ G).T)
            blocks[1].append(np.zeros((n_x, r_r)))
            blocks[2].append(np.zeros((r_q, r_r)))
            blocks.append([self._Rh @ G, np.zeros((r_r, n_x)), np.zeros((r_r, r_q)), gamma * np.eye(r_r)])
        size = 2 * n_x + r_q + r_r
        lmis = [_RobustLMI(size, cp.bmat(blocks), slice(n_x, 2 * n_x), slice(0, n_x), np.eye(n_x), "theorem1")]

        qeps_inv = None
        if with_output:
            # Proposition 2: M0 = [[Q, *], [C (AQ + BG), Q_eps^-1]].
            qeps_inv = cp.Parameter((n_y, n_y), symmetric=True, name="qeps_inv")
            base = cp.bmat([[Q, np.zeros((n_x, n_y))], [np.zeros((n_y, n_x)), qeps_inv]])
            lmis.append(_RobustLMI(n_x + n_y, base, slice(n_x, n_x + n_y), slice(0, n_x), self.C, "proposition2"))

        for lmi in lmis:
            constraints += self._robust_constraints(lmi, Z)

        umax_sq = None
        if self._limited.size:
            # Our addition (Kothare et al. 1996): [[X, G], [G^T, Q]] >= 0, X_jj <= u_max_j^2.
            X = cp.Variable((n_u, n_u), symmetric=True, name="X")
            umax_sq = cp.Parameter(self._limited.size, nonneg=True, name="umax_sq")
            constraints += [cp.bmat([[X, G], [G.T, Q]]) >> 0, cp.diag(X)[self._limited] <= umax_sq]

        problem = cp.Problem(cp.Minimize(gamma), constraints)
        return _Compiled(problem, Q, G, gamma, x, qeps_inv, umax_sq)

    def _place(self, lmi: _RobustLMI, Y: cp.Expression) -> cp.Expression:
        """The symmetric ``size x size`` expression holding ``Y`` at (rows, cols) and ``Y^T`` at (cols, rows)."""
        Er = np.zeros((lmi.size, Y.shape[0]))
        Er[lmi.rows, :] = np.eye(Y.shape[0])
        Ec = np.zeros((lmi.size, Y.shape[1]))
        Ec[lmi.cols, :] = np.eye(Y.shape[1])
        return Er @ Y @ Ec.T + Ec @ Y.T @ Er.T

    def _terms(self, lmi: _RobustLMI) -> list[tuple[int, np.ndarray, int, float]]:
        """Uncertain terms of ``lmi``: ``(l, u_l, j_l, delta_l)`` with ``M_l = u_l w_l^T + w_l u_l^T``,
        ``w_l = delta_l * (row j_l of Z placed at cols)``; terms with ``Cm e_i = 0`` are omitted."""
        out = []
        for l, (i, j) in enumerate(self.entries):  # noqa: E741 - the paper's index
            ci = lmi.Cm[:, i]
            if np.any(ci != 0):
                u = np.zeros(lmi.size)
                u[lmi.rows] = ci
                out.append((l, u, j, float(self.delta[i, j])))
        return out

    def _robust_constraints(self, lmi: _RobustLMI, Z: cp.Expression) -> list[cp.Constraint]:
        """``lmi`` imposed for the whole box in the chosen formulation."""
        if self.formulation == "vertex":
            return self._vertex_constraints(lmi, Z)
        M0 = lmi.base + self._place(lmi, lmi.Cm @ self._D @ Z)
        if self.formulation == "paper":
            constraints = [M0 >> 0]
            Zsum = 0
            for l in range(self.n_delta):  # noqa: E741 - the paper's index: one Z_l per uncertain entry, literal
                i, j = self.entries[l]
                U = np.zeros_like(self.delta)
                U[i, j] = self.delta[i, j]
                L_l = self._place(lmi, lmi.Cm @ U @ Z)
                Z_l = cp.Variable((lmi.size, lmi.size), symmetric=True, name=f"Z_{lmi.name}_{l}")
                constraints += [Z_l >> L_l, Z_l >> -L_l]
                Zsum = Zsum + Z_l
            if self.n_delta:
                constraints.append(M0 - Zsum >> 0)
            return constraints
        terms = self._terms(lmi)
        if not terms:
            return [M0 >> 0]
        lam = cp.Variable(len(terms), name=f"lambda_{lmi.name}")
        S = sum(lam[k] * np.outer(u, u) for k, (_, u, _, _) in enumerate(terms))
        Ec = np.zeros((lmi.size, self.n_x))
        Ec[lmi.cols, :] = np.eye(self.n_x)
        W = cp.hstack([cp.reshape(d * (Ec @ Z[j, :]), (lmi.size, 1), order="F") for (_, _, j, d) in terms])
        return [cp.bmat([[M0 - S, W], [W.T, cp.diag(lam)]]) >> 0]

    def _vertex_constraints(self, lmi: _RobustLMI, Z: cp.Expression) -> list[cp.Constraint]:
        terms = self._terms(lmi)
        constraints = []
        for signs in itertools.product((-1.0, 1.0), repeat=len(terms)):
            D = self._D.copy()
            for s, (k, _, _, d) in zip(signs, terms, strict=True):
                i, j = self.entries[k]
                D[i, j] += s * d
            constraints.append(lmi.base + self._place(lmi, lmi.Cm @ D @ Z) >> 0)
        return constraints

    # ------------------------------------------------------------------ solving

    def _check_state(self, x: object) -> np.ndarray:
        return _check_matrix("x", x, (self.n_x,))

    def _check_ellipsoid(self, ellipsoid: object) -> np.ndarray:
        E = _check_matrix("ellipsoid", ellipsoid, (self.n_y, self.n_y))
        return _check_symmetric("ellipsoid", E, definite=True)

    def _solve_problem(self, problem: cp.Problem) -> str:
        """The one place that calls the solver (patch it to inject failures); returns the cvxpy status."""
        with warnings.catch_warnings():
            # cvxpy warns on every inaccurate solution; we report it in the status and verify it instead.
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            # no solver reuse between calls: a result depends on this call's data only (reproducible episodes)
            problem.solve(solver=self.solver, **{"warm_start": False, **self.solver_options})
        return str(problem.status)

    def solve(self, x: np.ndarray, ellipsoid: np.ndarray | None = None) -> RMPCResult:
        """Solve the SDP for the state ``x`` (deviation from the hover target).

        :param x: current state ``x(k)``, shape (n_x,).
        :param ellipsoid: ``Q_eps`` of equation (1), shape (n_y, n_y) = (2, 2), symmetric positive definite; the
            safety region is ``{y : y^T Q_eps y <= 1}`` around the target, ``y = C x``.  ``None``: Theorem 1 only.
        :returns: an :class:`RMPCResult`; check ``feasible`` and fall back when it is ``False``.
        """
        t0 = time.perf_counter()
        x = self._check_state(x)
        E = None if ellipsoid is None else self._check_ellipsoid(ellipsoid)
        comp = self._get_compiled(E is not None)
        s = float(np.linalg.norm(x))
        at_target = s <= _ZERO_STATE
        if at_target:
            # gamma = 0 is the infimum but not attained (Q -> 0).  Any (Q, G) that satisfies the x-independent
            # constraints certifies x = 0, so solve for the nearby state _ZERO_REF * e_1 to get a usable gain.
            s = _ZERO_REF
            x_n = np.eye(self.n_x)[0]
        else:
            x_n = x / s
        comp.x.value = x_n
        if comp.qeps_inv is not None:
            Einv = np.linalg.inv(E)
            comp.qeps_inv.value = 0.5 * (Einv + Einv.T) / s**2
        if comp.umax_sq is not None:
            comp.umax_sq.value = self.input_limits[self._limited] ** 2 / s**2
        self.stats.solves += 1
        status, message = "", ""
        try:
            status = self._solve_problem(comp.problem)
        except _SOLVER_FAILURES as exc:
            status, message = "solver_error", f"{type(exc).__name__}: {exc}"
        solver_time = math.nan
        stats = getattr(comp.problem, "_solver_stats", None)
        if stats is not None and stats.solve_time is not None:
            solver_time = float(stats.solve_time)
        result = self._make_result(comp, status, message, s, at_target)
        return dataclasses.replace(result, solve_time=time.perf_counter() - t0, solver_time=solver_time)

    def control(self, x: np.ndarray, ellipsoid: np.ndarray | None = None) -> tuple[np.ndarray | None, RMPCResult]:
        """``(u, result)`` with ``u = F x`` (shape (n_u,)) when feasible, ``u = None`` otherwise (caller falls back)."""
        result = self.solve(x, ellipsoid)
        if not result.feasible:
            return None, result
        return result.F @ np.asarray(x, dtype=float), result

    def _fail(self, status: str, message: str, counter: str) -> RMPCResult:
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        return RMPCResult(None, math.inf, False, status, 0.0, message=message)

    def _make_result(self, comp: _Compiled, status: str, message: str, s: float, at_target: bool) -> RMPCResult:
        """Accept or reject the solver's answer (see :class:`RMPCResult` for the statuses) and undo the scaling."""
        if status == "solver_error":
            return self._fail(status, message, "solver_errors")
        if status not in _OPTIMAL + _INACCURATE:
            return self._fail(status, message, "infeasible")
        if status in _INACCURATE:
            violation = self._max_violation(comp.problem)
            if not violation <= self.verify_tol:
                return self._fail("optimal_inaccurate_rejected", f"relative constraint violation {violation:.3g}", "rejected")
        Qn, Gn, gn = comp.Q.value, comp.G.value, comp.gamma.value
        if Qn is None or Gn is None or gn is None:
            return self._fail("invalid_solution", "solver returned no values", "rejected")
        Qn = 0.5 * (Qn + Qn.T)
        try:
            np.linalg.cholesky(Qn)
            F = np.linalg.solve(Qn, Gn.T).T
        except np.linalg.LinAlgError:
            return self._fail("invalid_solution", "Q is not positive definite", "rejected")
        gamma = float(gn) * s**2
        if not (np.all(np.isfinite(F)) and np.isfinite(gamma)):
            return self._fail("invalid_solution", "non-finite gain or gamma", "rejected")
        if at_target:
            gamma = 0.0  # the certificate (Q, G) bounds J_inf(0) by 0^T P 0 = 0
        self.stats.feasible += 1
        if status in _INACCURATE:
            self.stats.inaccurate_accepted += 1
        return RMPCResult(F, max(gamma, 0.0), True, status, 0.0, Qn * s**2, Gn * s**2, message=message)

    @staticmethod
    def _max_violation(problem: cp.Problem) -> float:
        """Largest constraint violation at the current point, relative to the size of the constrained expression."""
        worst = 0.0
        for con in problem.constraints:
            try:
                values = [arg.value for arg in con.args]
                if any(v is None for v in values):
                    return math.inf
                viol = float(np.max(con.violation()))
            except (ValueError, np.linalg.LinAlgError):
                return math.inf
            scale = 1.0 + max(float(np.max(np.abs(v))) for v in values)
            if not np.isfinite(viol):
                return math.inf
            worst = max(worst, viol / scale)
        return worst

    # ------------------------------------------------------------------ cheap certificate

    def input_usage(self, result: RMPCResult) -> float:
        """``max_j (F Q F^T)_jj / u_max_j^2``: the largest input over ``E(Q)`` relative to its limit, squared
        (0 without input limits).  A solve guarantees <= 1; it scales with ``Q``."""
        if result.F is None or result.Q is None:
            return 0.0
        return float(self.input_usages(result.F[None], result.Q[None])[0])

    def input_usages(self, F: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """:meth:`input_usage` of many solutions: gains ``F`` (K, n_u, n_x) and ``Q`` (K, n_x, n_x); shape (K,)."""
        if self.input_limits is None or not self._limited.size:
            return np.zeros(len(F))
        Fl = F[:, self._limited]
        return np.max(np.einsum("kij,kjl,kil->ki", Fl, Q, Fl) / self.input_limits[self._limited] ** 2, axis=1)

    def rescaled(
        self, x: np.ndarray, ellipsoid: np.ndarray | None, result: RMPCResult, tol: float = 1e-7
    ) -> RMPCResult | None:
        """The earlier ``result`` rescaled to the current state, if that certifies it; else None.

        Theorem 1's LMI (13) and its robust form are homogeneous of degree one in ``(Q, G, gamma)`` (and the
        multipliers), so ``(alpha Q, alpha G, alpha gamma)`` satisfies them for every ``alpha > 0`` with the same
        gain ``F = G Q^-1``: ``E(alpha Q)`` is invariant and ``x^T P x`` decreases as before.  Only the parts with
        constants do not scale: containment ``x^T (alpha Q)^-1 x <= 1``, the input limits (``alpha`` times
        :meth:`input_usage` <= 1) and Proposition 2's output condition (its worst case over the box grows like
        ``alpha``).  With ``alpha = x^T Q^-1 x``, the smallest ellipsoid of the family that holds ``x``, all three
        are checked here (the output one exactly, as in :meth:`certificate_holds`).  ``alpha <= 1`` shrinks ``E``,
        so this accepts everything :meth:`certificate_holds` accepts, and more.
        """
        L = self._factor(result)
        if L is None:
            return None
        x = self._check_state(x)
        v = np.linalg.solve(L, x)
        alpha = max(float(v @ v), 1e-12)
        if alpha * self.input_usage(result) > 1.0 + tol:
            return None
        if ellipsoid is not None and alpha * self._output_gain(ellipsoid, L, result.F) > 1.0 + tol:
            return None
        return scaled_result(result, alpha)

    def certificate_holds(self, x: np.ndarray, ellipsoid: np.ndarray | None, result: RMPCResult, tol: float = 1e-7) -> bool:
        """Whether an earlier feasible ``result`` still certifies the state ``x`` and the safety ellipsoid.

        Checks ``x^T Q^-1 x <= 1`` and, if ``ellipsoid`` is given, Proposition 2's condition
        ``C (A + B F) x in {y^T Q_eps y <= 1}`` for all ``x`` in ``E`` and every model of the box, exactly at the
        vertices of the entries with ``C e_i != 0`` (at most 4096 of them; with more, a conservative
        triangle-inequality bound).  The Lyapunov and input-limit parts of the certificate do not depend on ``x``
        or the ellipsoid, so they carry over.  numpy only (about 0.1 ms, against ~20-30 ms for a solve).

        :param x: state, shape (n_x,).
        :param ellipsoid: ``Q_eps``, shape (n_y, n_y), or ``None`` to skip the output condition.
        :param result: a result of :meth:`solve` of this controller.
        :param tol: relative slack on both inequalities.
        """
        L = self._factor(result)
        if L is None:
            return False
        x = self._check_state(x)
        v = np.linalg.solve(L, x)
        if float(v @ v) > 1.0 + tol:
            return False
        return ellipsoid is None or self._output_gain(ellipsoid, L, result.F) <= 1.0 + tol

    @staticmethod
    def _factor(result: RMPCResult) -> np.ndarray | None:
        """Cholesky factor ``L`` of a feasible result's ``Q`` (``Q = L L^T``), or None."""
        if not result.feasible or result.Q is None or result.F is None:
            return None
        try:
            return np.linalg.cholesky(result.Q)
        except np.linalg.LinAlgError:
            return None

    def _output_gain(self, ellipsoid: np.ndarray, L: np.ndarray, F: np.ndarray) -> float:
        """Proposition 2's worst case over the box: ``max ||Q_eps^1/2 C (A + B F) x||^2`` over ``x`` in ``E(L L^T)``
        (<= 1 means the next outputs stay in the safety ellipsoid).  Exact at the vertices of the entries with
        ``C e_i != 0``; with too many of them, the square of a triangle-inequality bound.  Scales with ``L L^T``."""
        return float(self.output_gains(ellipsoid, (np.vstack([np.eye(self.n_x), F]) @ L)[None])[0])

    def output_gains(self, ellipsoid: np.ndarray, H: np.ndarray) -> np.ndarray:
        """:meth:`_output_gain` of many solutions at once: ``H[k] = [I; F_k] L_k`` (shape (K, n_x + n_u, n_x), so
        that ``[x; u] = H[k] v`` with ``||v|| <= 1`` sweeps ``E(Q_k)``); returns shape (K,)."""
        grams = self.output_grams(H)
        if grams is not None:
            return self.gram_gains(ellipsoid, grams)
        Le = self._ellipsoid_factor(ellipsoid)
        LeC = Le.T @ self.C
        T0 = (LeC @ self._D) @ H  # Q_eps^1/2-weighted output map at the nominal model, shape (K, n_y, n_x)
        rows, cols, bounds = self._cert_terms
        # too many vertices: ||T0|| + sum_l ||dT_l|| bounds every model; entry (i, j) of the box moves output
        # row-block LeC[:, i] by row j of H
        dT = bounds[None, :, None, None] * LeC[:, rows].T[None, :, :, None] * H[:, cols][:, :, None, :]
        return (np.linalg.norm(T0, 2, axis=(1, 2)) + np.linalg.norm(dT, 2, axis=(2, 3)).sum(axis=1)) ** 2

    def output_grams(self, H: np.ndarray) -> np.ndarray | None:
        """The part of Proposition 2's check that does not depend on the safety ellipsoid, for solutions
        ``H[k] = [I; F_k] L_k`` (shape (K, n_x + n_u, n_x)): ``W[k, v] = Y Y^T`` with ``Y = C [A_v | B_v] H[k]`` at
        each vertex ``v`` of the entries with ``C e_i != 0``, shape (K, V, n_y, n_y); None when there are too many
        vertices (:meth:`output_gains` then uses its triangle-inequality bound).

        ``Y v`` with ``||v|| <= 1`` sweeps the next outputs from ``E(Q_k)`` under model ``v``, so the output gain of
        :meth:`_output_gain` is ``max_v lambda_max(Le^T W[k, v] Le)`` (``Q_eps = Le Le^T``): :meth:`gram_gains`.
        A set of stored solutions keeps ``W`` and pays only that per ellipsoid (what ``SolutionSet.find`` does)."""
        if self._vertex_outputs is None:
            return None
        Y = self._vertex_outputs[None] @ H[:, None]  # (K, V, n_y, n_x)
        return Y @ np.swapaxes(Y, -1, -2)

    def gram_gains(self, ellipsoid: np.ndarray, grams: np.ndarray) -> np.ndarray:
        """Output gains ``max_v lambda_max(Le^T W[k, v] Le)`` from :meth:`output_grams`' ``W`` (K, V, n_y, n_y) for
        ``ellipsoid`` ``Q_eps = Le Le^T``; shape (K,)."""
        return self.factor_gains(self._ellipsoid_factor(ellipsoid), grams)

    def factor_gains(self, Le: np.ndarray, grams: np.ndarray) -> np.ndarray:
        """:meth:`gram_gains` for the lower Cholesky factor ``Le`` of a checked ellipsoid, shape (n_y, n_y), or one
        factor per solution, shape (K, n_y, n_y).  For ``n_y = 2`` the congruence and the eigenvalue are written out
        (``Le = [[p, 0], [q, r]]``), element-wise over the stack."""
        Le = np.asarray(Le, dtype=float)
        if self.n_y != 2:
            L = Le if Le.ndim == 2 else Le[:, None]
            return np.linalg.eigvalsh(np.swapaxes(L, -1, -2) @ grams @ L)[..., -1].max(axis=-1)
        p, q, r = (Le[..., i, j, None] if Le.ndim == 3 else Le[i, j] for i, j in ((0, 0), (1, 0), (1, 1)))
        a, b, c = grams[..., 0, 0], grams[..., 0, 1], grams[..., 1, 1]
        s00 = p * p * a + 2.0 * p * q * b + q * q * c
        s01 = (p * b + q * c) * r
        s11 = r * r * c
        return (0.5 * (s00 + s11) + np.hypot(0.5 * (s00 - s11), s01)).max(axis=-1)

    def _ellipsoid_factor(self, ellipsoid: np.ndarray) -> np.ndarray:
        """Lower Cholesky factor of a valid ``Q_eps`` (the ``ValueError`` of :meth:`solve` otherwise)."""
        E = _check_matrix("ellipsoid", ellipsoid, (self.n_y, self.n_y))
        try:
            Le = np.linalg.cholesky(0.5 * (E + E.T))
        except np.linalg.LinAlgError:
            Le = None
        if Le is None or float(np.abs(E - E.T).max()) > 1e-8 * max(1.0, float(np.abs(E).max())):
            self._check_ellipsoid(E)  # raises the ValueError that solve() would
        return Le
