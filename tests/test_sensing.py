"""Sensing: hidden evaders leak nothing, visibility modes, and the batched geometry against shapely."""

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

import pursuit_env
from pursuit_env import Scenario
from pursuit_env.geometry import ZoneMap, ray_directions

U_ZONE = [[0.0, -1.0], [1.5, -1.0], [1.5, 1.0], [1.0, 1.0], [1.0, -0.5], [0.5, -0.5], [0.5, 1.0], [0.0, 1.0]]
L_ZONE = [[-2.0, 0.2], [-0.8, 0.2], [-0.8, 0.6], [-1.5, 0.6], [-1.5, 1.6], [-2.0, 1.6]]


class Scripted:
    """Drive east into the U zone's left arm, then a world-specific direction inside it."""

    def __init__(self, inside_direction):
        self.inside_direction = np.asarray(inside_direction, dtype=float)
        self.k = 0

    def __call__(self, obs):
        self.k += 1
        if self.k <= 12:
            return np.array([1.0, 0.0])
        return self.inside_direction if self.k <= 32 else np.zeros(2)


@pytest.mark.parametrize("visibility", ["zones", "line_of_sight"])
@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_hidden_evader_position_never_reaches_pursuer_observations(visibility, noise):
    scenario = Scenario(
        arena=(-2.5, -2.0, 3.0, 2.0),
        zones=[U_ZONE, L_ZONE],
        evader_spawn=(-0.2, 0.0),
        pursuer_spawns=[(-1.0, -1.5), (2.2, 1.5), (2.2, -1.5)],
        visibility=visibility,
        observation_noise=noise,
        uncertainty="time_varying",
    )
    envs = [pursuit_env.parallel_env(scenario, evader_policy=Scripted(d)) for d in ([0.0, 1.0], [0.0, -1.0])]
    obs = [e.reset(seed=3)[0] for e in envs]
    rng = np.random.default_rng(0)
    hidden_steps = 0
    for step in range(60):
        actions = {a: rng.uniform(-1, 1, 3) for a in envs[0].agents}
        obs = [e.step(actions)[0] for e in envs]
        truths = [e.unwrapped.ground_truth() for e in envs]
        if truths[0]["evader_hidden"]:
            assert truths[1]["evader_hidden"]
            hidden_steps += 1
            for agent in obs[0]:
                assert obs[0][agent].tobytes() == obs[1][agent].tobytes(), (step, agent)
            fields = envs[0].unwrapped.observation_layout("pursuer_0").split(obs[0]["pursuer_0"])
            assert fields["evader_visible"][0] == 0.0
            assert fields["reachable_radius"][0] == pytest.approx(
                scenario.evader_speed * fields["time_since_seen"][0], rel=1e-6
            )
    assert hidden_steps >= 40
    assert np.linalg.norm(truths[0]["evader_position"] - truths[1]["evader_position"]) > 0.5  # they really diverged
    entry = truths[0]["entry_point"]
    assert entry is not None and not envs[0].unwrapped.sim.zones.inside(entry if noise == 0 else np.array([-9.0, -9.0]))


def test_time_since_seen_and_entry_point_while_hidden():
    scenario = Scenario(zones=[U_ZONE], evader_spawn=(-0.2, 0.0), pursuer_spawns=[(-1.0, -1.5), (2.2, 1.5), (-2.2, 1.5)])
    env = pursuit_env.parallel_env(scenario, evader_policy=Scripted([0.0, 0.0]))
    env.reset(seed=0)
    layout = env.unwrapped.observation_layout("pursuer_2")
    seen_before = None
    for _ in range(30):
        obs, *_ = env.step({a: np.zeros(3) for a in env.agents})
        f = layout.split(obs["pursuer_2"])
        truth = env.unwrapped.ground_truth()
        if truth["evader_hidden"]:
            entry = f["evader_relative"] + f["own_state"][:2]
            if seen_before is None:
                seen_before = entry
                assert f["time_since_seen"][0] == pytest.approx(0.1)
            np.testing.assert_allclose(entry, seen_before, atol=1e-6)  # the entry point does not move
            assert entry[0] <= 1e-6 and truth["evader_position"][0] > 0.0  # last seen outside, now inside
        else:
            assert f["time_since_seen"][0] == 0.0 and f["evader_visible"][0] == 1.0
    assert seen_before is not None


def test_line_of_sight_hides_an_evader_behind_a_zone():
    wall = [[-0.2, -1.5], [0.2, -1.5], [0.2, 1.5], [-0.2, 1.5]]
    base = dict(zones=[wall], evader_spawn=(1.0, 0.0), pursuer_spawns=[(-1.0, 0.0), (-1.0, 0.5), (-2.0, -0.5)])
    for visibility, expected in [("zones", True), ("line_of_sight", False)]:
        env = pursuit_env.parallel_env(Scenario(visibility=visibility, **base), evader_policy=lambda o: np.zeros(2))
        env.reset(seed=0)
        _, _, _, _, info = env.step({a: np.zeros(3) for a in env.agents})
        assert info["pursuer_0"]["evader_visible"] is expected


POLYS = [Polygon(U_ZONE), Polygon(L_ZONE)]


def test_nearest_boundary_matches_shapely():
    zones = ZoneMap(POLYS, sensor_range=20.0)
    rng = np.random.default_rng(0)
    points = rng.uniform((-2.5, -2.0), (2.5, 2.0), size=(400, 2))
    vector, distance = zones.nearest_boundary(points)
    boundary = shapely.union_all(POLYS).boundary
    expected = np.array([boundary.distance(Point(p)) for p in points])
    inside = np.array([any(poly.covers(Point(p)) for poly in POLYS) for p in points])
    np.testing.assert_allclose(np.abs(distance), expected, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(vector, axis=1), expected, atol=1e-9)
    assert np.array_equal(distance < 0, inside & (expected > 0))
    targets = points + vector
    assert np.allclose([boundary.distance(Point(t)) for t in targets], 0.0, atol=1e-9)
    assert np.array_equal(zones.inside(points), inside)
    assert np.array_equal(zones.zone_index(points) >= 0, inside)


def test_ray_ranges_match_shapely():
    zones = ZoneMap(POLYS, sensor_range=6.0)
    dirs = ray_directions(12)
    rng = np.random.default_rng(1)
    points = rng.uniform((-2.5, -2.0), (2.5, 2.0), size=(60, 2))
    ranges = zones.ray_ranges(points, dirs)
    boundary = shapely.union_all(POLYS).boundary
    for p, row in zip(points, ranges, strict=True):
        for d, r in zip(dirs, row, strict=True):
            hit = LineString([p, p + 6.0 * d]).intersection(boundary)
            expected = 6.0 if hit.is_empty else min(Point(p).distance(g) for g in getattr(hit, "geoms", [hit]))
            assert r == pytest.approx(expected, abs=1e-9)


def test_segment_clear_matches_shapely():
    zones = ZoneMap(POLYS, sensor_range=6.0)
    rng = np.random.default_rng(2)
    p = rng.uniform((-2.5, -2.0), (2.5, 2.0), size=(500, 2))
    q = rng.uniform((-2.5, -2.0), (2.5, 2.0), size=(500, 2))
    union = shapely.union_all(POLYS)
    expected = np.array([not LineString([a, b]).intersects(union) for a, b in zip(p, q, strict=True)])
    assert np.array_equal(zones.segment_clear(p, q), expected)
    assert np.array_equal(zones.segment_clear(p, q), zones.segment_clear(q, p))  # symmetric
