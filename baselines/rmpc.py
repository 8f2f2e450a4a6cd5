"""Robust model predictive control of the paper's Section IV-A (Theorem 1 and Proposition 2).

At every step the controller solves one semidefinite program in ``(gamma, Q, G)`` for the current state ``x(k)``
(the deviation from the hover target) and returns the state feedback ``F = G Q^-1`` of equation (14).  A feasible
solution certifies, for *every* model ``[A | B]`` of the interval box (8) and every time variation inside it:

* Theorem 1: the ellipsoid ``E = {x : x^T Q^-1 x <= 1}`` contains ``x(k)`` and is invariant under ``u = F x``, and
  ``V(x) = x^T P x`` with ``P = gamma Q^-1`` decreases by at least the stage cost (12), so the worst-case cost
  ``J_inf`` of (11) is at most ``x(k)^T P x(k) <= gamma``;
* Proposition 2 (when a safety ellipsoid ``Q_eps`` of equation (1) is given): ``y = C x`` stays in
  ``{y : y^T Q_eps y <= 1}`` for all ``k + i``, ``i >= 1``, with ``C = [I_2 | 0_{2x4}]``;
* our addition, not in the paper (``input_limits``): ``|u_j(k + i)| <= u_max_j`` for all ``i >= 0``.

The problem and its three formulations are in ``baselines.rmpc_lmi``; the checks of what an earlier solution
certifies at a new step (``rescaled``, ``certificate_holds``), which :class:`RobustMPC` inherits, in
``baselines.certificate``.

Numerics: the SDP is homogeneous in ``x``: ``(gamma, Q, G)`` solves it for ``x`` iff ``(gamma, Q, G) / s^2`` solves
it for ``x / s`` with ``Q_eps^-1 / s^2`` and ``u_max^2 / s^2``.  Every solve is done on ``x / ||x||`` (so near the
target, where ``gamma ~ ||x||^2`` would drown in the solver's absolute tolerances, the problem stays as well
conditioned as far away) and rescaled back; ``F`` is scale-free.  The problem is compiled once per controller and
output-constraint on/off (two lazily built cvxpy problems), so each step only re-solves.

Failures: an infeasible, failed or unverifiable solve returns ``feasible=False``, ``F=None``, ``gamma=inf`` and a
status string; it never returns NaN.  ``"optimal"`` solutions are accepted as returned (Clarabel's tolerances are
1e-8, so the LMIs hold to about that relative accuracy) once ``Q`` is positive definite and ``F``, ``gamma`` are
finite; ``"optimal_inaccurate"`` ones only if every constraint of the problem, evaluated at the returned point,
is violated by at most ``verify_tol`` (default 1e-6) relative to the size of its expression; otherwise the status
is ``"optimal_inaccurate_rejected"``.  Solver exceptions (``cvxpy.SolverError``, e.g. Clarabel stopping on
insufficient progress, which is how it often ends on infeasible instances) give ``"solver_error"``.  The caller
(the pursuit agent) must then fall back (previous gain, Algorithm 1's back-off of the dummy evader, then hover)
and count the fallback.  :attr:`RobustMPC.stats` counts the outcomes; :attr:`RobustMPC.on_solve` observes them.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np

from pursuit_env.checks import choice, number
from pursuit_env.dynamics import UncertaintySet

from .certificate import RMPCResult, RobustModel, symmetric_matrix
from .rmpc_lmi import FORMULATIONS, MAX_VERTEX_N_DELTA, CompiledProblem, build_problem

__all__ = [
    "FAST_CLARABEL_SETTINGS",
    "FORMULATIONS",
    "MAX_VERTEX_N_DELTA",
    "RMPCResult",
    "RobustMPC",
    "SolveStats",
    "default_weights",
]

#: Statuses accepted without further checks (beyond finiteness and ``Q > 0``).
_OPTIMAL = (cp.OPTIMAL,)
#: Accepted only if every constraint of the problem verifies within ``verify_tol`` at the returned point.
_INACCURATE = (cp.OPTIMAL_INACCURATE,)
#: Exceptions of a solver call that mean "no usable solution".  Any exception counts: solvers raise their own types
#: (and Rust panics surface as other exceptions), the inputs were validated before the call, and an unattended run
#: must fall back rather than crash; the type and message are kept in ``RMPCResult.message``.
_SOLVER_FAILURES = (Exception,)
#: Clarabel settings of the fast formulation unless overridden through ``solver_options``: one thread (threading
#: costs more than it gains on cones this small), no equilibration and no iterative refinement (our own
#: normalisation keeps the data O(1)).  The paper and vertex forms keep Clarabel's own settings: with these, the
#: literal form's large degenerate problems end "optimal_inaccurate" more often and sometimes fail verification
#: (``benchmarks/rmpc.py`` compares both).
FAST_CLARABEL_SETTINGS: dict[str, object] = {
    "max_threads": 1,
    "equilibrate_enable": False,
    "iterative_refinement_enable": False,
}
#: States with a smaller norm are treated as being at the target (``gamma = 0``, ``u = 0``).
_ZERO_STATE = 1e-12
#: ... and are solved as if they were this far (in the units of x) along the first state axis.
_ZERO_REF = 1e-6


def default_weights() -> tuple[np.ndarray, np.ndarray]:
    """Stage-cost weights of (11) for the quadrotor of ``pursuit_env.dynamics.quadrotor_model``.

    ``Q_inf = diag(1, 1, 1, 0.5, 0.5, 0.5)`` (m^-2, (m/s)^-2) and ``R_inf = diag(1, 5, 5)`` (thrust deviation in
    units of ``U*``, roll and pitch in rad).  With ``T_s`` between 0.05 and 0.2 s the nominal LQR settles a 1 m
    offset to 5 % in about 2.4 s with a peak pitch of about 0.36 rad; all entries are O(1), like ``B`` (``g T_s ~ 1``),
    which keeps the SDP well scaled.

    :returns: ``(state_weight, input_weight)`` of shapes (6, 6) and (3, 3).
    """
    return np.diag([1.0, 1.0, 1.0, 0.5, 0.5, 0.5]), np.diag([1.0, 5.0, 5.0])


@dataclass
class SolveStats:
    """Counters of a controller's solves (the caller counts its own fallbacks)."""

    solves: int = 0
    feasible: int = 0
    infeasible: int = 0
    solver_errors: int = 0
    inaccurate_accepted: int = 0
    rejected: int = 0


def _psd_factor(M: np.ndarray) -> np.ndarray:
    """``S`` with ``S^T S = M`` and only the rows of non-zero eigenvalues (shape (rank, n))."""
    w, V = np.linalg.eigh(M)
    keep = w > 1e-12 * max(1.0, float(w[-1]))
    return (V[:, keep] * np.sqrt(w[keep])).T


class RobustMPC(RobustModel):
    """Robust MPC of Theorem 1 (+ Proposition 2 when an ellipsoid is given) for ``x+ = A x + B u``, ``[A|B]`` in (8).

    :param A: nominal state matrix ``A-bar``, shape (n_x, n_x).
    :param B: nominal input matrix ``B-bar``, shape (n_x, n_u).
    :param delta: element-wise bound matrix ``Delta`` of (8), shape (n_x, n_x + n_u), finite and >= 0; its non-zero
        entries are the uncertain ones (``n_delta`` of them, ordered row-major as in ``UncertaintySet.entries``).
    :param state_weight: ``Q_inf`` of (11), shape (n_x, n_x), symmetric positive definite.
    :param input_weight: ``R_inf`` of (11), shape (n_u, n_u), symmetric positive semidefinite.
    :param input_limits: optional bounds ``u_max``, shape (n_u,), each > 0 (``inf`` = that input unbounded); adds
        the LMI input constraint (our addition, see ``baselines.rmpc_lmi``).  ``None`` (default): no limits, as in
        the paper.
    :param formulation: ``"fast"`` (default), ``"paper"`` or ``"vertex"``; see ``baselines.rmpc_lmi``.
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
        super().__init__(A, B, delta, input_limits, output_matrix)
        n_x, n_u = self.n_x, self.n_u
        self.state_weight = symmetric_matrix("state_weight", state_weight, (n_x, n_x), definite=True)
        self.input_weight = symmetric_matrix("input_weight", input_weight, (n_u, n_u), definite=False)
        self.formulation = choice("formulation", formulation, FORMULATIONS)
        if formulation == "vertex" and self.n_delta > MAX_VERTEX_N_DELTA:
            raise ValueError(
                f"formulation='vertex' enumerates 2**n_delta vertices; n_delta={self.n_delta} exceeds {MAX_VERTEX_N_DELTA}"
            )
        self.verify_tol = number("verify_tol", verify_tol, low=0.0, low_open=True)
        self.solver = solver
        defaults = FAST_CLARABEL_SETTINGS if str(solver).upper() == "CLARABEL" and formulation == "fast" else {}
        self.solver_options = {**defaults, **(solver_options or {})}
        w, V = np.linalg.eigh(self.state_weight)
        self._Qh = (V * np.sqrt(w)) @ V.T  # symmetric square root Q_inf^1/2 of the paper
        self._Rh = _psd_factor(self.input_weight)
        self._compiled: dict[bool, CompiledProblem] = {}
        self.stats = SolveStats()
        #: Called with every result of :meth:`solve`, in order (e.g. to record solutions); not pickled.
        self.on_solve: list[Callable[[RMPCResult], None]] = []

    def __getstate__(self) -> dict:
        """Pickle without the compiled problems (they hold solver objects; they are rebuilt on the next solve) and
        without the observers (a copy is a new controller)."""
        state = self.__dict__.copy()
        state["_compiled"] = {}
        state["on_solve"] = []
        return state

    @classmethod
    def from_uncertainty(
        cls, uncertainty: UncertaintySet, state_weight: np.ndarray, input_weight: np.ndarray, **kwargs: Any
    ) -> RobustMPC:
        """Build from a ``pursuit_env.dynamics.UncertaintySet`` (its ``A``, ``B`` and ``delta``); ``kwargs`` as
        for the constructor (``input_limits``, ``formulation``, ...)."""
        return cls(uncertainty.A, uncertainty.B, uncertainty.delta, state_weight, input_weight, **kwargs)

    def problem(self, with_output: bool) -> cp.Problem:
        """The compiled cvxpy problem with or without Proposition 2's output constraint (built on first use)."""
        return self._get_compiled(with_output).problem

    def _get_compiled(self, with_output: bool) -> CompiledProblem:
        if with_output not in self._compiled:
            self._compiled[with_output] = build_problem(self, self._Qh, self._Rh, self.formulation, with_output)
        return self._compiled[with_output]

    # ------------------------------------------------------------------ solving
    def _solve_problem(self, problem: cp.Problem) -> str:
        """The one place that calls the solver (patch it to inject failures); returns the cvxpy status."""
        with warnings.catch_warnings():
            # cvxpy warns on every inaccurate solution; we report it in the status and verify it instead.
            warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
            # no solver reuse between calls: a result depends on this call's data only (reproducible episodes)
            problem.solve(solver=self.solver, **{"warm_start": False, **self.solver_options})
        return str(problem.status)

    def solve(self, x: np.ndarray, ellipsoid: np.ndarray | None = None) -> RMPCResult:
        """Solve the SDP for the state ``x`` (deviation from the hover target); every result goes to the
        :attr:`on_solve` observers.

        :param x: current state ``x(k)``, shape (n_x,).
        :param ellipsoid: ``Q_eps`` of equation (1), shape (n_y, n_y) = (2, 2), symmetric positive definite; the
            safety region is ``{y : y^T Q_eps y <= 1}`` around the target, ``y = C x``.  ``None``: Theorem 1 only.
        :returns: an :class:`RMPCResult`; check ``feasible`` and fall back when it is ``False``.
        """
        t0 = time.perf_counter()
        x = self.check_state(x)
        E = None if ellipsoid is None else self.check_ellipsoid(ellipsoid)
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
        self._set_parameters(comp, x_n, E, s)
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
        result = dataclasses.replace(result, solve_time=time.perf_counter() - t0, solver_time=solver_time)
        for observer in self.on_solve:
            observer(result)
        return result

    def _set_parameters(self, comp: CompiledProblem, x_n: np.ndarray, E: np.ndarray | None, s: float) -> None:
        """The problem's Parameters for the normalised state ``x_n = x / s``: ``Q_eps^-1 / s^2`` and ``u_max^2 / s^2``."""
        comp.x.value = x_n
        if comp.qeps_inv is not None:
            Einv = np.linalg.inv(E)
            comp.qeps_inv.value = 0.5 * (Einv + Einv.T) / s**2
        if comp.umax_sq is not None:
            comp.umax_sq.value = self.input_limits[self.limited] ** 2 / s**2

    def control(self, x: np.ndarray, ellipsoid: np.ndarray | None = None) -> tuple[np.ndarray | None, RMPCResult]:
        """``(u, result)`` with ``u = F x`` (shape (n_u,)) when feasible, ``u = None`` otherwise (caller falls back)."""
        result = self.solve(x, ellipsoid)
        if not result.feasible:
            return None, result
        return result.F @ np.asarray(x, dtype=float), result

    def _fail(self, status: str, message: str, counter: str) -> RMPCResult:
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        return RMPCResult(None, math.inf, False, status, 0.0, message=message)

    def _make_result(self, comp: CompiledProblem, status: str, message: str, s: float, at_target: bool) -> RMPCResult:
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
