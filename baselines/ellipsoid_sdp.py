"""The safety-ellipsoid SDP, the paper's equation (2), compiled once and re-solved.

``min trace Q  s.t.  (v_k - e)^T Q (v_k - e) >= 1 + eps,  (p - e)^T Q (p - e) <= 1 - eps,
I / r_max^2 <= Q <= I / r_min^2``: the largest-area ellipse ``{z : (z - e)^T Q (z - e) <= 1}`` around the (dummy)
evader ``e`` that keeps the zone boundary samples ``v_k`` out and the pursuer ``p`` in, each with the margin ``eps``.

:class:`SafetyEllipsoidSDP` holds one compiled problem; :func:`safety_ellipsoid` solves with a cached one;
:func:`satisfies_constraints` is the one test of a matrix against (2)'s constraints, applied both to every solver
answer and to a previous step's matrix offered for reuse.  The first solver is the dedicated interior-point method of
:mod:`baselines.ellipse_solver`; Clarabel, then SCS, take over when its answer is missing or fails the test.
Compiled problems are cached at module level and mutated when re-solved (cvxpy Parameters): share them across threads
only with a lock.
"""

from __future__ import annotations

import clarabel
import cvxpy as cp
import numpy as np
from scipy import sparse

from pursuit_env import checks

from .ellipse_solver import CHECK_TOL, INFEASIBLE, SOLVED, solve_ellipse
from .ellipses import quad_rows

__all__ = [
    "CHECK_TOL",
    "DEDICATED",
    "DEFAULT_EPS",
    "DEFAULT_R_MAX",
    "DEFAULT_R_MIN",
    "SafetyEllipsoidSDP",
    "radii",
    "safety_ellipsoid",
    "satisfies_constraints",
]

DEFAULT_R_MIN = 0.15
"""Smallest semi-axis of a safety ellipse, metres (ours, sized for the ``paper`` scenario; the paper gives none)."""
DEFAULT_R_MAX = 1.0
"""Largest semi-axis of a safety ellipse, metres (ours, as ``DEFAULT_R_MIN``)."""
DEFAULT_EPS = 0.05
"""Margin of (2)'s sample and pursuer constraints."""

DEDICATED = "dedicated"
"""The name, among :attr:`SafetyEllipsoidSDP.SOLVERS`, of :func:`baselines.ellipse_solver.solve_ellipse`."""


def radii(r_min: float, r_max: float, eps: float) -> tuple[float, float, float]:
    """``(r_min, r_max, eps)`` checked: ``0 < r_min < r_max`` and ``0 < eps < 1``."""
    r_max = checks.number("r_max", r_max, 0.0, low_open=True)
    r_min = checks.number("r_min", r_min, 0.0, r_max, low_open=True, high_open=True)
    eps = checks.number("eps", eps, 0.0, 1.0, low_open=True, high_open=True)
    return r_min, r_max, eps


def satisfies_constraints(
    Q: np.ndarray, samples: np.ndarray, pursuer: np.ndarray, r_min: float, r_max: float, eps: float
) -> bool:
    """Whether ``Q`` satisfies every constraint of (2), each to ``CHECK_TOL`` relative to its bound.

    :param Q: symmetric, shape (2, 2).
    :param samples: the boundary samples relative to the centre, ``v_k - e``, shape (n, 2) (n may be 0).
    :param pursuer: the pursuer relative to the centre, ``p - e``, shape (2,).
    :param r_min: lower semi-axis bound (metres).
    :param r_max: upper semi-axis bound (metres).
    :param eps: margin.
    """
    if len(samples) and float(np.min(np.einsum("ij,jk,ik->i", samples, Q, samples))) < (1.0 + eps) * (1.0 - CHECK_TOL):
        return False
    if float(pursuer @ Q @ pursuer) > (1.0 - eps) * (1.0 + CHECK_TOL):
        return False
    low, high = np.linalg.eigvalsh(Q)
    return bool(low >= (1.0 - CHECK_TOL) / r_max**2 and high <= (1.0 + CHECK_TOL) / r_min**2)


class SafetyEllipsoidSDP:
    """The SDP of equation (2), compiled once and re-solved with new data (cvxpy Parameters, DPP).

    ``min trace Q  s.t.  (v_k - e)^T Q (v_k - e) >= 1 + eps,  (p - e)^T Q (p - e) <= 1 - eps,
    I / r_max^2 <= Q <= I / r_min^2``.

    Each quadratic form is linear in ``Q``: ``d^T Q d = (d_x^2, 2 d_x d_y, d_y^2) . (Q_00, Q_01, Q_11)``, so the
    samples enter through a ``(max_samples, 3)`` Parameter of precomputed rows (parameter-affine: DPP).  Unused rows
    are padded with the row of a virtual sample at ``2 r_max`` from the evader, whose constraint is implied by
    ``Q >= I / r_max^2`` (``4 >= 1 + eps``).  Samples farther than ``r_max sqrt(1 + eps)`` are dropped (implied for
    the same reason).  Two exact infeasibility certificates skip the solver: a sample closer than
    ``r_min sqrt(1 + eps)`` (as ``Q <= I / r_min^2``) or a pursuer farther than ``r_max sqrt(1 - eps)``.

    :param max_samples: number of sample rows compiled into the problem (>= 1).
    :param r_min: lower bound on the semi-axes, metres.
    :param r_max: upper bound on the semi-axes, metres (> r_min).
    :param eps: margin, 0 < eps < 1.
    """

    def __init__(self, max_samples: int, r_min: float = DEFAULT_R_MIN, r_max: float = DEFAULT_R_MAX, eps: float = DEFAULT_EPS):
        self.max_samples = checks.integer("max_samples", max_samples, 1)
        self.r_min, self.r_max, self.eps = radii(r_min, r_max, eps)
        self._q = cp.Variable(3, name="q")
        self._rows = cp.Parameter((self.max_samples, 3), name="sample_rows")
        self._pursuer_row = cp.Parameter(3, name="pursuer_row")
        Q = cp.bmat([[self._q[0], self._q[1]], [self._q[1], self._q[2]]])
        eye = np.eye(2)
        constraints = [
            self._rows @ self._q >= 1.0 + self.eps,
            self._pursuer_row @ self._q <= 1.0 - self.eps,
            Q - eye / self.r_max**2 >> 0,
            eye / self.r_min**2 - Q >> 0,
        ]
        self._problem = cp.Problem(cp.Minimize(self._q[0] + self._q[2]), constraints)
        if not self._problem.is_dcp(dpp=True):  # pragma: no cover - a static property of the formulation
            raise RuntimeError("the safety-ellipsoid problem is not DPP")
        self._pad = quad_rows(np.array([[2.0 * self.r_max, 0.0]]))[0]
        self._relative: tuple[np.ndarray, np.ndarray] | None = None  # (samples, pursuer) - e of the last solve
        self._padded: tuple[np.ndarray, np.ndarray] | None = None  # their rows, built from them on first use
        self._stale = False  # whether the cvxpy Parameters still hold older data than self._data
        # Clarabel's constant inputs: A q + s = b with s in [nonnegative (samples, pursuer), SOC(3), SOC(3)]
        low, high = 1.0 / self.r_max**2, 1.0 / self.r_min**2
        self._clarabel_b = np.concatenate(
            [np.full(self.max_samples, -(1.0 + self.eps)), [1.0 - self.eps], [-2.0 * low, 0.0, 0.0], [2.0 * high, 0.0, 0.0]]
        )
        self._clarabel_cones = [
            clarabel.NonnegativeConeT(self.max_samples + 1),
            clarabel.SecondOrderConeT(3),
            clarabel.SecondOrderConeT(3),
        ]

    @property
    def _data(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(sample rows, pursuer row)`` of the last :meth:`solve` that reached a solver, the rows padded to
        ``max_samples``: the data of the cvxpy Parameters and of the direct Clarabel call.  Built on first use, as the
        dedicated solver, which usually answers, takes the samples themselves."""
        if self._padded is None and self._relative is not None:
            d, dp = self._relative
            rows = np.tile(self._pad, (self.max_samples, 1))
            rows[: len(d)] = quad_rows(d)
            self._padded = (rows, quad_rows(dp[None, :])[0])
        return self._padded

    @property
    def problem(self) -> cp.Problem:
        """The compiled cvxpy problem, its Parameters holding the data of the last :meth:`solve` that reached a solver.

        The Parameters are set here, on first access after such a solve, rather than in :meth:`solve`: the direct
        Clarabel path reads the same arrays without cvxpy, and cvxpy's validation of the values is a large part of such
        a small solve.  The values set are the arrays :meth:`solve` built, so the problem is the one it would have set.
        """
        if self._stale and self._data is not None:
            self._rows.value, self._pursuer_row.value = self._data
            self._stale = False
        return self._problem

    def solve(self, evader: np.ndarray, pursuer: np.ndarray, boundary_points: np.ndarray) -> np.ndarray | None:
        """``Q_eps`` of equation (2), shape (2, 2), or None when (2) is infeasible or the solvers fail.

        :param evader: the ellipse centre ``e`` (the dummy evader), shape (2,).
        :param pursuer: ``p_i``, shape (2,).
        :param boundary_points: samples ``v_kappa``, shape (n, 2); those within ``r_max sqrt(1 + eps)`` of ``e`` must
            number at most ``max_samples``.
        """
        e, p = checks.point("evader", evader), checks.point("pursuer", pursuer)
        d = _samples(boundary_points) - e
        dist2 = np.einsum("ij,ij->i", d, d)
        d = d[dist2 <= self.r_max**2 * (1.0 + self.eps)]
        if len(d) > self.max_samples:
            raise ValueError(f"boundary_points: {len(d)} samples within r_max*sqrt(1+eps), max_samples={self.max_samples}")
        if len(d) and float(np.min(np.einsum("ij,ij->i", d, d))) < self.r_min**2 * (1.0 + self.eps):
            return None
        dp = p - e
        if float(dp @ dp) > self.r_max**2 * (1.0 - self.eps):
            return None
        self._relative, self._padded, self._stale = (np.ascontiguousarray(d), np.ascontiguousarray(dp)), None, True
        for solver in self.SOLVERS:
            try:
                status, q = self._solve_problem(solver)
            except Exception:  # any solver failure means "no ellipse from this solver"
                continue
            if q is not None:
                Q = self._verified(q, d, dp)
                if Q is not None:
                    return Q
            elif status in (cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE):
                return None
        return None

    @classmethod
    def solvers_replaced(cls) -> bool:
        """Whether ``_solve_problem`` is not this class's own (a test double injecting faults): then callers that
        could solve (2) themselves send every problem here instead (``Planner.parameters``)."""
        return cls._solve_problem is not cls._own_solve_problem

    SOLVERS: tuple[str, ...] = (DEDICATED, cp.CLARABEL, cp.SCS)
    """Solvers tried in turn: a certified infeasibility ends the search, a failure or an unverified answer does not.
    The dedicated solver (see :meth:`_solve_dedicated`) answers almost every feasible problem; it does not certify
    infeasibility, which Clarabel does.  Clarabel is called directly on the problem's second-order-cone form (see
    :meth:`_solve_clarabel`); others go through the compiled cvxpy problem."""

    def _solve_problem(self, solver: str) -> tuple[str, np.ndarray | None]:
        """Run ``solver`` on the current parameter values: ``(status, (Q00, Q01, Q11) or None)``.

        The only place a solver is called: a seam for fault-injection tests.  Exceptions raised here are caught by
        :meth:`solve`, and whatever is returned is verified there, so a double may return garbage.
        """
        if solver == DEDICATED:
            return self._solve_dedicated()
        if solver == cp.CLARABEL:
            return self._solve_clarabel()
        problem = self.problem  # brings the Parameters up to date
        problem.solve(solver=solver, warm_start=False)  # no solver reuse: results depend on this call only
        if problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self._q.value is not None:
            return problem.status, np.array(self._q.value, dtype=float)
        return problem.status, None

    _own_solve_problem = _solve_problem  # what solvers_replaced() compares with

    def _solve_dedicated(self) -> tuple[str, np.ndarray | None]:
        """:func:`baselines.ellipse_solver.solve_ellipse` on the samples themselves (no padding): ``"optimal"`` and its
        answer, ``"infeasible"`` when its exact distance tests rule (2) out, else ``"solver_error"``."""
        d, dp = self._relative
        status, q = solve_ellipse(d, dp, self.r_min, self.r_max, self.eps)
        if status == SOLVED:
            return cp.OPTIMAL, q
        return (cp.INFEASIBLE if status == INFEASIBLE else "solver_error"), None

    def _solve_clarabel(self) -> tuple[str, np.ndarray | None]:
        """The same problem handed to Clarabel without cvxpy, whose per-call overhead outweighs this small solve.

        A 2 x 2 symmetric ``S = [[a, b], [b, c]]`` is PSD iff ``a + c >= ||(a - c, 2 b)||``, so the two LMIs are
        second-order cones of dimension 3 and the problem is ``min q0 + q2`` over ``q`` in R^3 with the sample and
        pursuer rows as linear inequalities.  Clarabel's form: ``A q + s = b``, ``s`` in the cones.
        """
        rows, pursuer = self._data
        A = np.vstack([-rows, pursuer[None, :], -_PSD2_AS_SOC, _PSD2_AS_SOC])
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_threads = 1
        solution = clarabel.DefaultSolver(_ZERO_P3, _TRACE, _csc(A), self._clarabel_b, self._clarabel_cones, settings).solve()
        status = _CLARABEL_STATUS.get(str(solution.status), "solver_error")
        if status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            return status, np.array(solution.x, dtype=float)
        return status, None

    def _verified(self, q: np.ndarray, d: np.ndarray, dp: np.ndarray) -> np.ndarray | None:
        """A solver's ``(Q00, Q01, Q11)`` as ``Q``, its eigenvalues clipped into the bounds, if it then satisfies (2)."""
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (3,) or not np.isfinite(q).all():
            return None
        values, vectors = np.linalg.eigh(np.array([[q[0], q[1]], [q[1], q[2]]]))
        values = np.clip(values, 1.0 / self.r_max**2, 1.0 / self.r_min**2)
        Q = (vectors * values) @ vectors.T
        Q = 0.5 * (Q + Q.T)
        return Q if satisfies_constraints(Q, d, dp, self.r_min, self.r_max, self.eps) else None


def _csc(A: np.ndarray) -> sparse.csc_matrix:
    """``scipy.sparse.csc_matrix(A)`` for a dense 2-D float array, built directly (without scipy's general conversion).

    The same arrays as scipy's conversion: entries ``!= 0`` only (so no ``0.0`` or ``-0.0`` is stored), column by
    column with rows ascending, int32 indices; so the solver sees the same matrix, pattern included.
    """
    At = A.T
    nonzero = At != 0
    indptr = np.zeros(A.shape[1] + 1, dtype=np.int32)
    np.cumsum(nonzero.sum(axis=1), out=indptr[1:])
    return sparse.csc_matrix((At[nonzero], np.nonzero(nonzero)[1].astype(np.int32), indptr), shape=A.shape)


_ZERO_P3 = sparse.csc_matrix((3, 3))
#: ``(a + c, a - c, 2 b)`` from ``(a, b, c)``: ``[[a, b], [b, c]] >= 0`` iff that vector is in the 3-D second-order cone.
_PSD2_AS_SOC = np.array([[1.0, 0.0, 1.0], [1.0, 0.0, -1.0], [0.0, 2.0, 0.0]])
_TRACE = np.array([1.0, 0.0, 1.0])
#: Clarabel's statuses in cvxpy's words (anything else is a solver failure).
_CLARABEL_STATUS = {
    "Solved": cp.OPTIMAL,
    "AlmostSolved": cp.OPTIMAL_INACCURATE,
    "PrimalInfeasible": cp.INFEASIBLE,
    "AlmostPrimalInfeasible": cp.INFEASIBLE_INACCURATE,
}

_SDP_CACHE: dict[tuple[int, float, float, float], SafetyEllipsoidSDP] = {}


def _bucket(n: int) -> int:
    """Smallest power of two >= max(n, 32): the compiled sizes shared by all calls."""
    return max(32, 1 << max(0, int(n) - 1).bit_length())


def _cached_sdp(n_samples: int, r_min: float, r_max: float, eps: float) -> SafetyEllipsoidSDP:
    key = (_bucket(n_samples), r_min, r_max, eps)
    sdp = _SDP_CACHE.get(key)
    if sdp is None:
        sdp = _SDP_CACHE[key] = SafetyEllipsoidSDP(*key)
    return sdp


def safety_ellipsoid(
    evader: np.ndarray,
    pursuer: np.ndarray,
    boundary_points: np.ndarray,
    r_min: float = DEFAULT_R_MIN,
    r_max: float = DEFAULT_R_MAX,
    eps: float = DEFAULT_EPS,
) -> np.ndarray | None:
    """``Q_eps`` of equation (2), or None when infeasible; uses a cached :class:`SafetyEllipsoidSDP`.

    Problems are compiled once per (sample-count bucket, r_min, r_max, eps); buckets are powers of two from 32.
    In open space (no sample within ``r_max sqrt(1 + eps)``) and with ``||p - e|| <= r_max sqrt(1 - eps)`` the
    answer is ``I / r_max^2``.

    :param evader: ellipse centre ``e(k)`` (or the dummy evader), shape (2,).
    :param pursuer: ``p_i(k)``, shape (2,).
    :param boundary_points: samples ``v_kappa``, shape (n, 2) (n may be 0).
    :param r_min: lower semi-axis bound in metres, 0 < r_min < r_max.
    :param r_max: upper semi-axis bound in metres.
    :param eps: margin, 0 < eps < 1.
    :returns: symmetric (2, 2) array with ``I/r_max^2 <= Q <= I/r_min^2``, or None.
    """
    r_min, r_max, eps = radii(r_min, r_max, eps)
    e = checks.point("evader", evader)
    v = _samples(boundary_points)
    n_near = int(np.count_nonzero(np.einsum("ij,ij->i", v - e, v - e) <= r_max**2 * (1.0 + eps)))
    return _cached_sdp(n_near, r_min, r_max, eps).solve(e, pursuer, v)


def _samples(boundary_points: np.ndarray) -> np.ndarray:
    """``boundary_points`` checked as an (n, 2) array; any empty input is no sample."""
    if not np.size(boundary_points):
        return np.zeros((0, 2))
    return checks.points("boundary_points", boundary_points, single=False)
