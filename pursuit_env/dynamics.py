"""Pursuer dynamics: the paper's linearized quadrotor model (eq. 6) and its interval uncertainty set (eq. 8).

State ``x = [x, y, z, vx, vy, vz]`` (deviation from a hover point), input ``u = [dU, phi_d, theta_d]``
(thrust deviation from hover, desired roll, desired pitch).  The model is the paper's verbatim,
including its sign convention: a positive thrust deviation gives ``dvz = -g/U* * T_s * dU``
(the paper's z-row of B), a positive roll gives ``+g`` along y and a positive pitch ``-g`` along x.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

N_STATE = 6
N_INPUT = 3


def quadrotor_model(dt: float, g: float = 9.81, hover_thrust: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Return the nominal ``(A, B)`` of the paper's equation (6).

    ``A = [[I3, T_s I3], [0, I3]]`` and ``B = T_s [[0_3], [0, 0, -g], [0, g, 0], [-g/U*, 0, 0]]``.

    :param dt: sample time ``T_s`` in seconds (> 0).
    :param g: gravitational acceleration in m/s^2 (> 0).
    :param hover_thrust: total rotor output ``U*`` needed to hover (> 0); the thrust input is a deviation from it.
    """
    for name, value in (("dt", dt), ("g", g), ("hover_thrust", hover_thrust)):
        if not np.isfinite(value) or value <= 0:
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    A = np.eye(N_STATE)
    A[0:3, 3:6] = dt * np.eye(3)
    B = np.zeros((N_STATE, N_INPUT))
    B[3, 2] = -g * dt
    B[4, 1] = g * dt
    B[5, 0] = -g / hover_thrust * dt
    return A, B


@dataclass(frozen=True)
class UncertaintySet:
    """The element-wise interval set ``U = {D : |D_ij - Dbar_ij| <= Delta_ij}`` of equation (8), ``D = [A | B]``.

    Every member is ``Dbar + sum_l zeta_l U_l`` with ``|zeta_l| <= 1`` (equation 9), where ``U_l`` is the matrix
    holding ``delta_l`` at entry ``entries[l]`` and zeros elsewhere.

    :param A: nominal state matrix, shape (n_x, n_x).
    :param B: nominal input matrix, shape (n_x, n_u).
    :param delta: non-negative bound matrix ``Delta``, shape (n_x, n_x + n_u).
    """

    A: np.ndarray
    B: np.ndarray
    delta: np.ndarray
    entries: tuple[tuple[int, int], ...] = field(init=False)

    def __post_init__(self) -> None:
        A = np.array(self.A, dtype=float)
        B = np.array(self.B, dtype=float)
        delta = np.array(self.delta, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"A must be square, got shape {A.shape}")
        if B.ndim != 2 or B.shape[0] != A.shape[0]:
            raise ValueError(f"B must have {A.shape[0]} rows, got shape {B.shape}")
        if delta.shape != (A.shape[0], A.shape[1] + B.shape[1]):
            raise ValueError(f"delta must have shape {(A.shape[0], A.shape[1] + B.shape[1])}, got {delta.shape}")
        if not np.all(np.isfinite(delta)) or np.any(delta < 0):
            raise ValueError("delta must be finite and >= 0 element-wise")
        for name, value in (("A", A), ("B", B), ("delta", delta)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        rows, cols = np.nonzero(delta)
        object.__setattr__(self, "entries", tuple(zip(rows.tolist(), cols.tolist(), strict=True)))

    @classmethod
    def relative(cls, A: np.ndarray, B: np.ndarray, a_fraction: float, b_fraction: float) -> UncertaintySet:
        """Bounds as fractions of the nominal entries: ``a_fraction`` on A's off-diagonal (``T_s``) entries,
        ``b_fraction`` on B's non-zero entries.  The default scenario uses 0.05 and 0.10."""
        for name, value in (("a_fraction", a_fraction), ("b_fraction", b_fraction)):
            if not np.isfinite(value) or not 0 <= value < 1:
                raise ValueError(f"{name} must lie in [0, 1), got {value!r}")
        A = np.asarray(A, dtype=float)
        B = np.asarray(B, dtype=float)
        delta_a = a_fraction * np.abs(A - np.diag(np.diag(A)))
        delta_b = b_fraction * np.abs(B)
        return cls(A, B, np.hstack([delta_a, delta_b]))

    @property
    def n_x(self) -> int:
        return self.A.shape[0]

    @property
    def n_u(self) -> int:
        return self.B.shape[1]

    @property
    def n_delta(self) -> int:
        """Number of uncertain entries (the length of the paper's vector delta)."""
        return len(self.entries)

    @property
    def nominal(self) -> np.ndarray:
        """``Dbar = [A | B]``, shape (n_x, n_x + n_u)."""
        return np.hstack([self.A, self.B])

    def direction(self, l: int) -> tuple[np.ndarray, np.ndarray]:  # noqa: E741 - the paper's index
        """``(A_delta_l, B_delta_l)``: the matrix ``U_l`` of equation (9) split into its A and B parts."""
        i, j = self.entries[l]
        U = np.zeros_like(self.delta)
        U[i, j] = self.delta[i, j]
        return U[:, : self.n_x], U[:, self.n_x :]

    def matrices(self, zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` for the coefficients ``zeta``, shape (..., n_delta) with entries in [-1, 1].

        Returns arrays of shape (..., n_x, n_x) and (..., n_x, n_u)."""
        zeta = np.asarray(zeta, dtype=float)
        if zeta.shape[-1:] != (self.n_delta,):
            raise ValueError(f"zeta must have last dimension n_delta={self.n_delta}, got shape {zeta.shape}")
        if np.any(np.abs(zeta) > 1 + 1e-12):
            raise ValueError("zeta entries must lie in [-1, 1]")
        D = np.broadcast_to(self.nominal, (*zeta.shape[:-1], *self.nominal.shape)).copy()
        for l, (i, j) in enumerate(self.entries):  # noqa: E741
            D[..., i, j] += zeta[..., l] * self.delta[i, j]
        return D[..., :, : self.n_x], D[..., :, self.n_x :]

    def sample_zeta(self, rng: np.random.Generator, size: tuple[int, ...] = (), vertex: bool = False) -> np.ndarray:
        """Draw coefficients uniformly in the box (``vertex=False``) or uniformly among its vertices."""
        shape = (*size, self.n_delta)
        if vertex:
            return rng.integers(0, 2, size=shape) * 2.0 - 1.0
        return rng.uniform(-1.0, 1.0, size=shape)

    def vertices(self) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """All ``2**n_delta`` vertex models ``(A, B)`` of the box."""
        for signs in itertools.product((-1.0, 1.0), repeat=self.n_delta):
            yield self.matrices(np.array(signs))

    def contains(self, A: np.ndarray, B: np.ndarray, tol: float = 1e-12) -> bool:
        """Whether ``[A | B]`` lies in the set (element-wise, with tolerance ``tol``)."""
        D = np.hstack([np.asarray(A, dtype=float), np.asarray(B, dtype=float)])
        return bool(np.all(np.abs(D - self.nominal) <= self.delta + tol))
