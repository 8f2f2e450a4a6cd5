"""Argument checks shared by the env, the controllers and the command-line tools.

Each check returns the value in its working type or raises ``ValueError`` with a message that names the argument,
the allowed range and what was given, e.g. ``max_backoffs must be an integer >= 0, got -1``.  ``bool`` is never
accepted as a number (``True`` is an ``int`` in Python, but ``n_envs=True`` is a mistake, not 1).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np

__all__ = ["choice", "flag", "integer", "matrix", "number", "point", "points", "sequence"]

_INTEGERS = (int, np.integer)
_NUMBERS = (int, float, np.integer, np.floating)


def _range(low: float | None, high: float | None, low_open: bool, high_open: bool) -> str:
    """``>= 0``, ``> 0``, ``< 1``, ``in [0, 1)``: the allowed range as a message fragment."""
    if low is not None and high is not None:
        return f"in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
    if low is not None:
        return f"> {low}" if low_open else f">= {low}"
    if high is not None:
        return f"< {high}" if high_open else f"<= {high}"
    return ""


def _outside(value: float, low: float | None, high: float | None, low_open: bool, high_open: bool) -> bool:
    below = low is not None and (value < low or (low_open and value == low))
    above = high is not None and (value > high or (high_open and value == high))
    return below or above


def integer(name: str, value: Any, low: int | None = None, high: int | None = None) -> int:
    """``value`` as an ``int`` within ``[low, high]`` (either bound may be ``None``)."""
    bounds = _range(low, high, False, False)
    wanted = f"an integer {bounds}".rstrip()
    if isinstance(value, bool) or not isinstance(value, _INTEGERS):
        raise ValueError(f"{name} must be {wanted}, got {value!r}")
    if _outside(value, low, high, False, False):
        raise ValueError(f"{name} must be {wanted}, got {value}")
    return int(value)


def number(
    name: str,
    value: Any,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """``value`` as a finite ``float`` within the bounds (closed unless ``low_open`` / ``high_open``)."""
    if isinstance(value, bool) or not isinstance(value, _NUMBERS):
        raise ValueError(f"{name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if _outside(value, low, high, low_open, high_open):
        raise ValueError(f"{name} must be {_range(low, high, low_open, high_open)}, got {value}")
    return value


def indices(name: str, value: Any, size: int) -> np.ndarray:
    """``value`` (an index or a sequence of them) as an int array of indices, each in ``[0, size)``."""
    chosen = np.asarray(value).reshape(-1)
    if chosen.size and (chosen.dtype.kind not in "iu" or chosen.min() < 0 or chosen.max() >= size):
        raise ValueError(f"{name} must be indices in [0, {size}), got {chosen.tolist()}")
    return chosen.astype(int)


def flag(name: str, value: Any) -> bool:
    """``value`` if it is a ``bool`` (``0``/``1`` and strings are refused)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def choice(name: str, value: Any, allowed: Sequence[Any]) -> Any:
    """``value`` if it is one of ``allowed``."""
    if not isinstance(value, Hashable) or value not in allowed:
        raise ValueError(f"{name} must be one of {list(allowed)}, got {value!r}")
    return value


def sequence(name: str, value: Any) -> list[Any]:
    """``value`` as a list (a string is not a sequence of values here)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)):
        raise ValueError(f"{name} must be a list, got {value!r}")
    return list(value)


def matrix(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a finite float array of exactly ``shape``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a numeric array of shape {shape}, got {type(value).__name__}") from None
    if arr.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


def points(name: str, value: Any, *, single: bool | None = None) -> np.ndarray:
    """Planar points as a finite float array: shape (2,) with ``single=True``, (n, 2) with ``single=False``,
    either with ``None``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numeric points [x, y], got {type(value).__name__}") from None
    one = arr.shape == (2,)
    many = arr.ndim == 2 and arr.shape[1] == 2
    if (single is True and not one) or (single is False and not many) or (single is None and not (one or many)):
        wanted = {True: "(2,)", False: "(n, 2)", None: "(2,) or (n, 2)"}[single]
        raise ValueError(f"{name} must have shape {wanted}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


def point(name: str, value: Any) -> np.ndarray:
    """One planar point ``[x, y]`` as a finite float array of shape (2,)."""
    return points(name, value, single=True)
