"""``pursuit-train``: train an evader or the pursuers with Stable-Baselines3, or alternate them in rounds.

    pursuit-train evader   --algo ppo --timesteps 50000 --opponent reference --n-envs 2 --out runs/evader
    pursuit-train pursuers --algo ppo --timesteps 50000 --opponent flee --action-mode waypoint --out runs/pursuers
    pursuit-train rounds   --rounds 2 --timesteps 20000 --out runs/league
    pursuit-train rllib    --mode selfplay --iterations 10 --num-env-runners 2 --out runs/rllib   # Ray RLlib PPO

``--opponent`` takes the names and saved-model paths of ``pursuit-eval`` (a pursuer policy for ``evader``, an
evader for ``pursuers``).  Each run writes to ``--out``: ``model.zip`` and ``model.json`` (the resolved config, read
back when the model is evaluated), ``monitor/`` (Monitor CSV logs), ``tb/`` (TensorBoard), ``checkpoints/``, and
``report.json`` with an evaluation on held-out seeds (``--eval-seed`` onward; training uses ``--seed``).
``--resume`` continues from ``model.zip`` (or the newest checkpoint) up to ``--timesteps`` in total.

The evader trains on ``EvaderEnv`` copies in ``SubprocVecEnv`` workers (the reference opponent solves SDPs, so it
is spread over the cores); the pursuers train with parameter sharing on ``SharedPursuersVecEnv`` (one batched
simulation, ``n_envs`` worlds x n pursuer slots, so one network flies every pursuer).  ``rllib`` trains with Ray
RLlib instead (``train.rllib_train``: self-play or one side, env runners, a cluster through ``--address``).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any


import pursuit_env
from baselines import BATCHED_POLICIES
from pursuit_env.checks import choice, integer

from . import rllib_train
from .evaluate import evaluate, non_negative_int, positive_int
from .policies import check_spec, describe_policies

ALGORITHMS = ("ppo", "sac")
SIDES = ("evader", "pursuers")


def _make_evader_env(scenario: str, opponent: str, rank: int, overrides: dict[str, Any], monitor_dir: str):
    def factory():
        from stable_baselines3.common.monitor import Monitor

        from .views import EvaderEnv

        env = EvaderEnv(scenario, opponent=opponent, **overrides)
        return Monitor(env, str(Path(monitor_dir) / f"{rank}"))

    return factory


def build_env(
    side: str,
    scenario: str,
    opponent: str,
    n_envs: int,
    seed: int,
    out: Path,
    action_mode: str,
    overrides: dict[str, Any],
    subprocess: bool = True,
    batched: bool = False,
):
    """The training VecEnv for ``side`` (seeded with ``seed``).  The evader's side is ``n_envs`` copies of the
    one-world env (in worker processes with ``subprocess``), or with ``batched`` the worlds of one
    ``EvaderVecEnv`` (the reference and its variants then step every world's team in one call)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from .views import EvaderVecEnv, SharedPursuersVecEnv

    monitor = out / "monitor"
    monitor.mkdir(parents=True, exist_ok=True)
    if side == "evader" and batched:
        venv = VecMonitor(EvaderVecEnv(scenario, n_envs=n_envs, opponent=opponent, **overrides), str(monitor / "evader"))
    elif side == "evader":
        factories = [_make_evader_env(scenario, opponent, k, overrides, str(monitor)) for k in range(n_envs)]
        venv = SubprocVecEnv(factories) if subprocess and n_envs > 1 else DummyVecEnv(factories)
    else:
        venv = VecMonitor(
            SharedPursuersVecEnv(scenario, n_envs=n_envs, evader=opponent, action_mode=action_mode, **overrides),
            str(monitor / "pursuers"),
        )
    venv.seed(seed)
    return venv


def _algorithm(name: str):
    import stable_baselines3 as sb3

    return {"ppo": sb3.PPO, "sac": sb3.SAC}[name]


def _new_model(algo: str, venv: Any, seed: int, out: Path, n_steps: int):
    kwargs: dict[str, Any] = {"seed": seed, "verbose": 0, "tensorboard_log": str(out / "tb"), "device": "cpu"}
    if algo == "ppo":
        kwargs.update(n_steps=n_steps, batch_size=min(64, n_steps * venv.num_envs))
    else:
        kwargs.update(learning_starts=min(1000, n_steps * 4), buffer_size=100_000)
    return _algorithm(algo)("MlpPolicy", venv, **kwargs)


def _latest(out: Path) -> Path | None:
    if (out / "model.zip").is_file():
        return out / "model.zip"
    checkpoints = sorted((out / "checkpoints").glob("*.zip"), key=lambda p: p.stat().st_mtime)
    return checkpoints[-1] if checkpoints else None


def train(
    side: str,
    algo: str = "ppo",
    timesteps: int = 10_000,
    scenario: str = "paper",
    opponent: str | None = None,
    seed: int = 0,
    n_envs: int = 2,
    out: str | Path = "runs/train",
    resume: bool = False,
    action_mode: str = "direct",
    n_steps: int = 256,
    checkpoint_every: int = 10_000,
    eval_episodes: int = 10,
    eval_seed: int = 10_000,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train one side; returns the report written to ``out/report.json``."""
    import torch

    opponent = opponent or ("reference" if side == "evader" else "flee")
    overrides = dict(overrides or {})
    _check_training(side, algo, opponent, scenario, overrides, timesteps, n_envs, n_steps, eval_episodes, checkpoint_every)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    config = {
        "side": side,
        "algo": algo,
        "timesteps": timesteps,
        "scenario": str(scenario),
        "opponent": str(opponent),
        "seed": seed,
        "n_envs": n_envs,
        "action_mode": action_mode,
        "n_steps": n_steps,
        "overrides": overrides,
    }
    # the reference and its variants step every world's team in one call: one batched VecEnv beats worker processes
    batched = side == "evader" and opponent in BATCHED_POLICIES
    venv = build_env(side, scenario, opponent, n_envs, seed, out, action_mode, overrides, batched=batched)
    try:
        model, already, wall = _learn(venv, config, out, resume, checkpoint_every, progress)
    finally:
        venv.close()
    (out / "model.json").write_text(json.dumps(config, indent=2))
    if (out / "untrained.zip").is_file():
        (out / "untrained.json").write_text(json.dumps(config, indent=2))
    learned = model.num_timesteps - already
    report: dict[str, Any] = {
        "config": config,
        "trained_timesteps": int(model.num_timesteps),
        "wall_seconds": wall,
        "steps_per_second": learned / wall if wall > 0 and learned else None,
    }
    if eval_episodes:
        report["evaluation"] = evaluate_run(side, out, scenario, opponent, eval_episodes, eval_seed, overrides)
    (out / "report.json").write_text(json.dumps(report, indent=2))
    return report


def _check_training(side: str, algo: str, opponent: str, scenario: str, overrides: dict[str, Any], *counts: int) -> None:
    """Fail before any work on a bad side, algorithm, opponent, scenario, override or count."""
    choice("side", side, SIDES)
    choice("algo", algo, ALGORITHMS)
    names = ("timesteps", "n_envs", "n_steps", "eval_episodes", "checkpoint_every")
    for name, value, low in zip(names, counts, (1, 1, 2, 0, 1), strict=True):
        integer(name, value, low=low)
    check_spec("pursuers" if side == "evader" else "evader", opponent)
    pursuit_env.load_scenario(scenario, **overrides)


def _learn(venv: Any, config: dict[str, Any], out: Path, resume: bool, checkpoint_every: int, progress: bool):
    """``(model, timesteps it had before, seconds learning)``: a new model, or with ``resume`` the saved one,
    trained up to ``config["timesteps"]`` in total and saved as ``out/model.zip``."""
    from stable_baselines3.common.callbacks import CheckpointCallback

    start_from = _latest(out) if resume else None
    if resume and start_from is None:
        raise ValueError(f"--resume: no model.zip or checkpoint in {str(out)!r}")
    if start_from is not None:
        model = _algorithm(config["algo"]).load(start_from, env=venv, device="cpu", tensorboard_log=str(out / "tb"))
    else:
        model = _new_model(config["algo"], venv, config["seed"], out, config["n_steps"])
        model.save(out / "untrained.zip")
    already = model.num_timesteps
    remaining = max(0, config["timesteps"] - already)
    checkpoint = CheckpointCallback(max(1, checkpoint_every // venv.num_envs), str(out / "checkpoints"), name_prefix="model")
    started = time.perf_counter()
    if remaining:
        model.learn(
            remaining,
            callback=checkpoint,
            progress_bar=progress,
            reset_num_timesteps=start_from is None,
            tb_log_name=config["side"],
        )
    wall = time.perf_counter() - started
    model.save(out / "model.zip")
    return model, already, wall


def evaluate_run(
    side: str, out: Path, scenario: str, opponent: str, episodes: int, seed: int, overrides: dict[str, Any]
) -> dict[str, Any]:
    """The trained model, the untrained one and a scripted baseline, on the same held-out seeds (through
    ``train.evaluate``).  Evader runs face the reference; pursuer runs face their training evader."""
    max_steps = overrides.get("max_steps")
    uncertainty = overrides.get("uncertainty")
    rows = {}
    if side == "evader":
        candidates = {"trained": out / "model.zip", "untrained": out / "untrained.zip", **_scripted_evaders(scenario)}
        for label, evader in candidates.items():
            if isinstance(evader, Path) and not evader.is_file():
                continue
            report, _ = evaluate("reference", str(evader), scenario, uncertainty, seed, episodes, max_steps)
            rows[label] = {**report["aggregate"], "goals": report["config"]["goals"]}
    else:
        candidates = {"trained": out / "model.zip", "untrained": out / "untrained.zip", "reference": "reference"}
        for label, pursuers in candidates.items():
            if isinstance(pursuers, Path) and not pursuers.is_file():
                continue
            report, _ = evaluate(str(pursuers), opponent, scenario, uncertainty, seed, episodes, max_steps)
            rows[label] = {**report["aggregate"], "goals": report["config"]["goals"]}
    return rows


def _scripted_evaders(scenario: str) -> dict[str, str]:
    """The scripted evaders a learned side is measured beside: ``flee``, and ``dash`` where the scenario has goals."""
    goals = pursuit_env.load_scenario(scenario).evader_goals
    return {"flee": "flee", **({"dash": "dash"} if goals else {})}


def rounds(
    n_rounds: int,
    timesteps: int,
    out: str | Path,
    scenario: str = "paper",
    algo: str = "ppo",
    seed: int = 0,
    n_envs: int = 2,
    action_mode: str = "waypoint",
    eval_episodes: int = 10,
    eval_seed: int = 10_000,
    progress: bool = True,
    overrides: dict[str, Any] | None = None,
    n_steps: int = 256,
) -> dict[str, Any]:
    """Alternate: the evader against the current pursuers (round 1: the reference), then the pursuers against the
    frozen new evader.  Writes ``league.json`` and ``league.md``: every evader (the learned ones, ``flee``, and
    ``dash`` on a scenario with goals) against every pursuer policy, with its captures, escapes and held episodes."""
    integer("rounds", n_rounds, low=1)
    out = Path(out)
    overrides = dict(overrides or {})
    pursuers: str = "reference"
    evaders: dict[str, str] = _scripted_evaders(scenario)
    pursuer_policies: dict[str, str] = {"reference": "reference"}
    for k in range(1, n_rounds + 1):
        evader_dir = out / f"round{k}" / "evader"
        train(
            "evader",
            algo,
            timesteps,
            scenario,
            pursuers,
            seed + k,
            n_envs,
            evader_dir,
            n_steps=n_steps,
            eval_episodes=0,
            progress=progress,
            overrides=overrides,
        )
        evaders[f"evader_r{k}"] = str(evader_dir / "model.zip")
        pursuer_dir = out / f"round{k}" / "pursuers"
        train(
            "pursuers",
            algo,
            timesteps,
            scenario,
            evaders[f"evader_r{k}"],
            seed + 100 + k,
            n_envs,
            pursuer_dir,
            action_mode=action_mode,
            n_steps=n_steps,
            eval_episodes=0,
            progress=progress,
            overrides=overrides,
        )
        pursuers = str(pursuer_dir / "model.zip")
        pursuer_policies[f"pursuers_r{k}"] = pursuers
    league = []
    for e_label, evader in evaders.items():
        for p_label, policy in pursuer_policies.items():
            report, _ = evaluate(
                policy, evader, scenario, overrides.get("uncertainty"), eval_seed, eval_episodes, overrides.get("max_steps")
            )
            league.append(league_row(e_label, p_label, report))
    (out / "league.json").write_text(json.dumps(league, indent=2))
    table = league_table(league)
    (out / "league.md").write_text(table + "\n")
    return {"league": league, "table": table}


def league_row(evader: str, pursuers: str, report: dict[str, Any]) -> dict[str, Any]:
    """One pairing of the league from its ``pursuit-eval`` report: captures, escapes (the rest were held off until
    truncation) and pursuer-steps in zones."""
    a, outcomes = report["aggregate"], [e["outcome"] for e in report["episodes"]]
    return {
        "evader": evader,
        "pursuers": pursuers,
        "episodes": len(outcomes),
        "captures": outcomes.count("captured"),
        "escapes": outcomes.count("escaped"),
        "held": outcomes.count("held"),
        "capture_rate": a["capture_rate"],
        "escape_rate": a["escape_rate"],
        "mean_time_to_capture": a["mean_time_to_capture"],
        "mean_time_to_escape": a["mean_time_to_escape"],
        "zone_violations": a["zone_violations"],
    }


def league_table(league: list[dict[str, Any]]) -> str:
    """The league as a markdown table, one row per pairing."""
    lines = [
        "| evader | pursuers | captured | escaped | held | mean time to capture (s) | mean time to escape (s) "
        "| pursuer-steps in zones |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in league:
        n = row["episodes"]
        lines.append(
            f"| {row['evader']} | {row['pursuers']} | {row['captures']}/{n} | {row['escapes']}/{n} | {row['held']}/{n} | "
            f"{_seconds(row['mean_time_to_capture'])} | {_seconds(row['mean_time_to_escape'])} | {row['zone_violations']} |"
        )
    return "\n".join(lines)


def _seconds(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.1f}"


def format_evaluation(evaluation: dict[str, Any]) -> str:
    """The held-out evaluation as a markdown table; without goals the escape rate reads "n/a" (as ``pursuit-eval``'s
    table: a rate of 0 there says nothing)."""
    lines = [
        "| policy | capture rate | escape rate | mean time to capture (s) | pursuer-steps in zones | fallbacks |",
        "|---|---|---|---|---|---|",
    ]
    for label, a in evaluation.items():
        escapes = f"{a['escape_rate']:.2f}" if a["goals"] else "n/a"
        lines.append(
            f"| {label} | {a['capture_rate']:.2f} | {escapes} | {_seconds(a['mean_time_to_capture'])} | "
            f"{a['zone_violations']} | {a['fallbacks']} |"
        )
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pursuit-train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=describe_policies(),
    )
    sub = parser.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--algo", choices=ALGORITHMS, default="ppo")
    common.add_argument("--timesteps", type=positive_int, default=20_000)
    common.add_argument("--scenario", default="paper")
    common.add_argument("--seed", type=non_negative_int, default=0)
    common.add_argument("--n-envs", type=positive_int, default=2)
    common.add_argument("--out", type=Path, required=True)
    common.add_argument("--eval-episodes", type=non_negative_int, default=10)
    common.add_argument("--eval-seed", type=non_negative_int, default=10_000)
    common.add_argument("--max-steps", type=positive_int, default=None, help="override the scenario's episode length")
    common.add_argument("--uncertainty", default=None, help="override the scenario's model draw")
    common.add_argument("--no-progress", action="store_true")
    for side in SIDES:
        p = sub.add_parser(side, parents=[common], help=f"train the {side}")
        p.add_argument(
            "--opponent", default=None, help="pursuer policy (for evader) or evader (for pursuers); name or saved model"
        )
        p.add_argument("--resume", action="store_true")
        p.add_argument("--n-steps", type=positive_int, default=256, help="PPO rollout length per env")
        p.add_argument("--checkpoint-every", type=positive_int, default=10_000)
        if side == "pursuers":
            p.add_argument("--action-mode", choices=("direct", "waypoint"), default="direct")
    r = sub.add_parser("rounds", parents=[common], help="alternate evader and pursuer training")
    r.add_argument("--rounds", type=positive_int, default=2)
    r.add_argument("--action-mode", choices=("direct", "waypoint"), default="waypoint")
    r.add_argument("--n-steps", type=positive_int, default=256, help="PPO rollout length per env")
    rllib_train.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> None:
    parser = build_parser()
    args = parser.parse_args(argv)
    overrides = {k: v for k, v in (("max_steps", args.max_steps), ("uncertainty", args.uncertainty)) if v is not None}
    try:
        if args.command == "rllib":
            rllib_train.run_cli(args, overrides)
            return
        if args.command == "rounds":
            result = rounds(
                args.rounds,
                args.timesteps,
                args.out,
                args.scenario,
                args.algo,
                args.seed,
                args.n_envs,
                args.action_mode,
                args.eval_episodes,
                args.eval_seed,
                not args.no_progress,
                overrides,
                args.n_steps,
            )
            print(result["table"])
            return
        report = train(
            args.command,
            args.algo,
            args.timesteps,
            args.scenario,
            args.opponent,
            args.seed,
            args.n_envs,
            args.out,
            args.resume,
            getattr(args, "action_mode", "direct"),
            args.n_steps,
            args.checkpoint_every,
            args.eval_episodes,
            args.eval_seed,
            not args.no_progress,
            overrides,
        )
    except ValueError as exc:
        parser.error(str(exc))
    rate = report["steps_per_second"]
    print(
        f"trained {report['trained_timesteps']} steps in {report['wall_seconds']:.0f} s"
        + (f" ({rate:.0f} steps/s)" if rate else "")
        + f"; model in {args.out / 'model.zip'}"
    )
    if "evaluation" in report:
        print(f"\nHeld-out seeds {args.eval_seed}..{args.eval_seed + args.eval_episodes - 1}:\n")
        print(format_evaluation(report["evaluation"]))


if __name__ == "__main__":
    main()
