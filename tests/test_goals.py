"""Reach-avoid goals: validation, escape and its reward, the goal observations, determinism and VecEnv identity with
goals, the goal-seeking evaders, and the escape metrics of pursuit-eval and the league."""

import json
import warnings

import numpy as np
import pytest
import shapely
from pettingzoo.test import parallel_api_test

import pursuit_env
from pursuit_env import Scenario
from pursuit_env.observations import evader_layout, pursuer_layout
from pursuit_env.scenario import is_disc
from train import cli, evaluate
from train.views import EvaderEnv, EvaderVecEnv, SharedPursuersVecEnv

L_ZONE = [[-0.9, -0.7], [0.9, -0.7], [0.9, 0.0], [0.1, 0.0], [0.1, 0.8], [-0.9, 0.8]]
SQUARE = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]
LEFT_EXIT = [[-2.5, -0.3], [-2.3, -0.3], [-2.3, 0.3], [-2.5, 0.3]]
FAR_PURSUERS = [[2.2, -1.8], [2.2, 1.8], [1.6, -1.8]]

BAD_GOALS = [
    ({"evader_goals": [[0.0, 1.5, 0.0]]}, r"evader_goals\[0\]: a disc \[x, y, r\] must have r > 0"),
    ({"evader_goals": [[0.0, 1.5, -0.2]]}, r"evader_goals\[0\]: a disc .* r > 0"),
    ({"evader_goals": [[2.4, 0.0, 0.3]]}, r"evader_goals\[0\]: the disc .* inside arena"),
    ({"evader_goals": [LEFT_EXIT, [[2.3, 0.0], [2.6, 0.0], [2.6, 0.5]]]}, r"evader_goals\[1\] must lie inside arena"),
    ({"evader_goals": [[]]}, r"evader_goals\[0\] must have at least 3 vertices"),
    ({"evader_goals": [[[0.0, 1.5], [1.0, 1.5]]]}, r"evader_goals\[0\] must have at least 3 vertices"),
    ({"evader_goals": [[[0.0, 1.5], [1.0, 1.5], [2.0, 1.5]]]}, r"evader_goals\[0\] is not a simple polygon"),
    ({"evader_goals": [[[0, 1], [1, 2], [1, 1], [0, 2]]]}, r"evader_goals\[0\] is not a simple polygon"),
    ({"evader_goals": [[1.0, 1.5]]}, r"evader_goals\[0\] must be a disc \[x, y, r\] or a polygon"),
    ({"evader_goals": [[1.0, 1.5, 0.2, 0.1]]}, r"evader_goals\[0\] must be a disc"),
    ({"evader_goals": [[1.0, [1.5, 0.2], 0.1]]}, r"evader_goals\[0\] must be a disc"),
    ({"evader_goals": [[1.0, 1.5, float("nan")]]}, r"evader_goals\[0\]\[2\] must be finite"),
    ({"evader_goals": [5]}, r"evader_goals\[0\] must be a list"),
    ({"evader_goals": "exit"}, r"evader_goals must be a list"),
    ({"zones": [L_ZONE], "evader_goals": [LEFT_EXIT, [0.0, 0.9, 0.2]]}, r"evader_goals\[1\] overlaps or touches zones\[0\]"),
    ({"zones": [SQUARE], "evader_goals": [[1.5, 0.5, 0.5]]}, r"evader_goals\[0\] overlaps or touches zones\[0\]"),  # tangent
    ({"zones": [L_ZONE], "evader_goals": [[[-0.5, 0.5], [-0.4, 0.5], [-0.4, 0.6]]]}, r"\[0\] overlaps .*zones\[0\]"),
    (
        {"evader_goals": [LEFT_EXIT], "evader_spawn_region": [-2.5, -2.0, -1.0, 0.0]},
        r"evader_goals\[0\] overlaps evader_spawn",
    ),
    ({"evader_goals": [LEFT_EXIT], "pursuer_spawn_region": [-2.4, 0.2, 0, 2]}, r"evader_goals\[0\] overlaps pursuer_spawn"),
    ({"evader_goals": [[1.0, 1.0, 0.3]], "evader_spawn": [1.2, 1.1]}, r"evader_goals\[0\] contains evader_spawn"),
    (
        {"evader_goals": [LEFT_EXIT], "pursuer_spawns": [[0, 1.5], [-2.4, 0], [1, 1]]},
        r"evader_goals\[0\] contains pursuer_spawns\[1\]",
    ),
    ({"escape_reward": -1.0}, r"escape_reward must be"),
]


@pytest.mark.parametrize(("fields", "message"), BAD_GOALS, ids=[m for _, m in BAD_GOALS])
def test_bad_goals_raise_value_error_naming_the_goal(fields, message):
    with pytest.raises(ValueError, match=message):
        Scenario(**fields)


def test_goals_round_trip_through_toml(tmp_path):
    path = tmp_path / "exits.toml"
    path.write_text("evader_goals = [[[-2.5, -0.3], [-2.3, -0.3], [-2.3, 0.3], [-2.5, 0.3]], [1.8, 1.2, 0.25]]\n")
    s = pursuit_env.load_scenario(path)
    assert s.evader_goals == (tuple(map(tuple, LEFT_EXIT)), (1.8, 1.2, 0.25))
    assert Scenario.from_dict(s.to_dict()) == s


def test_built_ins_and_random_maps_with_goals():
    paper, escape = pursuit_env.load_scenario("paper"), pursuit_env.load_scenario("paper_escape")
    assert escape.zones == paper.zones and escape.arena == paper.arena and len(escape.evader_goals) == 2
    xs = sorted(region.centroid.x for region in escape.goal_regions)
    assert xs[0] < paper.arena[0] + 0.2 and xs[1] > paper.arena[2] - 0.2  # on the left and right walls
    urban = pursuit_env.load_scenario("urban_escape")
    assert urban.zones == pursuit_env.load_scenario("urban").zones and len(urban.evader_goals) == 3
    plain, with_goals = pursuit_env.load_scenario("random:4:3"), pursuit_env.load_scenario("random:4:3:2")
    assert with_goals.zones == plain.zones and len(with_goals.evader_goals) == 2 and not plain.evader_goals
    arena = shapely.box(*with_goals.arena).exterior
    for region in with_goals.goal_regions:
        assert region.intersection(arena).length > 0.5  # an exit along a wall
    with pytest.raises(ValueError, match="n_goals"):
        pursuit_env.scenarios.random_scenario(4, n_goals=-1)
    with pytest.raises(ValueError, match="could not place 40 goals"):
        pursuit_env.scenarios.random_scenario(4, n_goals=40)


def _walk(scenario, action, steps=200, seed=0):
    """Step with every pursuer still and a fixed evader action until the episode ends; the last step's results."""
    env = pursuit_env.parallel_env(scenario, uncertainty="nominal")
    env.reset(seed=seed)
    for _ in range(steps):
        result = env.step({a: (np.asarray(action, float) if a == "evader_0" else np.zeros(3)) for a in env.agents})
        info = result[4]["pursuer_0"]
        if env.agents:
            assert not info["escaped"] and not info["captured"]
        else:
            return env, result
    raise AssertionError("the episode did not end")


@pytest.mark.parametrize("goal", [LEFT_EXIT, [-2.1, 0.0, 0.15]], ids=["strip", "disc"])
def test_escape_terminates_everyone_with_the_escape_reward(goal):
    s = Scenario(
        zones=[L_ZONE], evader_goals=[goal, [1.8, 1.2, 0.25]], pursuer_spawns=FAR_PURSUERS, evader_spawn=[-1.5, 0.0],
        escape_reward=7.5,
    )  # fmt: skip
    env, (_, rewards, terms, truncs, infos) = _walk(s, [-1.0, 0.0])
    truth = env.unwrapped.ground_truth()
    assert all(terms.values()) and not any(truncs.values())
    assert all(i["escaped"] and not i["captured"] for i in infos.values())
    assert env.unwrapped.sim.goals.reached(truth["evader_position"])
    d = np.min(np.linalg.norm(truth["pursuer_states"][:, :2] - truth["evader_position"], axis=1))
    expected = -7.5 - s.distance_weight * s.dt * d
    assert rewards["pursuer_0"] == pytest.approx(expected) and rewards["evader_0"] == -rewards["pursuer_0"]


def test_capture_wins_a_step_with_capture_and_escape():
    s = Scenario(evader_goals=[LEFT_EXIT], pursuer_spawns=[[-2.25, 0.0], *FAR_PURSUERS[1:]], evader_spawn=[-2.29, 0.0])
    env, (_, rewards, terms, _, infos) = _walk(s, [-1.0, 0.0], steps=1)
    assert env.unwrapped.sim.goals.reached(env.unwrapped.ground_truth()["evader_position"])
    assert infos["evader_0"]["captured"] and not infos["evader_0"]["escaped"] and all(terms.values())
    assert rewards["pursuer_0"] > s.capture_reward - 1  # the capture bonus, no escape penalty


def test_truncation_with_goals_is_held_and_every_info_has_escaped():
    s = Scenario(evader_goals=[LEFT_EXIT], pursuer_spawns=FAR_PURSUERS, evader_spawn=[0.0, 1.5], max_steps=5)
    env = pursuit_env.parallel_env(s)
    _, infos = env.reset(seed=0)
    assert all(i["escaped"] is False for i in infos.values())
    for _ in range(5):
        _, _, terms, truncs, infos = env.step({a: np.zeros(env.action_space(a).shape) for a in env.agents})
        assert all(i["escaped"] is False for i in infos.values())
    assert all(truncs.values()) and not any(terms.values())


def test_random_spawns_keep_clear_of_goals():
    s = Scenario(evader_goals=[[-1.5, 0.0, 1.0], [1.5, 0.0, 1.0]], uncertainty="nominal")
    env = pursuit_env.parallel_env(s)
    goals = env.unwrapped.sim.goals
    for seed in range(20):
        env.reset(seed=seed)
        truth = env.unwrapped.ground_truth()
        points = np.vstack([truth["pursuer_states"][:, :2], truth["evader_position"]])
        assert goals.query(points)[1].min() >= s.spawn_clearance


def test_goal_observations_are_the_nearest_points_with_finite_bounds():
    for name in ("paper_escape", "urban_escape"):
        s = pursuit_env.load_scenario(name)
        plain = pursuit_env.load_scenario(name.replace("_escape", ""))
        G, D = len(s.evader_goals), s.arena_diagonal
        for layout, base in ((pursuer_layout(s), pursuer_layout(plain)), (evader_layout(s), evader_layout(plain))):
            assert [f.name for f in layout.fields] == [f.name for f in base.fields] + ["goal_vectors", "goal_distances"]
            assert layout.table().startswith(base.table())  # the goal-free fields keep their indices
            goal_part = layout.space().low[base.size :], layout.space().high[base.size :]
            assert len(goal_part[0]) == 3 * G and np.isfinite(goal_part).all() and goal_part[1].max() == np.float32(D)
        env = pursuit_env.parallel_env(s, max_steps=60)
        obs, _ = env.reset(seed=1)
        for _ in range(2):
            truth = env.unwrapped.ground_truth()
            bodies = {f"pursuer_{i}": truth["pursuer_states"][i, :2] for i in range(s.n_pursuers)}
            bodies[pursuit_env.EVADER] = truth["evader_position"]
            for agent, position in bodies.items():
                fields = env.unwrapped.observation_layout(agent).split(obs[agent])
                vectors = fields["goal_vectors"].reshape(G, 2)
                for g, region in enumerate(s.goal_regions):
                    exact = _exact_distance(s.evader_goals[g], region, position)
                    assert fields["goal_distances"][g] == pytest.approx(exact, abs=1e-5)
                    assert np.hypot(*vectors[g]) == pytest.approx(exact, abs=1e-5)
                    assert _exact_distance(s.evader_goals[g], region, position + vectors[g]) < 1e-5  # lands on it
            obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})


def _exact_distance(goal, region, point):
    if is_disc(goal):
        return max(0.0, float(np.hypot(point[0] - goal[0], point[1] - goal[1])) - goal[2])
    return float(region.distance(shapely.Point(point)))


def test_readme_lists_the_goal_fields():
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    rows = pursuer_layout(pursuit_env.load_scenario("paper_escape")).table().splitlines()
    for row in (r for r in rows if "`goal_" in r):
        assert row in readme


def test_parallel_api_on_paper_escape():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_api_test(pursuit_env.parallel_env("paper_escape", max_steps=150), num_cycles=200)
        parallel_api_test(pursuit_env.parallel_env("paper_escape", evader_policy="hide_dash", max_steps=150), num_cycles=200)


def _rollout(env, seed, steps=250):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    trace = []
    for _ in range(steps):
        if not env.agents:
            break
        obs, rewards, *_ = env.step({a: rng.uniform(-1, 1, env.action_space(a).shape) for a in env.agents})
        trace.append(b"".join(obs[a].tobytes() for a in sorted(obs)) + np.float64(sum(rewards.values())).tobytes())
    return trace


@pytest.mark.parametrize("evader", [None, "hide_dash", "dash"])
def test_same_seed_same_episode_to_the_bit_with_goals(evader):
    config = {"evader_policy": evader, "uncertainty": "time_varying", "observation_noise": 0.02}
    env = pursuit_env.parallel_env("paper_escape", **config)
    first = _rollout(env, 3)
    _rollout(env, 8)  # another episode in between
    again = _rollout(pursuit_env.parallel_env("paper_escape", **config), 3)
    assert len(first) > 10 and first == again == _rollout(env, 3)


def test_shared_vec_env_matches_the_parallel_env_with_goals():
    config = {"scenario": "paper_escape", "max_steps": 60, "uncertainty": "time_varying"}
    n_envs, steps = 3, 120
    actions = np.random.default_rng(5).uniform(-1, 1, size=(steps, n_envs, 3, 3)).astype(np.float32)
    vec = SharedPursuersVecEnv(n_envs=n_envs, evader="dash", **config)
    vec.seed(40)
    vec.reset()
    batched = [vec.step(actions[k].reshape(n_envs * 3, 3)) for k in range(steps)]
    escapes = 0
    for w in range(n_envs):
        env = pursuit_env.parallel_env(**config, evader_policy="dash")
        env.reset(seed=40 + w)
        for k in range(steps):
            obs, rewards, terms, truncs, infos = env.step({f"pursuer_{i}": actions[k, w, i] for i in range(3)})
            vec_obs, vec_rewards, dones, vec_infos = batched[k]
            solo = np.stack([obs[f"pursuer_{i}"] for i in range(3)]).tobytes()
            assert vec_rewards[w * 3] == np.float32(rewards["pursuer_0"])
            assert vec_infos[w * 3]["escaped"] == infos["pursuer_0"]["escaped"]
            if not env.agents:
                escapes += infos["pursuer_0"]["escaped"]
                terminal = np.stack([vec_infos[w * 3 + i]["terminal_observation"] for i in range(3)]).tobytes()
                assert dones[w * 3] and terminal == solo
                obs, _ = env.reset()
                solo = np.stack([obs[f"pursuer_{i}"] for i in range(3)]).tobytes()
            assert vec_obs[w * 3 : (w + 1) * 3].tobytes() == solo
    assert escapes >= 2


def test_evader_vec_env_matches_the_evader_view_with_goals():
    vec = EvaderVecEnv("paper_escape", n_envs=2, opponent="greedy", max_steps=150)
    vec.seed(7)
    obs = vec.reset()
    solo = [EvaderEnv("paper_escape", opponent="greedy", max_steps=150) for _ in range(2)]
    solo_obs = [env.reset(seed=7 + w)[0] for w, env in enumerate(solo)]
    rng = np.random.default_rng(1)
    layout = evader_layout(pursuit_env.load_scenario("paper_escape"))
    escapes = 0
    for _ in range(160):
        assert obs.tobytes() == np.stack(solo_obs).tobytes()
        to_exits = layout.split(obs)["goal_vectors"].reshape(2, 2, 2)[[0, 1], [0, 1]]  # world w heads for exit w
        heading = to_exits / np.linalg.norm(to_exits, axis=1, keepdims=True)
        action = (heading + rng.uniform(-0.3, 0.3, (2, 2))).astype(np.float32)
        obs, rewards, dones, infos = vec.step(action)
        for w, env in enumerate(solo):
            o, r, term, trunc, info = env.step(action[w])
            assert rewards[w] == np.float32(r) and dones[w] == (term or trunc) and infos[w]["escaped"] == info["escaped"]
            escapes += info["escaped"]
            solo_obs[w] = env.reset()[0] if (term or trunc) else o
    assert escapes >= 2


def _goal_scenario(**fields):
    return Scenario(pursuer_spawns=FAR_PURSUERS, uncertainty="nominal", max_steps=2000, **fields)


@pytest.mark.parametrize(
    ("evader", "fields"),
    [
        ("dash", {"evader_goals": [LEFT_EXIT, [1.5, 1.4, 0.2]], "evader_spawn": [-0.5, -1.0]}),  # an empty map
        ("hide_dash", {"evader_goals": [LEFT_EXIT], "evader_spawn": [-0.5, -1.0]}),  # no zone: it dashes
        ("dash", {"zones": [L_ZONE], "evader_goals": [LEFT_EXIT], "evader_spawn": [1.5, 0.2]}),
        ("hide_dash", {"zones": [L_ZONE], "evader_goals": [LEFT_EXIT], "evader_spawn": [1.5, 0.2]}),
    ],
    ids=["dash-empty", "hide_dash-empty", "dash-zone", "hide_dash-zone"],
)
def test_goal_seeking_evaders_reach_a_goal_in_bounded_steps(evader, fields):
    s = _goal_scenario(**fields)
    env = pursuit_env.parallel_env(s, evader_policy=evader)
    env.reset(seed=0)
    step = s.evader_speed * s.dt
    start = np.array(s.evader_spawn)
    if evader == "dash" or not s.zones:
        bound = 1.1 * min(r.distance(shapely.Point(start)) for r in s.goal_regions) / step + 5
    else:  # into the zone, at most 10 s of waiting, out and over the arena
        bound = (np.hypot(*(start - [-0.4, 0.35])) + 2 * s.arena_diagonal) / step + 10.0 / s.dt + 5
    steps = 0
    while env.agents:
        _, _, _, _, infos = env.step({a: np.zeros(3) for a in env.agents})
        steps += 1
    assert infos["pursuer_0"]["escaped"] and steps <= bound, (steps, bound)


@pytest.mark.parametrize(("goal_evader", "plain"), [("dash", "flee"), ("hide_dash", "hide")])
def test_without_goals_the_goal_seeking_evaders_are_flee_and_hide(goal_evader, plain):
    traces = []
    for evader in (goal_evader, plain):
        env = pursuit_env.parallel_env("paper", evader_policy=evader, max_steps=300)
        env.reset(seed=2)
        trace = []
        while env.agents:
            env.step({a: np.full(3, 0.2) for a in env.agents})
            trace.append(env.unwrapped.ground_truth()["evader_position"].tobytes())
        traces.append(trace)
    assert traces[0] == traces[1]


def test_pursuit_eval_reports_escapes_on_paper_escape(tmp_path, capsys):
    argv = ["--pursuers", "greedy", "--evader", "dash", "--scenario", "paper_escape", "--episodes", "3"]
    argv += ["--max-steps", "150", "--json", str(tmp_path / "r.json"), "--csv", str(tmp_path / "r.csv")]
    evaluate.cli([*argv, "--plot", str(tmp_path / "f.png"), "--no-progress"])
    text = capsys.readouterr().out
    data = json.loads((tmp_path / "r.json").read_text())
    a, episodes = data["aggregate"], data["episodes"]
    escaped = [e for e in episodes if e["outcome"] == "escaped"]
    assert escaped and a["escape_rate"] == len(escaped) / 3 and f"| escape_rate | {a['escape_rate']:.4g} |" in text
    assert a["mean_time_to_escape"] == pytest.approx(np.mean([e["time_to_escape"] for e in escaped]))
    for e in episodes:
        assert e["outcome"] in ("captured", "escaped", "held") and e["escaped"] == (e["outcome"] == "escaped")
        assert e["time"] == pytest.approx(e["steps"] * 0.1)
    assert "outcome" in (tmp_path / "r.csv").read_text().splitlines()[0]
    report, _ = evaluate.evaluate("greedy", "hide", "paper", episodes=1, max_steps=20)
    assert report["aggregate"]["escape_rate"] == 0.0 and report["aggregate"]["mean_time_to_escape"] is None
    assert "| escape_rate | n/a (no goals) |" in evaluate.format_table(report)
    assert report["episodes"][0]["outcome"] == "held"


def test_league_counts_escapes():
    episodes = [{"outcome": o} for o in ("captured", "escaped", "escaped", "held")]
    aggregate = {
        "capture_rate": 0.25, "escape_rate": 0.5, "mean_time_to_capture": 3.0, "mean_time_to_escape": None,
        "zone_violations": 0,
    }  # fmt: skip
    row = cli.league_row("dash", "reference", {"aggregate": aggregate, "episodes": episodes})
    assert (row["captures"], row["escapes"], row["held"], row["episodes"]) == (1, 2, 1, 4)
    table = cli.league_table([row])
    assert "| escaped |" in table.splitlines()[0] and "| dash | reference | 1/4 | 2/4 | 1/4 | 3.0 | n/a | 0 |" in table
    assert cli._scripted_evaders("paper_escape") == {"flee": "flee", "dash": "dash"}
    assert cli._scripted_evaders("paper") == {"flee": "flee"}


def test_frames_show_the_goals():
    env = pursuit_env.parallel_env("urban_escape", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    green = (frame[..., 1].astype(int) - frame[..., 0] > 30) & (frame[..., 1] > 180)
    assert green.sum() > 50
    env.close()
