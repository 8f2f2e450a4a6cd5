"""Property tests with hypothesis on random valid non-convex maps and placements."""

import numpy as np
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import Point, Polygon

import pursuit_env
from baselines.area_coverage import centroidal_voronoi, project_to_boundary, reachable_set
from baselines.planner import Planner
from baselines.zone_queries import line_of_sight
from pursuit_env.scenarios import random_scenario

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
map_seeds = st.integers(0, 10_000)
coords = st.tuples(st.floats(-2.4, 2.4), st.floats(-1.9, 1.9))


@SETTINGS
@given(map_seeds, st.integers(1, 4))
def test_random_maps_are_valid_disjoint_and_reproducible(seed, n_zones):
    s = random_scenario(seed, n_zones)
    assert len(s.polygons) == n_zones
    for i, a in enumerate(s.polygons):
        assert a.is_valid and a.area > 0
        for b in s.polygons[:i]:
            assert a.distance(b) >= 0.6 - 1e-6
    assert s == random_scenario(seed, n_zones)  # the same seed, the same map


@SETTINGS
@given(map_seeds, st.integers(0, 2**31 - 1), st.sampled_from([None, "random", "flee", "hide", "waypoints"]))
def test_observations_stay_in_their_spaces_and_the_evader_within_its_speed(map_seed, episode_seed, policy):
    env = pursuit_env.parallel_env(
        random_scenario(map_seed), evader_policy=policy, max_steps=40, visibility="line_of_sight", observation_noise=0.03
    )
    obs, _ = env.reset(seed=episode_seed)
    s = env.unwrapped.scenario
    previous = env.unwrapped.ground_truth()["evader_position"]
    rng = np.random.default_rng(episode_seed)
    while True:
        for agent, o in obs.items():
            assert env.observation_space(agent).contains(o)
        if not env.agents:
            break
        obs, *_ = env.step({a: rng.uniform(-2, 2, env.action_space(a).shape) for a in env.agents})
        now = env.unwrapped.ground_truth()["evader_position"]
        assert np.linalg.norm(now - previous) <= s.evader_speed * s.dt * (1 + 1e-12)
        previous = now


@SETTINGS
@given(map_seeds, coords, coords)
def test_line_of_sight_is_symmetric(seed, p, q):
    zones = list(random_scenario(seed).polygons)
    assert line_of_sight(np.array(p), np.array(q), zones) == line_of_sight(np.array(q), np.array(p), zones)


@SETTINGS
@given(map_seeds, st.lists(coords, min_size=1, max_size=6))
def test_projected_points_lie_on_the_boundary_or_stay_outside(seed, points):
    zone = random_scenario(seed, 1).polygons[0]
    pts = np.array(points)
    out = project_to_boundary(zone, pts)
    for before, after in zip(pts, out, strict=True):
        if zone.contains(Point(before)):
            assert zone.exterior.distance(Point(after)) < 1e-9
        else:
            np.testing.assert_array_equal(before, after)


def test_random_zones_are_mostly_non_convex():
    zones = [z for seed in range(100) for z in random_scenario(seed).polygons]
    non_convex = sum(not z.convex_hull.equals(z) for z in zones)
    assert non_convex >= 0.8 * len(zones)


@SETTINGS
@given(map_seeds, st.floats(0.2, 3.0), st.integers(2, 5))
def test_lloyd_centroids_lie_in_their_cells_convex_hulls(seed, elapsed, n):
    """The paper's centroids C_Vi need not lie in a non-convex region (a U-shaped cell's centroid can sit in its
    gap); what always holds is that each lies in its cell's convex hull, and the cells tile the region."""
    zone = random_scenario(seed, 1).polygons[0]
    entry = np.array(zone.exterior.coords[0])
    region = reachable_set(zone, entry, 0.25, elapsed)
    if region.is_empty or region.area < 1e-4:
        return
    rng = np.random.default_rng(seed)
    centroids, cells = centroidal_voronoi(region, entry + rng.normal(0, 0.05, (n, 2)), max_iter=60, tol=1e-3)
    assert abs(sum(c.area for c in cells) - region.area) <= 1e-6 * max(region.area, 1.0)
    for c, cell in zip(centroids, cells, strict=True):
        if not cell.is_empty:
            assert cell.convex_hull.buffer(1e-6).contains(Point(c))


def test_a_centroid_can_leave_a_non_convex_region():
    """Why the property above is stated on convex hulls: a U whose centroid lies in its gap."""
    u = Polygon([(0, 0), (3, 0), (3, 2), (2, 2), (2, 0.5), (1, 0.5), (1, 2), (0, 2)])
    centroids, _ = centroidal_voronoi(u, np.array([[1.5, 1.0]]), max_iter=5)
    assert not u.contains(Point(centroids[0]))


@SETTINGS
@given(map_seeds, coords, coords)
def test_planner_target_is_free_and_visible_on_random_maps(seed, p, e):
    zones = list(random_scenario(seed).polygons)
    pursuer = np.array(p)
    if shapely.union_all(zones).distance(Point(pursuer)) < 0.2:
        return
    result = Planner(zones).plan(pursuer, np.array(e))
    assert not any(z.intersects(Point(result.target)) for z in zones)
    assert line_of_sight(pursuer, result.target, zones)
