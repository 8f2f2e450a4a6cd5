"""Episodes as Ray tasks: ``pursuit-eval --ray`` and the benchmarks' ``--ray`` run through ``map_chunks`` here.

    with session(address=None, workers=2) as workers:    # Ray in this process (or join a cluster with address)
        results = map_chunks(function, items, workers=workers)

``function`` takes a list of consecutive items and returns one result per item, so one task runs a whole chunk and
builds its env and controller once; the results come back in the order of ``items``, whatever order the tasks
finish in.  Nothing of the scheduling reaches the results: an episode depends on its seed only (controllers and
evaders are reset per episode), so a distributed run equals a serial one to the bit.

Ray workers must run the driver's code: every task is sent with ``PYTHONPATH`` set to the folder the driver imports
``pursuit_env``, ``baselines`` and ``train`` from, and with the driver's CPU pins (``OPENBLAS_CORETYPE``,
``NPY_DISABLE_CPU_FEATURES``; see docs/design.md, "Reproducible to the bit"), and each task returns a fingerprint of
the code it imported, which must equal the driver's.  Ray is optional (the ``rllib`` extra); without it every entry
point here raises ``RayUnavailable`` saying how to install it.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import hashlib
import importlib
import inspect
import math
import os
import re
import socket
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from pursuit_env.checks import integer

INSTALL_HINT = 'pip install "pursuit-env[rllib]" -c constraints.txt'
#: The packages whose code the workers must share with the driver (they sit in one folder: the repository root).
PACKAGES = ("pursuit_env", "baselines", "train")
CODE_ROOT = Path(__file__).resolve().parent.parent
#: What the fingerprint of the workers' code covers (caches, editor files and the like are left out).
CODE_SUFFIXES = (".py", ".npz", ".toml", ".json")
#: Environment variables that fix the bits of the linear algebra (docs/design.md); passed on to the workers as set.
CPU_PINS = ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")
#: Tasks per worker when the chunk size is left to ``map_chunks``: a few, so that a slow chunk does not leave the
#: other workers idle at the end, yet each task still runs several episodes on one env.
TASKS_PER_WORKER = 4
#: Seconds to wait for a TCP connection to a cluster's address before calling it unreachable.
CONNECT_TIMEOUT = 5.0
_ADDRESS = re.compile(r"(?:ray://)?(?P<host>\[[0-9a-fA-F:]+\]|[A-Za-z0-9_.-]+):(?P<port>\d{1,5})")


class RayUnavailable(ImportError):
    """Ray is not installed (it comes with the ``rllib`` extra)."""


def import_ray() -> Any:
    """The ``ray`` module, or ``RayUnavailable`` with the install command."""
    try:
        import ray
    except ImportError as exc:
        raise RayUnavailable(f"distributed runs need Ray, which is not installed: {INSTALL_HINT}") from exc
    return ray


def parse_address(address: str) -> tuple[str, int] | None:
    """``(host, port)`` of a cluster address, None for ``auto``; ValueError for anything else than ``auto``,
    ``HOST:PORT`` (a head's GCS, as ``ray start --head`` prints it) or ``ray://HOST:PORT`` (Ray Client)."""
    if address == "auto":
        return None
    match = _ADDRESS.fullmatch(address) if isinstance(address, str) else None
    if match is None or not 1 <= int(match["port"]) <= 65535:
        raise ValueError(f"address must be 'auto', 'HOST:PORT' or 'ray://HOST:PORT' with a port in 1..65535, got {address!r}")
    return match["host"].strip("[]"), int(match["port"])


def check_address(address: str) -> str:
    """``address`` if a Ray cluster may answer there (``auto``: the cluster started last on this machine).  For
    ``HOST:PORT`` a TCP connection is tried first, because ``ray.init`` retries an address where nothing listens
    for minutes."""
    parsed = parse_address(address)
    if parsed is None:
        return address
    host, port = parsed
    try:
        with socket.create_connection((host, port), timeout=CONNECT_TIMEOUT):
            pass
    except OSError as exc:
        raise ValueError(
            f"address {address!r}: no Ray cluster answers there ({exc.strerror or exc}); start one with "
            f"`ray start --head --port {port}` on {host}, or leave the address out to run Ray in this process"
        ) from None
    return address


def usable_cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


@contextlib.contextmanager
def session(address: str | None = None, workers: int | None = None) -> Iterator[int]:
    """Ray for the duration of the ``with`` block; yields how many tasks to run at once.

    Without ``address`` Ray starts in this process with ``workers`` CPUs (default: the usable cores) and stops at
    the end; with ``address`` it joins that cluster (``workers`` defaults to the cluster's CPUs) and leaves it at the
    end.  If Ray is already initialized (a caller's own ``ray.init``) it is used as it is and left running (and an
    ``address`` is refused: it could name another cluster).
    """
    ray = import_ray()
    if workers is not None:
        integer("workers", workers, low=1)
    if address is not None:
        check_address(address)
    if ray.is_initialized():
        if address is not None:
            raise ValueError(
                f"address {address!r}: Ray is already initialized in this process; leave the address out to use "
                "that Ray, or call ray.shutdown() first"
            )
        yield workers or _cluster_cpus(ray)
        return
    if address is None:
        ray.init(num_cpus=workers or usable_cores(), include_dashboard=False)
    else:
        try:
            ray.init(address=address)
        except (ConnectionError, ray.exceptions.RayError) as exc:
            raise ValueError(f"address {address!r}: could not join the Ray cluster: {exc}") from None
    try:
        yield workers or _cluster_cpus(ray)
    finally:
        ray.shutdown()


def _cluster_cpus(ray: Any) -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


@dataclasses.dataclass(frozen=True)
class RayOptions:
    """Where distributed episodes run: ``address`` None starts Ray in this process, else joins that cluster;
    ``workers`` tasks at once (default: every CPU there); ``chunk`` items per task (default ``chunk_size``)."""

    address: str | None = None
    workers: int | None = None
    chunk: int | None = None

    def __post_init__(self) -> None:
        if self.workers is not None:
            integer("workers", self.workers, low=1)
        if self.chunk is not None:
            integer("chunk", self.chunk, low=1)
        if self.address is not None:
            parse_address(self.address)

    def describe(self) -> str:
        """Where and how wide, for a benchmark's header: ``Ray (in this process, every CPU at once)``."""
        return f"Ray ({self.address or 'in this process'}, {self.workers or 'every CPU'} at once)"

    def map(
        self,
        function: Callable[[list], list],
        items: Sequence[Any],
        *,
        progress: str | None = None,
        on_result: Callable[[int, Any], None] | None = None,
    ) -> list:
        """``map_chunks`` in a ``session`` of these options; ``progress`` names a progress bar (on stderr)."""
        items = list(items)
        with session(self.address, self.workers) as workers:
            if progress is None:
                return map_chunks(function, items, workers=workers, chunk=self.chunk, on_result=on_result)
            from tqdm import tqdm

            with tqdm(total=len(items), desc=progress, unit="episode", file=sys.stderr) as bar:

                def done(index: int, result: Any) -> None:
                    bar.update(1)
                    if on_result is not None:
                        on_result(index, result)

                return map_chunks(function, items, workers=workers, chunk=self.chunk, on_result=done)


def add_arguments(parser: argparse.ArgumentParser, workers: str | None = "--ray-workers") -> None:
    """Add ``--ray`` and ``--address`` (and, unless ``workers`` is None, that option: tasks at once) to ``parser``;
    ``options(args.ray, args.address, ...)`` turns them into ``RayOptions``."""
    group = parser.add_argument_group(
        "distributed (Ray, the rllib extra)", "episodes as Ray tasks; the results equal a serial run's (timings aside)"
    )
    group.add_argument("--ray", action="store_true", help="run the episodes as Ray tasks (Ray in this process by default)")
    group.add_argument(
        "--address", default=None, help="with --ray, join this cluster (HOST:PORT of `ray start --head`, or auto)"
    )
    if workers is not None:
        group.add_argument(workers, type=_positive, default=None, help="with --ray, tasks at once (default: every CPU of Ray)")


def _positive(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        return integer("value", int(text), low=1)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None


def options(ray: bool, address: str | None = None, workers: int | None = None, chunk: int | None = None) -> RayOptions | None:
    """``RayOptions`` from the command line's ``--ray``, ``--address`` and workers (None without ``--ray``); an
    address without ``--ray`` is refused rather than ignored."""
    if not ray:
        if address is not None:
            raise ValueError("--address needs --ray")
        return None
    return RayOptions(address, workers, chunk)


def chunk_size(items: int, workers: int) -> int:
    """Items per task by default: ``TASKS_PER_WORKER`` tasks per worker, at least one item each."""
    return max(1, math.ceil(items / (TASKS_PER_WORKER * workers)))


def map_chunks(
    function: Callable[[list], list],
    items: Sequence[Any],
    *,
    workers: int,
    chunk: int | None = None,
    on_result: Callable[[int, Any], None] | None = None,
) -> list:
    """``function`` over consecutive chunks of ``items`` as Ray tasks (Ray must be initialized: see ``session``),
    flattened in the order of ``items``.

    :param function: takes a list of items, returns the list of their results (same length, same order); it and
        the items are pickled to the workers (a function of a script or of a module loaded by path is sent by value).
    :param workers: how many tasks run at once.
    :param chunk: items per task (default ``chunk_size``); the results do not depend on it.
    :param on_result: called in the driver as ``on_result(index, result)`` for every item of a finished chunk, in
        the order chunks finish (e.g. to keep each result on disk as soon as it exists).
    """
    ray = import_ray()
    items = list(items)
    integer("workers", workers, low=1)
    chunk = chunk_size(len(items), workers) if chunk is None else integer("chunk", chunk, low=1)
    if not items:
        return []
    _send_by_value(function)
    remote = ray.remote(num_cpus=1)(_run_chunk).options(runtime_env=worker_environment())
    starts = list(range(0, len(items), chunk))
    results: list[Any] = [None] * len(items)
    pending: dict[Any, int] = {}
    expected = code_fingerprint()
    while starts or pending:
        while starts and len(pending) < workers:
            start = starts.pop(0)
            pending[remote.remote(function, items[start : start + chunk])] = start
        (done,), _ = ray.wait(list(pending), num_returns=1)
        start = pending.pop(done)
        chunk_results, fingerprint, where = ray.get(done)
        if fingerprint != expected:
            raise RuntimeError(
                f"a Ray worker ({where}) runs other code than this driver (from {CODE_ROOT}): install the same "
                f"version of pursuit-env on every node, or run from the same checkout at the same path"
            )
        if len(chunk_results) != len(items[start : start + chunk]):
            raise RuntimeError(
                f"{_name(function)} returned {len(chunk_results)} results for a chunk of "
                f"{len(items[start : start + chunk])} items"
            )
        for offset, result in enumerate(chunk_results):
            results[start + offset] = result
            if on_result is not None:
                on_result(start + offset, result)
    return results


def _run_chunk(function: Callable[[list], list], chunk: list) -> tuple[list, str, str]:
    """The task: ``function(chunk)``, this worker's code fingerprint, and where the code came from."""
    import pursuit_env

    where = f"{socket.gethostname()}, pursuit_env from {Path(pursuit_env.__file__).resolve().parent.parent}"
    return list(function(chunk)), code_fingerprint(), where


def worker_environment() -> dict[str, Any]:
    """The runtime environment of every task: the driver's code first on ``PYTHONPATH`` and its CPU pins."""
    path = os.pathsep.join(filter(None, [str(CODE_ROOT), os.environ.get("PYTHONPATH")]))
    pins = {name: os.environ[name] for name in CPU_PINS if name in os.environ}
    return {"env_vars": {"PYTHONPATH": path, **pins}}


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 over the source and data files (``CODE_SUFFIXES``) of ``PACKAGES`` as imported here: their paths
    inside the packages and their contents."""
    digest = hashlib.sha256()
    for package in PACKAGES:
        folder = Path(importlib.import_module(package).__file__).resolve().parent
        files = (p for p in folder.rglob("*") if p.suffix in CODE_SUFFIXES and "__pycache__" not in p.parts)
        for path in sorted(p for p in files if p.is_file()):
            digest.update(f"{package}/{path.relative_to(folder).as_posix()}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _send_by_value(function: Callable) -> None:
    """Pickle ``function``'s module by value when the workers could not import it by name: code of this checkout
    outside ``PACKAGES`` (the benchmarks, loaded from a path; a test module).  A script run as ``__main__`` is sent
    by value anyway, and installed libraries are imported by name."""
    target = function.func if isinstance(function, functools.partial) else function
    module = inspect.getmodule(target)
    if module is None or module.__name__ == "__main__" or module.__name__.split(".")[0] in PACKAGES:
        return
    file = Path(getattr(module, "__file__", None) or "/").resolve()
    installed = {"site-packages", "dist-packages"} & set(file.parts)  # CODE_ROOT itself, for a non-editable install
    if file.is_relative_to(CODE_ROOT) and not installed:
        import_ray().cloudpickle.register_pickle_by_value(module)


def _name(function: Callable) -> str:
    target = function.func if isinstance(function, functools.partial) else function
    return getattr(target, "__qualname__", type(target).__name__)
