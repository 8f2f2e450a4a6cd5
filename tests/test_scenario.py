"""Scenario loading, defaults and validation (every bad input names its field)."""

import re

import numpy as np
import pytest

import pursuit_env
from pursuit_env import Scenario, load_scenario
from pursuit_env.scenario import field_names

L_ZONE = [[0.0, 0.0], [1.2, 0.0], [1.2, 0.4], [0.4, 0.4], [0.4, 1.0], [0.0, 1.0]]


def test_builtins_load_and_match_the_paper():
    assert set(pursuit_env.scenario_names()) == {"paper", "open", "two_zones", "urban", "paper_escape", "urban_escape"}
    paper = load_scenario("paper")
    xmin, ymin, xmax, ymax = paper.arena
    assert (xmax - xmin, ymax - ymin) == (5.0, 4.0)
    assert len(paper.zones) == 1 and not paper.polygons[0].convex_hull.equals(paper.polygons[0])  # non-convex
    np.testing.assert_allclose(paper.altitudes, [0.8, 1.0, 1.2])
    assert (paper.evader_speed, paper.dt, paper.capture_radius) == (0.25, 0.1, 0.1)
    assert load_scenario("open").zones == ()
    assert len(load_scenario("two_zones").zones) == 2 and len(load_scenario("urban").zones) >= 4
    assert load_scenario(paper) is paper


def test_toml_round_trip_and_defaults(tmp_path):
    path = tmp_path / "corridor.toml"
    path.write_text(
        "arena = [0.0, 0.0, 6.0, 3.0]\nzones = [[[2, 0.5], [4, 0.5], [4, 2.5], [3.5, 2.5], [3.5, 1], [2, 1]]]\n"
        "evader_speed = 0.3\nn_pursuers = 5\n"
    )
    s = load_scenario(str(path))
    assert s.name == "corridor" and s.evader_speed == 0.3 and s.n_pursuers == 5
    assert s.dt == Scenario().dt and s.capture_radius == Scenario().capture_radius
    np.testing.assert_allclose(s.altitudes, np.linspace(0.8, 1.2, 5))
    env = pursuit_env.parallel_env(path)
    obs, _ = env.reset(seed=0)
    assert len(obs) == 6
    again = Scenario.from_dict(s.to_dict())
    assert again == s


@pytest.mark.parametrize("n", [1, 2, 7])
def test_defaults_work_for_any_arena_and_team_size(n):
    s = Scenario(
        arena=(10.0, -3.0, 13.0, 9.0), zones=[[[11, 0], [12, 0], [12, 5], [11.5, 5], [11.5, 1], [11, 1]]], n_pursuers=n
    )
    assert len(set(s.altitudes.tolist())) == n
    env = pursuit_env.parallel_env(s, evader_policy="hide")
    for seed in range(10):
        env.reset(seed=seed)
        truth = env.unwrapped.ground_truth()
        p = truth["pursuer_states"][:, :2]
        assert np.all((p >= (10, -3)) & (p <= (13, 9)))
        assert not env.unwrapped.sim.zones.inside(p).any() and not truth["evader_hidden"]
        assert np.all(np.linalg.norm(p - truth["evader_position"], axis=1) >= s.min_spawn_distance)
        assert np.all(env.unwrapped.sim.zones.nearest_boundary(p)[1] >= s.spawn_clearance)


BAD = [
    ({"zones": [[[0, 0], [1, 1], [1, 0], [0, 1]]]}, "zones\\[0\\].*simple"),  # bow tie
    ({"zones": [[[0, 0], [1, 0]]]}, "zones\\[0\\].*at least 3"),
    ({"zones": [[[0, 0], [0, 0], [0, 0]]]}, "zones\\[0\\]"),
    ({"zones": [[[2, 0], [3, 0], [3, 1]]]}, "zones\\[0\\].*inside arena"),
    ({"zones": [L_ZONE, [[1.0, 0.2], [2.0, 0.2], [2.0, 1.0]]]}, "zones\\[1\\] and zones\\[0\\]"),
    ({"zones": [L_ZONE], "pursuer_spawns": [[0.1, 0.1], [2, 1], [-2, 1]]}, "pursuer_spawns\\[0\\].*inside zones\\[0\\]"),
    ({"zones": [L_ZONE], "evader_spawn": [0.2, 0.8]}, "evader_spawn.*inside zones"),
    ({"pursuer_spawns": [[0, 0]]}, "pursuer_spawns must have n_pursuers=3"),
    ({"evader_spawn": [9, 0]}, "evader_spawn.*inside arena"),
    ({"n_pursuers": 0}, "n_pursuers"),
    ({"n_pursuers": 2.5}, "n_pursuers"),
    ({"evader_speed": 0}, "evader_speed must be > 0"),
    ({"evader_speed": -1}, "evader_speed"),
    ({"dt": 0.0}, "dt must be > 0"),
    ({"dt": float("inf")}, "dt must be finite"),
    ({"capture_radius": -0.1}, "capture_radius"),
    ({"max_steps": 0}, "max_steps"),
    ({"arena": [0, 0, -1, 1]}, "arena"),
    ({"arena": [0, 0, 1]}, "arena"),
    ({"uncertainty": "bogus"}, "uncertainty must be one of"),
    ({"uncertainty_b": 1.5}, "uncertainty_b"),
    ({"visibility": "xray"}, "visibility must be one of"),
    ({"max_tilt": 2.0}, "max_tilt"),
    ({"max_thrust_deviation": 1.0}, "max_thrust_deviation"),
    ({"pursuer_altitudes": [1.0, 1.0, 1.2]}, "pursuer_altitudes must be distinct"),
    ({"pursuer_altitudes": [1.0, 1.1]}, "pursuer_altitudes must have"),
    ({"pursuer_altitudes": [-1.0, 1.0, 1.2]}, "pursuer_altitudes"),
    ({"n_rays": -1}, "n_rays"),
    ({"observation_noise": -0.1}, "observation_noise"),
    ({"terminate_on_violation": "yes"}, "terminate_on_violation"),
    ({"pursuer_spawn_region": [-9, -9, 0, 0]}, "pursuer_spawn_region.*inside arena"),
]


@pytest.mark.parametrize(("fields", "message"), BAD, ids=[m.split(" ")[0].strip("\\[0") for _, m in BAD])
def test_bad_scenarios_raise_value_error_naming_the_field(fields, message):
    with pytest.raises(ValueError, match=message):
        Scenario(**fields)


def test_unknown_keys_are_rejected(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("evader_sped = 0.3\n")
    with pytest.raises(ValueError, match="unknown scenario key.*evader_sped"):
        load_scenario(path)
    with pytest.raises(ValueError, match="unknown scenario field.*bogus"):
        pursuit_env.parallel_env("paper", bogus=1)
    (tmp_path / "broken.toml").write_text("arena = [0, 0,\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_scenario(tmp_path / "broken.toml")
    with pytest.raises(ValueError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="scenario must be one of"):
        load_scenario("papr")


def test_crowded_spawn_region_fails_loudly_at_reset():
    s = Scenario(zones=[[[-2.5, -2.0], [2.5, -2.0], [2.5, 1.9], [-2.5, 1.9]]])
    with pytest.raises(ValueError, match="spawn_clearance"):
        pursuit_env.parallel_env(s).reset(seed=0)


def test_bad_actions_and_call_order():
    env = pursuit_env.parallel_env("paper")
    with pytest.raises(RuntimeError, match="before reset"):
        env.step({})
    env.reset(seed=0)
    good = {a: np.zeros(env.action_space(a).shape) for a in env.agents}
    for agent, bad, msg in [
        ("pursuer_1", np.zeros(2), "pursuer_1.*shape \\(3,\\)"),
        ("evader_0", np.array([np.nan, 0.0]), "evader_0.*finite"),
        ("pursuer_0", np.array([np.inf, 0, 0]), "pursuer_0.*finite"),
        ("pursuer_2", "up", "pursuer_2"),
    ]:
        with pytest.raises(ValueError, match=msg):
            env.step({**good, agent: bad})
    with pytest.raises(ValueError, match="pursuer_9.*not live"):
        env.step({**good, "pursuer_9": np.zeros(3)})
    with pytest.raises(ValueError, match="no action for live agent 'pursuer_0'"):
        env.step({k: v for k, v in good.items() if k != "pursuer_0"})
    with pytest.raises(ValueError, match="render_mode"):
        pursuit_env.parallel_env(render_mode="ascii")
    with pytest.raises(ValueError, match="evader_policy must be one of"):
        pursuit_env.parallel_env(evader_policy="teleport")
    hidden = pursuit_env.parallel_env("paper", evader_policy="hide")
    hidden.reset(seed=0)
    with pytest.raises(ValueError, match="'evader_0'.*not live"):
        hidden.step({**{a: np.zeros(3) for a in hidden.agents}, "evader_0": np.zeros(2)})
    broken = pursuit_env.parallel_env("paper", evader_policy=lambda obs: np.array([np.nan, 1.0]))
    broken.reset(seed=0)
    with pytest.raises(ValueError, match="evader_policy for agent 'evader_0' must be finite"):
        broken.step({a: np.zeros(3) for a in broken.agents})


def test_every_default_says_where_it_comes_from():
    """The Scenario docstring's table has a row per field whose source is the paper, physics, the literature or ours."""
    doc = Scenario.__doc__.splitlines()
    rule = next(i for i, line in enumerate(doc) if line.strip().startswith("===="))
    starts = [m.start() for m in re.finditer(r"=+", doc[rule])]
    sources = {}
    for line in doc[rule + 3 :]:
        if line.strip().startswith("===="):
            break
        field = line[starts[0] : starts[1]].strip()
        if field:
            sources[field] = line[starts[3] :].strip()
    assert list(sources) == field_names()
    for field, source in sources.items():
        assert source.split(":")[0].split(" ")[0].rstrip(",;") in ("paper", "ours", "physics", "literature"), (field, source)
