"""Verification of stored robust-MPC solutions: Theorem 1's LMI at every vertex of the box, and the input limits.

A solution library (``baselines.solution_library``) is data read from a file; a checksum only says the file is the
one that was written.  These checks, plain linear algebra on the stored ``(Q, G, gamma)``, say whether each solution
is what the certified mode needs it to be: Theorem 1's LMI (13) at every model of the interval box (8) (it is affine
in the model, so the vertices suffice) and the input-limit LMI.
"""

from __future__ import annotations

import itertools

import numpy as np

from .rmpc import RobustMPC

__all__ = ["VERIFY_TOL", "theorem1_margins", "verify"]


VERIFY_TOL = 1e-7
"""The smallest eigenvalue of Theorem 1's LMI a stored solution may have, relative to the matrix's largest entry
(the solver's accuracy; a violation this small is covered by the certified checks' own tolerance)."""


def _box_vertices(rmpc: RobustMPC) -> np.ndarray:
    """``[A | B]`` at every vertex of the interval box (8), shape (2^n_delta, n_x, n_x + n_u)."""
    nominal = np.hstack([rmpc.A, rmpc.B])
    vertices = []
    for signs in itertools.product((-1.0, 1.0), repeat=rmpc.n_delta):
        D = nominal.copy()
        for sign, (i, j) in zip(signs, rmpc.entries, strict=True):
            D[i, j] += sign * rmpc.delta[i, j]
        vertices.append(D)
    return np.array(vertices)


def theorem1_margins(rmpc: RobustMPC, Q: np.ndarray, G: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """For each solution ``(Q[k], G[k], gamma[k])``, the smallest eigenvalue of Theorem 1's LMI ``L_0(D)`` over
    every vertex ``D`` of the box, relative to the matrix's largest entry; shape (K,).  ``>= -VERIFY_TOL`` holds the
    LMI at every model of the box (it is affine in ``D``, so the vertices suffice)."""
    n_x = rmpc.n_x
    w, V = np.linalg.eigh(rmpc.state_weight)
    Qh = (V * np.sqrt(w)) @ V.T
    Rh = np.linalg.cholesky(rmpc.input_weight).T
    vertices = _box_vertices(rmpc)
    r_q, r_u = Qh.shape[0], Rh.shape[0]
    offsets = [0, n_x, 2 * n_x, 2 * n_x + r_q, 2 * n_x + r_q + r_u]
    margins = np.empty(len(Q))
    for k, (Qk, Gk, gk) in enumerate(zip(Q, G, gamma, strict=True)):
        M = np.zeros((len(vertices), offsets[-1], offsets[-1]))
        blocks = {(0, 0): Qk, (1, 0): vertices @ np.vstack([Qk, Gk]), (1, 1): Qk, (2, 0): Qh @ Qk, (3, 0): Rh @ Gk}
        for (r, c), block in blocks.items():
            M[..., offsets[r] : offsets[r + 1], offsets[c] : offsets[c + 1]] = block
            M[..., offsets[c] : offsets[c + 1], offsets[r] : offsets[r + 1]] = np.swapaxes(block, -1, -2)
        M[:, offsets[2] :, offsets[2] :] += gk * np.eye(r_q + r_u)
        scale = np.maximum(1.0, np.abs(M).max(axis=(1, 2)))
        margins[k] = float((np.linalg.eigvalsh(M)[:, 0] / scale).min())
    return margins


def verify(rmpc: RobustMPC, Q: np.ndarray, G: np.ndarray, gamma: np.ndarray) -> str | None:
    """None if every stored solution satisfies Theorem 1's LMI at every vertex of the box (:func:`theorem1_margins`)
    and the input-limit LMI (its inputs over ``E(Q)`` within the limits), else a sentence naming the first that
    fails and how."""
    if not (len(Q) == len(G) == len(gamma)) or np.any(~np.isfinite(gamma)) or np.any(gamma <= 0):
        return "the solutions' arrays have different lengths or a gamma that is not a finite number > 0"
    margins = theorem1_margins(rmpc, Q, G, gamma)
    F = np.linalg.solve(np.swapaxes(Q, -1, -2), np.swapaxes(G, -1, -2)).swapaxes(-1, -2)  # G Q^-1
    usages = rmpc.input_usages(F, Q)
    for k in range(len(Q)):
        if not margins[k] >= -VERIFY_TOL:
            return f"solution {k} fails Theorem 1's LMI at a vertex of the box (smallest eigenvalue {margins[k]:.3g})"
        if not usages[k] <= 1.0 + 1e-9:
            return f"solution {k} fails the input-limit LMI (its largest input is {np.sqrt(usages[k]):.4g} x the limit)"
    return None
