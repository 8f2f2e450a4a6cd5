"""pursuit-train on tiny budgets, end to end: train, save, load, evaluate, resume, rounds; both sides."""

import json

import numpy as np
import pytest

from train import cli
from train.evaluate import evaluate
from train.policies import load_model


def test_evader_train_save_load_evaluate_resume(tmp_path):
    out = tmp_path / "evader"
    report = cli.train(
        "evader",
        "ppo",
        256,
        opponent="greedy",
        n_envs=2,
        out=out,
        n_steps=64,
        eval_episodes=2,
        progress=False,
        overrides={"max_steps": 60},
    )
    for name in ("model.zip", "model.json", "untrained.zip", "report.json"):
        assert (out / name).is_file(), name
    assert list((out / "monitor").glob("*.monitor.csv")) and any((out / "tb").iterdir())
    assert report["trained_timesteps"] >= 256
    assert set(report["evaluation"]) == {"trained", "untrained", "flee"}
    assert json.loads((out / "model.json").read_text())["opponent"] == "greedy"
    model = load_model(out / "model.zip")
    action, _ = model.predict(np.zeros(model.observation_space.shape, np.float32), deterministic=True)
    assert action.shape == (2,)
    evaluated, _ = evaluate("greedy", str(out / "model.zip"), "paper", episodes=1, max_steps=40)
    assert evaluated["aggregate"]["episodes"] == 1
    resumed = cli.train(
        "evader",
        "ppo",
        512,
        opponent="greedy",
        n_envs=2,
        out=out,
        n_steps=64,
        eval_episodes=0,
        resume=True,
        progress=False,
        overrides={"max_steps": 60},
    )
    assert resumed["trained_timesteps"] >= 512


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_pursuers_train_with_parameter_sharing_and_evaluate(tmp_path, algo):
    out = tmp_path / algo
    report = cli.train(
        "pursuers",
        algo,
        300,
        opponent="flee",
        n_envs=2,
        out=out,
        n_steps=32,
        eval_episodes=1,
        progress=False,
        overrides={"max_steps": 40},
    )
    assert report["trained_timesteps"] >= 300
    assert set(report["evaluation"]) == {"trained", "untrained", "reference"}
    model = load_model(out / "model.zip")
    assert model.observation_space.shape == (34,) and model.action_space.shape == (3,)  # one pursuer's spaces
    resumed = cli.train(
        "pursuers",
        algo,
        600,
        opponent="flee",
        n_envs=2,
        out=out,
        n_steps=32,
        eval_episodes=0,
        resume=True,
        progress=False,
        overrides={"max_steps": 40},
    )
    assert resumed["trained_timesteps"] >= 600


def test_waypoint_pursuers_model_is_flown_by_the_safe_loop(tmp_path):
    out = tmp_path / "wp"
    cli.train(
        "pursuers",
        "ppo",
        60,
        opponent="hide",
        n_envs=1,
        out=out,
        action_mode="waypoint",
        n_steps=20,
        eval_episodes=0,
        progress=False,
        overrides={"max_steps": 30},
    )
    report, _ = evaluate(str(out / "model.zip"), "hide", "paper", uncertainty="worst", episodes=1, max_steps=60)
    assert report["aggregate"]["zone_violations"] == 0


def test_rounds_write_a_league_table(tmp_path):
    result = cli.rounds(
        1,
        128,
        tmp_path,
        action_mode="direct",
        n_envs=1,
        eval_episodes=1,
        progress=False,
        overrides={"max_steps": 30},
        n_steps=32,
    )
    pairs = {(r["evader"], r["pursuers"]) for r in result["league"]}
    assert pairs == {(e, p) for e in ("flee", "evader_r1") for p in ("reference", "pursuers_r1")}
    assert (tmp_path / "league.md").read_text().startswith("| evader | pursuers |")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["evader", "--out", "x", "--algo", "dqn"], "--algo"),
        (["evader", "--out", "x", "--timesteps", "0"], "--timesteps"),
        (["pursuers", "--out", "x", "--action-mode", "jump"], "--action-mode"),
        (["evader", "--out", "x", "--opponent", "ghost", "--timesteps", "10", "--eval-episodes", "0"], "pursuer policy"),
        (["evader", "--out", "x", "--scenario", "mars"], "scenario must be one of"),
    ],
)
def test_bad_arguments_exit_with_a_message(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit):
        cli.main([*argv, "--no-progress"])
    assert message in capsys.readouterr().err


def test_resume_without_a_model_fails_clearly(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.main(["evader", "--out", str(tmp_path / "empty"), "--resume", "--opponent", "greedy", "--no-progress"])
    assert "--resume: no model.zip" in capsys.readouterr().err


def test_evaluation_table_shows_no_escape_rate_without_goals():
    """An escape rate of 0 on a map without goals says nothing: the table reads n/a there, the rate with goals."""
    row = {"capture_rate": 0.5, "escape_rate": 0.0, "mean_time_to_capture": 3.0, "zone_violations": 0, "fallbacks": 1}
    without, with_goals = cli.format_evaluation({"a": {**row, "goals": 0}}), cli.format_evaluation({"a": {**row, "goals": 2}})
    assert without.splitlines()[-1] == "| a | 0.50 | n/a | 3.0 | 0 | 1 |"
    assert with_goals.splitlines()[-1] == "| a | 0.50 | 0.00 | 3.0 | 0 | 1 |"
