"""A world's numbers do not depend on the batch.

``Simulation`` steps and observes every world count through the same compiled kernels (``pursuit_env.kernels``),
and ``ZoneMap`` answers any number of points at once.  A world's episode must not depend on how many worlds were
stepped beside it or how many points were queried together.
"""

from __future__ import annotations

import numpy as np
import pytest

import pursuit_env
from pursuit_env.geometry import ray_directions
from pursuit_env.simulator import Simulation


@pytest.mark.parametrize(
    ("name", "overrides"),
    [
        ("paper", {}),
        ("urban", {"uncertainty": "worst", "visibility": "line_of_sight"}),
        ("two_zones", {"uncertainty": "time_varying", "terminate_on_violation": True}),
        ("open", {"n_pursuers": 1, "n_rays": 0}),
        ("paper", {"observation_noise": 0.05, "disturbance": 0.05}),
    ],
)
def test_one_world_matches_world_zero_of_many(name, overrides):
    scenario = pursuit_env.load_scenario(name).replace(**overrides)
    many, one = Simulation(scenario, n_worlds=12), Simulation(scenario, n_worlds=1)
    seeds = list(range(40, 52))
    many.reset(seeds=seeds)
    one.reset(seeds=seeds[:1])
    rng = np.random.default_rng(0)
    for _ in range(150):
        pursuers = rng.uniform(-1.3, 1.3, (12, scenario.n_pursuers, 3))
        evaders = rng.uniform(-1.5, 1.5, (12, 2))
        a, b = many.step(pursuers, evaders), one.step(pursuers[:1], evaders[:1])
        for field in ("reward", "captured", "terminated", "truncated", "inside", "evader_visible", "min_distance"):
            x, y = getattr(a, field)[:1], getattr(b, field)
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), field
        for x, y in zip(many.observe(), one.observe(), strict=True):
            assert x.dtype == y.dtype and x[:1].tobytes() == y.tobytes()
        assert many.state()[:1].tobytes() == one.state().tobytes()
        if a.terminated[0] or a.truncated[0]:
            many.reset(worlds=[0])
            one.reset()


def test_ray_ranges_do_not_depend_on_the_batch():
    zones = Simulation(pursuit_env.load_scenario("urban")).zones
    points = np.random.default_rng(1).uniform(-1.0, 11.0, (3000, 2))
    directions = ray_directions(8)
    together = zones.ray_ranges(points, directions)
    alone = np.concatenate([zones.ray_ranges(p[None], directions) for p in points[:200]])
    assert together.shape == (3000, 8) and together.flags.c_contiguous
    assert together[:200].tobytes() == alone.tobytes()
    vector, distance = zones.nearest_boundary(points)
    one_vector, one_distance = zones.nearest_boundary(points[7])
    assert one_vector.shape == (2,) and one_distance.shape == ()
    assert vector[7].tobytes() == one_vector.tobytes() and distance[7].tobytes() == one_distance.tobytes()


def test_zone_kernels_give_the_bits_of_the_plain_numpy_formulas():
    """The kernels spell out the same floating-point operations as these array formulas (pursuit_env.kernels)."""
    zones = Simulation(pursuit_env.load_scenario("urban")).zones
    points = np.random.default_rng(3).uniform(-1.0, 11.0, (500, 2))
    directions = ray_directions(8)
    a, e, u = zones.edge_start, zones.edge_vec, zones.edge_vec / zones.edge_len2[:, None]
    rx, ry = a[None, :, 0] - points[:, None, 0], a[None, :, 1] - points[:, None, 1]  # (P, E)
    t = rx * u[:, 0]
    t += ry * u[:, 1]
    t = np.minimum(np.maximum(-t, 0.0), 1.0)
    vx, vy = t * e[:, 0] + rx, t * e[:, 1] + ry
    d2 = vx * vx
    d2 += vy * vy
    best = np.argmin(d2, axis=1)
    rows = np.arange(len(points))
    inside = zones.inside(points)
    distance = np.clip(np.where(inside, -1.0, 1.0) * np.sqrt(d2[rows, best]), -zones.sensor_range, zones.sensor_range)
    vector, signed = zones.nearest_boundary(points)
    assert vector.tobytes() == np.stack([vx[rows, best], vy[rows, best]], axis=1).tobytes()
    assert signed.tobytes() == distance.tobytes()
    inverse = zones.ray_inverse(directions)  # (K, E)
    s = (rx[:, None] * e[:, 1] - ry[:, None] * e[:, 0]) * inverse  # (P, K, E)
    along = (rx[:, None] * directions[None, :, 1, None] - ry[:, None] * directions[None, :, 0, None]) * inverse
    hit = (s >= 0) & (along >= 0) & (along <= 1)
    expected = np.min(np.where(hit, s, zones.sensor_range), axis=2, initial=zones.sensor_range)
    assert zones.ray_ranges(points, directions).tobytes() == expected.tobytes()


def test_kernels_compile_without_a_writable_cache():
    """Where numba finds no place for its disk cache (here: only a locator that never applies), the kernels are
    compiled per process and the env still steps; normally they are cached."""
    import os
    import subprocess
    import sys

    from pursuit_env import kernels

    assert type(kernels.observe._cache).__name__ == "FunctionCache"
    script = (
        "import numpy as np, pursuit_env, pursuit_env.kernels as k\n"
        "env = pursuit_env.parallel_env('paper'); env.reset(seed=0)\n"
        "obs = env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})[0]\n"
        "print(type(k.observe._cache).__name__, len(obs))\n"
    )
    environment = {**os.environ, "NUMBA_CACHE_LOCATOR_CLASSES": "numba.core.caching.IPythonCacheLocator"}
    done = subprocess.run([sys.executable, "-c", script], env=environment, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["NullCache", "4"]
