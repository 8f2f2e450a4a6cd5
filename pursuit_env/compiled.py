"""The one way this package compiles code: ``numba.njit`` in ``nopython`` mode, cached on disk.

Both the simulation core (``pursuit_env.kernels``) and the reference controller's compiled parts (in ``baselines``)
are decorated with :func:`compiled`, so every compiled function follows the same rules: no fast-math (no
reassociation or fused multiply-add: a function's floating-point operations are those its source spells out), and
the machine code cached next to the module or in the user's cache directory (compiled once per process where
neither is writable).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from numba import njit

__all__ = ["compiled"]


def compiled(**options: Any) -> Callable[[Callable], Callable]:
    """``numba.njit`` with the machine code cached on disk, or, where numba finds no writable place for its cache
    (a read-only install and no writable user cache directory: it raises ``RuntimeError`` when the function is
    decorated), compiled once per process instead.  The code is the same either way."""

    def decorate(function: Callable) -> Callable:
        try:
            return njit(cache=True, **options)(function)
        except RuntimeError:
            return njit(cache=False, **options)(function)

    return decorate
