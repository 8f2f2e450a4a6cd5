"""Checking actions that come from users and policies: wrong shapes and non-finite values raise, naming the agent."""

from __future__ import annotations

from typing import Any

import numpy as np


def check_action(agent: str, action: Any, size: int, source: str = "action") -> np.ndarray:
    """``action`` as a float array of shape (size,), or ``ValueError`` naming ``agent`` and what was wrong."""
    try:
        array = np.asarray(action, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{source} for agent {agent!r} must be a numeric array of shape ({size},), got {action!r}") from exc
    if array.shape != (size,):
        raise ValueError(f"{source} for agent {agent!r} must have shape ({size},), got {array.shape}")
    if not np.isfinite(array).all():
        raise ValueError(f"{source} for agent {agent!r} must be finite (no NaN or inf), got {array.tolist()}")
    return array


def check_batch(name: str, actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A batch of actions as a float array of exactly ``shape``, finite, or ``ValueError`` naming ``name``."""
    try:
        array = np.asarray(actions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a numeric array of shape {shape}, got {type(actions).__name__}") from exc
    if array.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {array.shape}")
    bad = ~np.isfinite(array)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name} must be finite (no NaN or inf); entry {index} is {array[index]}")
    return array
