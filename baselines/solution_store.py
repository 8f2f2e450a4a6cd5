"""The certified tracker's solutions as arrays: what ``tracking_kernels`` reads and the tracker writes.

A feasible RMPC solution enters the arrays once, when it is solved (:func:`solution_arrays`): ``L^-1`` of its
``Q``, its input usage on ``E(Q)``, Proposition 2's Gram matrices (``RobustModel.output_data``), its gain, the
identity output rotation and ``gamma``.  The library's solutions enter once per process (:func:`library_arrays`).
The per-world state (:func:`new_state`) holds each pursuer's kept solution, the team pool (oldest first, the
newest ``P`` kept: the team's solves and the library images it took) and the last safety ellipses;
:func:`reset_worlds` empties some worlds, :func:`remember` keeps a new solve.
"""

from __future__ import annotations

import numpy as np

from .certificate import RMPCResult, RobustModel
from .certified_search import LEAD_ROWS
from .solution_library import SolutionLibrary
from .tracking_kernels import Library, Solutions, TrackState, pool_insert

__all__ = ["library_arrays", "new_state", "remember", "reset_worlds", "solution_arrays"]


def _empty(shape: tuple[int, ...], model: RobustModel) -> Solutions:
    n_x, n_u = model.n_x, model.n_u
    vertices = model.output_vertices or 0
    return Solutions(
        np.zeros((*shape, n_x, n_x)), np.zeros(shape), np.zeros((*shape, vertices, 2, 2)), np.zeros((*shape, n_u, n_x)),
        np.broadcast_to(np.eye(2), (*shape, 2, 2)).copy(), np.zeros(shape),
    )  # fmt: skip


def supported(model: RobustModel) -> bool:
    """Whether the compiled tracker covers ``model``: a two-dimensional output with the exact vertex check."""
    return model.n_y == 2 and model.output_vertices is not None


def solution_arrays(model: RobustModel, result: RMPCResult) -> Solutions | None:
    """One feasible ``result`` as :class:`Solutions` of leading dimension 1 (None if its ``Q`` is not positive
    definite: it could never be certified)."""
    try:
        L = np.linalg.cholesky(result.Q)
    except (np.linalg.LinAlgError, TypeError, ValueError):
        return None
    F, Q = result.F[None], result.Q[None]
    return Solutions(
        np.linalg.inv(L)[None], model.input_usages(F, Q), model.output_data(F, L[None]), F.copy(), np.eye(2)[None],
        np.array([result.gamma]),
    )  # fmt: skip


def library_arrays(library: SolutionLibrary | None, model: RobustModel) -> tuple[Library, bool]:
    """``library``'s arrays for the compiled search, and whether there is one (an empty stand-in otherwise)."""
    if library is None:
        empty = _empty((0,), model)
        none = np.zeros((0, model.n_x, model.n_x))
        lead_rows = np.zeros((LEAD_ROWS, model.n_x, 0))
        return Library(empty, lead_rows, none, none, np.zeros((0, model.n_u, model.n_u)), np.zeros((0, 2, 2))), False
    F = np.stack([r.F for r in library.results])
    gamma = np.array([r.gamma for r in library.results])
    arrays = (*library.arrays(), F, np.broadcast_to(np.eye(2), (len(F), 2, 2)), gamma)
    solutions = Solutions(*(np.ascontiguousarray(a, dtype=float) for a in arrays))
    maps = library.maps
    stacked = (np.stack([m.T.T for m in maps]), np.stack([m.T for m in maps]), np.stack([m.S for m in maps]),
               np.stack([m.R for m in maps]))  # fmt: skip
    lead_rows = np.ascontiguousarray(np.transpose(solutions.inverse_factors[:, :LEAD_ROWS, :], (1, 2, 0)))
    return Library(solutions, lead_rows, *(np.ascontiguousarray(a, dtype=float) for a in stacked)), True


def new_state(worlds: int, pursuers: int, pool_size: int, model: RobustModel) -> TrackState:
    """Empty per-world state: no kept solution, an empty pool of ``pool_size`` slots, no ellipse."""
    return TrackState(
        _empty((worlds, pursuers), model), np.zeros((worlds, pursuers), bool), np.full((worlds, pursuers), -1),
        _empty((worlds, pool_size), model), np.zeros(worlds, np.int64), np.full((worlds, pool_size), -1),
        np.zeros((worlds, pursuers, 2, 2)), np.zeros((worlds, pursuers), bool), np.zeros((worlds, pursuers)),
        np.zeros(worlds, np.int64),
    )  # fmt: skip


def reset_worlds(state: TrackState, worlds: np.ndarray) -> None:
    """Forget the kept solutions, the pool and the ellipses of ``worlds``."""
    state.has_kept[worlds] = False
    state.kept_serial[worlds] = -1
    state.pool_count[worlds] = 0
    state.pool_serial[worlds] = -1
    state.has_ellipse[worlds] = False
    state.next_serial[worlds] = 0


def remember(state: TrackState, w: int, i: int, arrays: Solutions) -> None:
    """Make a new solve (``arrays``, leading dimension 1) pursuer ``i``'s kept solution in world ``w`` and offer it to
    the world's pool (``tracking_kernels.pool_insert``)."""
    for field, value in zip(state.kept, arrays, strict=True):
        field[w, i] = value[0]
    state.has_kept[w, i] = True
    pool_insert(state, w, i)
