"""pursuit-eval: outputs, metrics against the episode, and argument errors."""

import json

import numpy as np
import pytest

import baselines
import pursuit_env
from train import evaluate
from train.metrics import aggregate


def test_cli_writes_json_csv_plot_and_prints_the_table(tmp_path, capsys):
    out = tmp_path / "r.json"
    report = evaluate.cli(
        [
            "--pursuers",
            "greedy",
            "--evader",
            "hide",
            "--episodes",
            "2",
            "--max-steps",
            "120",
            "--json",
            str(out),
            "--csv",
            str(tmp_path / "r.csv"),
            "--plot",
            str(tmp_path / "f.png"),
            "--no-progress",
        ]
    )
    text = capsys.readouterr().out
    assert "| capture_rate |" in text and "greedy vs hide on paper" in text
    data = json.loads(out.read_text())
    keys = {
        "capture_rate",
        "mean_time_to_capture",
        "zone_violations",
        "min_clearance",
        "mean_hidden_distance",
        "mean_emergence_distance",
        "cost_of_capture",
        "controller_ms_mean",
        "controller_ms_p95",
        "fallbacks",
    }
    assert keys <= set(data["aggregate"]) and len(data["episodes"]) == 2
    assert data == json.loads(json.dumps(report))
    assert (tmp_path / "f.png").stat().st_size > 10_000
    assert len((tmp_path / "r.csv").read_text().splitlines()) == 3
    assert [e["seed"] for e in data["episodes"]] == [0, 1]


def test_metrics_match_an_independent_replay_of_the_episode():
    """The recorder's numbers, recomputed here from the ground truth and infos of the same episode."""
    report, traces = evaluate.evaluate("greedy", "hide", "paper", seed=3, episodes=1, max_steps=200)
    episode = report["episodes"][0]
    env = pursuit_env.parallel_env("paper", evader_policy="hide", max_steps=200)
    pursuers = baselines.make_pursuer_policy("greedy", env.unwrapped.team_spec)
    obs, _ = env.reset(seed=3)
    pursuers.reset()
    hidden_distances, captured_at, steps, violations = [], None, 0, 0
    while env.agents:
        obs, _, _, _, infos = env.step(pursuers(obs))
        steps += 1
        truth = env.unwrapped.ground_truth()
        distance = np.min(np.linalg.norm(truth["pursuer_states"][:, :2] - truth["evader_position"], axis=1))
        if truth["evader_hidden"]:
            hidden_distances.append(distance)
        violations += infos["pursuer_0"]["pursuers_in_zones"]
        if infos["pursuer_0"]["captured"] and captured_at is None:
            captured_at = truth["time"]
    assert len(hidden_distances) > 10  # the episode exercises the hidden-phase metrics
    assert episode["hidden_steps"] == len(hidden_distances) == int(np.sum(traces[0].hidden))
    assert episode["mean_hidden_distance"] == pytest.approx(np.mean(hidden_distances), rel=1e-12)
    assert episode["steps"] == steps == len(traces[0].time) - 1
    assert episode["time_to_capture"] == captured_at
    assert episode["captured"] == (captured_at is not None)
    assert episode["zone_violations"] == violations


def test_same_arguments_same_report():
    a, _ = evaluate.evaluate("greedy", "waypoints", "two_zones", uncertainty="time_varying", episodes=2, max_steps=80)
    b, _ = evaluate.evaluate("greedy", "waypoints", "two_zones", uncertainty="time_varying", episodes=2, max_steps=80)
    strip = lambda r: [{k: v for k, v in e.items() if not k.startswith("controller_ms")} for e in r["episodes"]]  # noqa: E731
    assert strip(a) == strip(b)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--episodes", "0"], "--episodes"),
        (["--pursuers", "psychic"], "pursuer policy must be one of"),
        (["--evader", "ghost"], "evader must be one of"),
        (["--scenario", "moon"], "scenario must be one of"),
        (["--uncertainty", "maybe"], "--uncertainty"),
        (["--json", "/nonexistent/dir/x.json"], "--json"),
        (["--video", "x.avi"], "--video"),
        (["--pursuers", "missing_model.zip"], "does not exist"),
    ],
)
def test_bad_arguments_exit_with_a_message(argv, message, capsys):
    with pytest.raises(SystemExit):
        evaluate.cli([*argv, "--no-progress", "--plot", ""])
    assert message in capsys.readouterr().err


def test_aggregate_rejects_no_episodes():
    with pytest.raises(ValueError, match="episodes"):
        aggregate([])


def test_random_maps_work_by_name_in_pursuit_eval(tmp_path):
    report = evaluate.cli(
        [
            "--pursuers",
            "greedy",
            "--evader",
            "random",
            "--scenario",
            "random:7:2",
            "--episodes",
            "1",
            "--max-steps",
            "30",
            "--plot",
            str(tmp_path / "r.png"),
            "--no-progress",
        ]
    )
    assert report["config"]["scenario"] == "random:7:2" and (tmp_path / "r.png").is_file()


def test_an_episode_does_not_depend_on_the_episodes_before_it():
    """Solvers keep no state between calls, so episode k evaluated alone equals episode k of a longer run."""
    alone, _ = evaluate.evaluate("reference", "hide", "paper", uncertainty="worst", seed=1, episodes=1, max_steps=60)
    run, _ = evaluate.evaluate("reference", "hide", "paper", uncertainty="worst", seed=0, episodes=2, max_steps=60)
    strip = lambda e: {k: v for k, v in e.items() if not k.startswith("controller_ms")}  # noqa: E731
    assert strip(alone["episodes"][0]) == strip(run["episodes"][1])


def test_a_file_that_is_not_a_model_is_rejected_by_name(tmp_path, capsys):
    bogus = tmp_path / "notes.zip"
    bogus.write_bytes(b"not a zip archive")
    with pytest.raises(SystemExit):
        evaluate.cli(["--evader", str(bogus), "--no-progress", "--plot", ""])
    err = capsys.readouterr().err
    assert "notes.zip" in err and "not a loadable SB3 model" in err


def test_the_plot_shows_the_first_episode_in_which_the_evader_hid(tmp_path, capsys):
    """Seeds 12 and 13 are captured before the evader reaches a zone; seed 14's hides."""
    options = ["--pursuers", "greedy", "--evader", "waypoints", "--episodes", "4", "--max-steps", "150", "--seed", "12"]
    report = evaluate.cli([*options, "--plot", str(tmp_path / "f.png"), "--no-progress"])
    hidden = [e["hidden_steps"] > 0 for e in report["episodes"]]
    assert hidden[:3] == [False, False, True] and report["featured"] == 2
    out = capsys.readouterr().out
    assert "Figure 4 / video of episode 2 (seed 14; the first in which the evader hid)" in out
    assert out.startswith("pursuers: greedy (Every pursuer flies at the last known evader position)")
    alone, _ = evaluate.evaluate("greedy", "waypoints", "paper", seed=12, episodes=1, max_steps=150)
    assert alone["featured"] == 0 and alone["episodes"][0]["hidden_steps"] == 0  # none hid: episode 0
