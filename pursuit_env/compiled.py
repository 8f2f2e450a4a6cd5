"""The one way this package compiles code: ``numba.njit`` in ``nopython`` mode, cached on disk.

Both the simulation core (``pursuit_env.kernels``) and the reference controller's compiled parts (in ``baselines``)
are decorated with :func:`compiled`, so every compiled function follows the same rules: no fast-math (no
reassociation or fused multiply-add: a function's floating-point operations are those its source spells out), and
the machine code cached on disk (compiled once per process where no cache folder is writable).

Why a cache folder of our own: numba keys a cached function by its own source file only, so after an edit to a
function it calls in another module (a kernel calling the planner calling the ellipse solver), it would load the old
machine code, callee included, and run it silently. The cache therefore lives in a folder named by a digest of every
module of the packages that compile code (:func:`source_digest`): any change to any of them starts a new folder.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numba
from numba import njit

__all__ = ["cache_folder", "compiled", "source_digest"]

#: The packages whose modules hold compiled functions or what they call (siblings of this package's folder).
PACKAGES = ("pursuit_env", "baselines")


@cache
def source_digest(root: Path | None = None) -> str:
    """A SHA-256 digest (16 hex digits) of the name and bytes of every module of :data:`PACKAGES` under ``root``
    (default: the folder holding this package)."""
    root = Path(__file__).resolve().parent.parent if root is None else root
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted((root / package).glob("*.py")):
            digest.update(f"{package}/{path.name}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


@cache
def cache_folder() -> Path | None:
    """Where the machine code is cached: ``$NUMBA_CACHE_DIR`` (else ``$XDG_CACHE_HOME``, else ``~/.cache``), then
    ``pursuit-env/<source_digest()>``; None where it cannot be created or written."""
    base = os.environ.get("NUMBA_CACHE_DIR") or os.environ.get("XDG_CACHE_HOME") or os.path.join("~", ".cache")
    folder = Path(base).expanduser() / "pursuit-env" / source_digest()
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return folder if os.access(folder, os.W_OK) else None


def compiled(**options: Any) -> Callable[[Callable], Callable]:
    """``numba.njit`` with the machine code cached in :func:`cache_folder`, or compiled once per process where
    there is none.  The code is the same either way."""

    def decorate(function: Callable) -> Callable:
        folder = cache_folder()
        if folder is None:
            return njit(cache=False, **options)(function)
        saved = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(folder)  # read when the function's cache is set up, i.e. right here
        try:
            return njit(cache=True, **options)(function)
        except RuntimeError:
            return njit(cache=False, **options)(function)
        finally:
            numba.config.CACHE_DIR = saved

    return decorate
