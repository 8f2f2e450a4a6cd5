"""What a given solution of the robust MPC certifies at a step, checked with numpy alone (no solve).

A feasible solution ``(Q, G, gamma)`` of Theorem 1 (with Proposition 2 and the input-limit LMI, see
``baselines.rmpc``) carries two kinds of guarantees:

* the robust invariance of ``E(Q) = {x : x^T Q^-1 x <= 1}`` under ``u = F x``, ``F = G Q^-1`` (14), and the decrease
  (12) of ``V(x) = x^T P x``, ``P = gamma Q^-1``, for every model of the box (8).  They depend neither on the state
  nor on the safety ellipsoid, and Theorem 1's LMIs are homogeneous of degree one in ``(Q, G, gamma)``, so
  ``(alpha Q, alpha G, alpha gamma)`` keeps them for every ``alpha > 0``, with the same gain;
* what depends on the step, checked here: the ellipsoid holds the state (so ``J_inf <= x^T P x <= gamma``), the
  inputs stay within their limits on it, and Proposition 2's output condition holds for the step's safety ellipsoid.

:class:`RobustModel` holds the uncertain model these checks need (nominal ``[A | B]``, the box, the output matrix
``C`` and the input limits).  ``RobustMPC`` is one and adds the solve; a ``SolutionSet`` runs the same checks on all
its stored solutions at once (:meth:`RobustModel.input_usages`, :meth:`RobustModel.output_data`,
:meth:`RobustModel.output_gains`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pursuit_env.checks import matrix

#: Above this many Proposition-2 vertices the output check uses the triangle-inequality bound.
MAX_OUTPUT_VERTICES = 4096


@dataclass(frozen=True)
class RMPCResult:
    """Outcome of one ``RobustMPC.solve``, or a stored solution.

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


def scaled_result(result: RMPCResult, alpha: float) -> RMPCResult:
    """``result`` with ``(alpha Q, alpha G, alpha gamma)``: the same gain on the scaled ellipsoid ``E(alpha Q)``
    (see :meth:`RobustModel.rescaled` for when that is certified)."""
    G = None if result.G is None else alpha * result.G
    return dataclasses.replace(result, Q=alpha * result.Q, G=G, gamma=alpha * result.gamma)


def symmetric_matrix(name: str, value: object, shape: tuple[int, int], definite: bool) -> np.ndarray:
    """``value`` as a finite symmetric matrix of ``shape`` (symmetrised), positive definite if ``definite``, else
    positive semidefinite; ``ValueError`` naming ``name`` otherwise."""
    arr = matrix(name, value, shape)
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


def _state_matrix(A: object) -> np.ndarray:
    arr = np.array(A, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] == 0:
        raise ValueError(f"A must be a non-empty square matrix (n_x, n_x), got shape {arr.shape}")
    return matrix("A", arr, arr.shape)


def _input_matrix(B: object, n_x: int) -> np.ndarray:
    arr = np.array(B, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != n_x or arr.shape[1] == 0:
        raise ValueError(f"B must have shape (n_x={n_x}, n_u >= 1), got {arr.shape}")
    return matrix("B", arr, arr.shape)


def _box(delta: object, n_x: int, n_u: int) -> np.ndarray:
    arr = np.array(matrix("delta", delta, (n_x, n_x + n_u)))
    if np.any(arr < 0):
        raise ValueError("delta must be >= 0 element-wise")
    return arr


def _input_limits(limits: np.ndarray | Sequence[float] | None, n_u: int) -> np.ndarray | None:
    """The limits as an array of shape (n_u,), each > 0 (``inf``: that input unbounded), or ``None``."""
    if limits is None:
        return None
    arr = np.array(limits, dtype=float)
    if arr.shape != (n_u,):
        raise ValueError(f"input_limits must have shape (n_u,) = ({n_u},), got {arr.shape}")
    if np.any(np.isnan(arr)) or np.any(arr <= 0):
        raise ValueError(f"input_limits must be > 0 element-wise (inf: that input unbounded), got {arr.tolist()}")
    return arr


def _output_matrix(C: object | None, n_x: int) -> np.ndarray:
    """``C`` of (7); the paper's ``[I_2 | 0]`` (horizontal position) by default."""
    if C is None:
        if n_x < 2:
            raise ValueError("the default output matrix [I_2 | 0] needs n_x >= 2; pass output_matrix")
        C = np.eye(2, n_x)
    arr = np.array(C, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != n_x or arr.shape[0] == 0:
        raise ValueError(f"output_matrix must have shape (n_y, n_x={n_x}), got {arr.shape}")
    return matrix("output_matrix", arr, arr.shape)


class RobustModel:
    """The uncertain model ``x+ = A x + B u``, ``y = C x``, ``[A | B]`` in the box (8), with input limits, and the
    checks of what a given solution certifies on it.

    :param A: nominal state matrix ``A-bar``, shape (n_x, n_x).
    :param B: nominal input matrix ``B-bar``, shape (n_x, n_u).
    :param delta: element-wise bound matrix ``Delta`` of (8), shape (n_x, n_x + n_u), finite and >= 0; its non-zero
        entries are the uncertain ones (``n_delta`` of them, ordered row-major as in ``UncertaintySet.entries``).
    :param input_limits: optional bounds ``u_max``, shape (n_u,), each > 0 (``inf`` = that input unbounded).
    :param output_matrix: ``C`` of (7), shape (n_y, n_x); default ``[I_2 | 0]`` (horizontal position), as in
        Proposition 2.
    """

    def __init__(
        self,
        A: np.ndarray,
        B: np.ndarray,
        delta: np.ndarray,
        input_limits: np.ndarray | Sequence[float] | None = None,
        output_matrix: np.ndarray | None = None,
    ) -> None:
        self.A = _state_matrix(A)
        self.n_x = n_x = self.A.shape[0]
        self.B = _input_matrix(B, n_x)
        self.n_u = n_u = self.B.shape[1]
        self.delta = _box(delta, n_x, n_u)
        self.input_limits: np.ndarray | None = _input_limits(input_limits, n_u)
        self.C = _output_matrix(output_matrix, n_x)
        self.n_y = self.C.shape[0]
        rows, cols = np.nonzero(self.delta)
        #: the uncertain entries ``(i_l, j_l)`` of ``[A | B]``, row-major (the ``l`` of (9))
        self.entries: tuple[tuple[int, int], ...] = tuple(zip(rows.tolist(), cols.tolist(), strict=True))
        #: the nominal ``[A-bar | B-bar]``, shape (n_x, n_x + n_u)
        self.nominal = np.hstack([self.A, self.B])
        #: indices of the inputs with a finite limit
        self.limited = np.flatnonzero(np.isfinite(self.input_limits)) if self.input_limits is not None else np.zeros(0, int)
        # Proposition 2's check: the uncertain entries that reach y = C x, and C [A_v | B_v] at each vertex v of them
        out = [(i, j) for (i, j) in self.entries if np.any(self.C[:, i] != 0)]
        self._output_entries = (
            np.array([i for i, _ in out], dtype=int),
            np.array([j for _, j in out], dtype=int),
            np.array([self.delta[i, j] for i, j in out], dtype=float),
        )
        self._vertex_outputs = self._output_vertex_maps() if 2 ** len(out) <= MAX_OUTPUT_VERTICES else None

    @property
    def output_vertices(self) -> int | None:
        """How many vertices Proposition 2's exact output check visits (None: too many, the bound is used)."""
        return None if self._vertex_outputs is None else len(self._vertex_outputs)

    @property
    def n_delta(self) -> int:
        """Number of uncertain entries of ``[A | B]``."""
        return len(self.entries)

    def _output_vertex_maps(self) -> np.ndarray:
        """``C [A_v | B_v]`` at each vertex ``v`` of the entries that reach the output, shape (V, n_y, n_x + n_u)."""
        rows, cols, bounds = self._output_entries
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=len(rows))))
        D = np.broadcast_to(self.nominal, (len(signs), *self.nominal.shape)).copy()
        for m, (i, j) in enumerate(zip(rows, cols, strict=True)):
            D[:, i, j] += signs[:, m] * bounds[m]
        return self.C @ D

    # ------------------------------------------------------------------ arguments
    def check_state(self, x: object) -> np.ndarray:
        """``x`` as a finite state of shape (n_x,) (``ValueError`` otherwise)."""
        return matrix("x", x, (self.n_x,))

    def check_ellipsoid(self, ellipsoid: object) -> np.ndarray:
        """``ellipsoid`` (``Q_eps`` of (1)) as a symmetric positive definite (n_y, n_y) matrix (``ValueError``
        otherwise)."""
        return symmetric_matrix("ellipsoid", ellipsoid, (self.n_y, self.n_y), definite=True)

    def ellipsoid_factor(self, ellipsoid: object) -> np.ndarray:
        """Lower Cholesky factor ``Le`` of a valid ``Q_eps = Le Le^T`` (the ``ValueError`` of
        :meth:`check_ellipsoid` otherwise)."""
        E = matrix("ellipsoid", ellipsoid, (self.n_y, self.n_y))
        try:
            Le = np.linalg.cholesky(0.5 * (E + E.T))
        except np.linalg.LinAlgError:
            Le = None
        if Le is None or float(np.abs(E - E.T).max()) > 1e-8 * max(1.0, float(np.abs(E).max())):
            self.check_ellipsoid(E)  # raises
        return Le

    # ------------------------------------------------------------------ the checks, many solutions at once
    def input_usages(self, F: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """``max_j (F Q F^T)_jj / u_max_j^2`` of solutions with gains ``F`` (K, n_u, n_x) and ``Q`` (K, n_x, n_x):
        the largest input over ``E(Q)`` relative to its limit, squared (0 without limits); shape (K,).  A solve
        guarantees <= 1; it scales with ``Q``."""
        if self.input_limits is None or not self.limited.size:
            return np.zeros(len(F))
        Fl = F[:, self.limited]
        return np.max(np.einsum("kij,kjl,kil->ki", Fl, Q, Fl) / self.input_limits[self.limited] ** 2, axis=1)

    def output_data(self, F: np.ndarray, L: np.ndarray) -> np.ndarray:
        """The part of Proposition 2's check that does not depend on the safety ellipsoid, for solutions with gains
        ``F`` (K, n_u, n_x) and Cholesky factors ``L`` (K, n_x, n_x) of their ``Q``; what :meth:`output_gains` takes.

        With ``H[k] = [I; F_k] L_k``, ``[x; u] = H[k] v`` with ``||v|| <= 1`` sweeps ``E(Q_k)``, and ``Y = C [A_v | B_v]
        H[k]`` sweeps the next outputs under the model at vertex ``v`` of the entries with ``C e_i != 0``.  Returns
        the Gram matrices ``W[k, v] = Y Y^T``, shape (K, V, n_y, n_y), or ``H`` itself, shape (K, n_x + n_u, n_x),
        when there are too many vertices (then :meth:`output_gains` bounds the worst case).  A solution set computes
        this once per stored solution."""
        H = np.concatenate([np.broadcast_to(np.eye(self.n_x), L.shape), F], axis=1) @ L
        if self._vertex_outputs is None:
            return H
        Y = self._vertex_outputs[None] @ H[:, None]  # (K, V, n_y, n_x)
        return Y @ np.swapaxes(Y, -1, -2)

    def output_gains(self, Le: np.ndarray, data: np.ndarray) -> np.ndarray:
        """Proposition 2's output condition, the one check of it: for each solution, the worst case over the box of
        ``max ||Le^T C (A + B F) x||^2`` over ``x`` in ``E(Q)``, for the safety ellipsoid ``Q_eps = Le Le^T``.

        ``<= 1`` means that the next outputs ``y = C x`` from ``E(Q)`` stay in ``{y : y^T Q_eps y <= 1}`` for every
        model, so (with ``E(Q)`` invariant) all later ones do.  The worst case is at a vertex (the norm is convex in
        the model), so with the Gram matrices of :meth:`output_data` it is ``max_v lambda_max(Le^T W[k, v] Le)``,
        exact; for ``n_y = 2`` the congruence and the eigenvalue are written out (``Le = [[p, 0], [q, r]]``).  With
        too many vertices it is the square of the triangle-inequality bound ``||T0|| + sum_l ||dT_l||``.  It scales
        with ``Q``.

        :param Le: lower Cholesky factor of a checked ellipsoid (:meth:`ellipsoid_factor`), shape (n_y, n_y), or one
            per solution, shape (K, n_y, n_y).
        :param data: :meth:`output_data` of the K solutions.
        :returns: shape (K,).
        """
        Le = np.asarray(Le, dtype=float)
        if self._vertex_outputs is None:
            return self._output_bound(Le, data)
        if self.n_y != 2:
            L = Le if Le.ndim == 2 else Le[:, None]
            return np.linalg.eigvalsh(np.swapaxes(L, -1, -2) @ data @ L)[..., -1].max(axis=-1)
        p, q, r = (Le[..., i, j, None] if Le.ndim == 3 else Le[i, j] for i, j in ((0, 0), (1, 0), (1, 1)))
        a, b, c = data[..., 0, 0], data[..., 0, 1], data[..., 1, 1]
        s00 = p * p * a + 2.0 * p * q * b + q * q * c
        s01 = (p * b + q * c) * r
        s11 = r * r * c
        return (0.5 * (s00 + s11) + np.hypot(0.5 * (s00 - s11), s01)).max(axis=-1)

    def _output_bound(self, Le: np.ndarray, H: np.ndarray) -> np.ndarray:
        """:meth:`output_gains` with too many vertices: ``||T0|| + sum_l ||dT_l||`` bounds ``||Le^T C D H||`` for every
        model ``D`` of the box (entry ``(i, j)`` moves output row-block ``Le^T C[:, i]`` by row ``j`` of ``H``)."""
        LeC = np.swapaxes(Le, -1, -2) @ self.C
        T0 = (LeC @ self.nominal) @ H  # at the nominal model, shape (K, n_y, n_x)
        rows, cols, bounds = self._output_entries
        dT = bounds[:, None, None] * np.swapaxes(LeC[..., rows], -1, -2)[..., None] * H[:, cols][:, :, None, :]
        return (np.linalg.norm(T0, 2, axis=(-2, -1)) + np.linalg.norm(dT, 2, axis=(-2, -1)).sum(axis=-1)) ** 2

    # ------------------------------------------------------------------ the checks of one solution
    def input_usage(self, result: RMPCResult) -> float:
        """:meth:`input_usages` of one feasible ``result`` (0 for an infeasible one)."""
        if result.F is None or result.Q is None:
            return 0.0
        return float(self.input_usages(result.F[None], result.Q[None])[0])

    def rescaled(
        self, x: np.ndarray, ellipsoid: np.ndarray | None, result: RMPCResult, tol: float = 1e-7
    ) -> RMPCResult | None:
        """The earlier ``result`` rescaled to the current state, if that certifies it; else None.

        Theorem 1's LMI (13) and its robust form are homogeneous of degree one in ``(Q, G, gamma)`` (and the
        multipliers), so ``(alpha Q, alpha G, alpha gamma)`` satisfies them for every ``alpha > 0`` with the same
        gain ``F = G Q^-1``: ``E(alpha Q)`` is invariant and ``x^T P x`` decreases as before.  Only the parts with
        constants do not scale: containment ``x^T (alpha Q)^-1 x <= 1``, the input limits (``alpha`` times
        :meth:`input_usage` <= 1) and Proposition 2's output condition (``alpha`` times :meth:`output_gains` <= 1).
        With ``alpha = x^T Q^-1 x``, the smallest ellipsoid of the family that holds ``x``, all three are checked
        here.  ``alpha <= 1`` shrinks ``E``, so this accepts everything :meth:`certificate_holds` accepts, and more.

        :param x: state, shape (n_x,).
        :param ellipsoid: ``Q_eps``, shape (n_y, n_y), or ``None`` to skip the output condition.
        :param result: a result of this controller's ``solve``, or a stored solution for its model.
        :param tol: relative slack on the inequalities.
        """
        L, alpha = self._scale(x, result)
        if L is None:
            return None
        alpha = max(alpha, 1e-12)
        if alpha * self.input_usage(result) > 1.0 + tol:
            return None
        if ellipsoid is not None and alpha * self._output_gain(ellipsoid, L, result.F) > 1.0 + tol:
            return None
        return scaled_result(result, alpha)

    def _scale(self, x: object, result: RMPCResult) -> tuple[np.ndarray | None, float]:
        """``(L, x^T Q^-1 x)`` for a feasible ``result`` (``L`` its Cholesky factor); ``(None, nan)`` otherwise."""
        L = self._factor(result)
        if L is None:
            return None, float("nan")
        v = np.linalg.solve(L, self.check_state(x))
        return L, float(v @ v)

    def certificate_holds(self, x: np.ndarray, ellipsoid: np.ndarray | None, result: RMPCResult, tol: float = 1e-7) -> bool:
        """Whether an earlier feasible ``result`` certifies the state ``x`` and the safety ellipsoid as it is
        (unscaled): ``x^T Q^-1 x <= 1`` and, if ``ellipsoid`` is given, Proposition 2's condition
        (:meth:`output_gains` <= 1).  The Lyapunov and input-limit parts of the certificate do not depend on ``x`` or
        the ellipsoid, so they carry over.

        :param x: state, shape (n_x,).
        :param ellipsoid: ``Q_eps``, shape (n_y, n_y), or ``None`` to skip the output condition.
        :param result: a result of this controller's ``solve``.
        :param tol: relative slack on both inequalities.
        """
        L, alpha = self._scale(x, result)
        if L is None:
            return False
        if alpha > 1.0 + tol:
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
        """:meth:`output_gains` of one solution (gain ``F``, ``Q = L L^T``) at ``ellipsoid``."""
        data = self.output_data(F[None], L[None])
        return float(self.output_gains(self.ellipsoid_factor(ellipsoid), data)[0])
