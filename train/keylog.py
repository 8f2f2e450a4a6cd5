"""A person's evader input for ``pursuit-play``: held keys, the evader action they mean, and key logs.

A step's input is the set of direction keys held at that step.  The arrows and WASD both steer: ``up``/``w`` is
+y, ``down``/``s`` -y, ``left``/``a`` -x, ``right``/``d`` +x; opposite keys cancel, and the resulting direction is
driven at full speed (the evader's action ``[vx, vy]`` in units of ``evader_speed``, diagonals normalised to norm
1), no key (or opposite keys only) standing still.  A gamepad's stick or hat is read as the same keys (see
:func:`gamepad_keys`), so every step's input is one set of key names and a key log replays any game exactly.

A key log is a text file with one line per env step holding the keys down at that step, separated by spaces (names
``up``, ``down``, ``left``, ``right``, ``w``, ``a``, ``s``, ``d``); an empty line means none.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

KEY_NAMES = ("up", "down", "left", "right", "w", "a", "s", "d")
DIRECTIONS = {
    "up": (0.0, 1.0),
    "w": (0.0, 1.0),
    "down": (0.0, -1.0),
    "s": (0.0, -1.0),
    "left": (-1.0, 0.0),
    "a": (-1.0, 0.0),
    "right": (1.0, 0.0),
    "d": (1.0, 0.0),
}
GAMEPAD_THRESHOLD = 0.5
"""How far (of the full deflection, 1) a stick axis must be pushed to count as a held direction key."""

Keys = frozenset[str]


def check_keys(keys: Iterable[str], where: str = "keys") -> Keys:
    """``keys`` as a frozenset of key names, or ``ValueError`` naming ``where`` and the unknown name."""
    keys = frozenset(keys)
    unknown = sorted(keys.difference(KEY_NAMES))
    if unknown:
        raise ValueError(f"{where}: unknown key {unknown[0]!r}; the keys are {', '.join(KEY_NAMES)}")
    return keys


def keys_to_action(keys: Iterable[str]) -> np.ndarray:
    """The evader's action (2,) float32 for the held ``keys``: the sum of their directions (a key held twice, as
    ``up`` with ``w``, counts once per direction), normalised to norm 1; zeros when none or when they cancel."""
    held = check_keys(keys)
    direction = np.zeros(2)
    for vector in {DIRECTIONS[k] for k in held}:
        direction += vector
    norm = float(np.hypot(direction[0], direction[1]))
    return (direction / norm if norm > 0 else direction).astype(np.float32)


def gamepad_keys(x: float, y: float, hat: tuple[int, int] = (0, 0)) -> Keys:
    """The direction keys a gamepad holds: its stick axes ``x`` (right positive) and ``y`` (down positive, as
    gamepads report it) pushed past :data:`GAMEPAD_THRESHOLD`, or its hat ``(x, y)`` (up positive).  The stick is
    read as eight directions so that a game with a gamepad records into a key log like any other."""
    keys = set()
    if x > GAMEPAD_THRESHOLD or hat[0] > 0:
        keys.add("right")
    if x < -GAMEPAD_THRESHOLD or hat[0] < 0:
        keys.add("left")
    if y < -GAMEPAD_THRESHOLD or hat[1] > 0:
        keys.add("up")
    if y > GAMEPAD_THRESHOLD or hat[1] < 0:
        keys.add("down")
    return frozenset(keys)


def format_keys(keys: Iterable[str]) -> str:
    """One key-log line: the names in the order of :data:`KEY_NAMES`, separated by spaces."""
    held = check_keys(keys)
    return " ".join(k for k in KEY_NAMES if k in held)


def parse_key_log(text: str, source: str = "key log") -> list[Keys]:
    """The keys of every step of a key log's ``text``; a line with an unknown name raises ``ValueError`` naming
    ``source`` and the line number (from 1)."""
    return [check_keys(line.split(), f"{source}, line {n}") for n, line in enumerate(text.splitlines(), start=1)]


def read_key_log(path: str | Path) -> list[Keys]:
    """The keys of every step of the key log at ``path`` (``ValueError`` for a missing file or a bad line)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"key log {str(path)!r} does not exist")
    return parse_key_log(path.read_text(), str(path))


def write_key_log(path: str | Path, steps: Sequence[Iterable[str]]) -> Path:
    """Write one line per step of ``steps`` (the keys held at each) to ``path``."""
    path = Path(path)
    path.write_text("".join(format_keys(keys) + "\n" for keys in steps))
    return path
