"""Test-session settings, applied before anything imports numpy."""

import os
import platform
import sys

os.environ.setdefault("MPLBACKEND", "Agg")
# the live pygame window (render_mode="human", pursuit-play) is drawn in memory: no display, no Xvfb
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")


def _x86_64_v3() -> bool:
    """Whether this is an x86-64 CPU with AVX2 and FMA (what the pinned code paths below need)."""
    if platform.machine() not in ("x86_64", "AMD64"):
        return False
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            flags = next((line.split() for line in cpuinfo if line.startswith("flags")), [])
    except OSError:
        return False
    return "avx2" in flags and "fma" in flags


# The reference hashes (test_reference_hash.py) fix the actions to the bit, and the linear algebra under them
# picks its code path by CPU: OpenBLAS (numpy's, scipy's and so Clarabel's LAPACK) its kernels, numpy its AVX-512
# loops.  Pinned to the AVX2 paths, every x86-64-v3 machine computes the same bits (numba's code, without
# fast-math, does not depend on the CPU); see docs/design.md, "Reproducible to the bit".
if _x86_64_v3():
    os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")
    os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")
    if "numpy" in sys.modules:  # too late for the pins: say so rather than record machine-dependent hashes
        raise RuntimeError("numpy was imported before tests/conftest.py: the CPU pins above would not apply")


import pytest  # noqa: E402  (after the CPU pins above, which must come before anything imports numpy)


@pytest.fixture(scope="session")
def ray_cluster():
    """A local two-node Ray cluster (a head and a worker node, one CPU each, started with ``ray start`` on their own
    ports and temporary folder; see ``tests/ray_cluster.py``), shared by the tests that join it through its
    ``address`` and stopped at the end of the session, also when a test fails."""
    from ray_cluster import LocalRayCluster

    with LocalRayCluster(cpus_per_node=1, workers=1) as cluster:
        yield cluster
