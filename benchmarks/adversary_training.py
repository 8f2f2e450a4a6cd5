"""The adversary benchmark's learned sides: the PPO evader trained against the reference and the waypoint-mode
pursuers, each recorded in its ``--out`` folder (``run.json``: sizes, commit, learning curve, model paths) so that a
later run with ``--resume`` reads a finished side back instead of training it again (a long benchmark can run in
pieces).  ``benchmarks/adversary.py`` (its module docstring, sections 1 and 4) says what is trained and how.
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))  # report.py beside this file, also when it is loaded by path
import report

SCENARIO = "paper_escape"
#: the training reward of both sides: the reach-avoid game alone (the outcome the benchmark measures; the scenario's
#: distance and zone terms pay for holding out and for chasing)
REACH_AVOID = {"distance_weight": 0.0, "zone_penalty": 0.0}
#: gSDE for the switch (``train.switch``): noise that varies smoothly with the state explores hiding for a while in a
#: region, where independent noise per step would flicker between the skills (and blend their directions)
EVADER_PPO = {"batch_size": 256, "gamma": 0.995, "learning_rate": 3e-4, "ent_coef": 0.0, "use_sde": True,
              "policy_kwargs": {"log_std_init": -1.0}}  # fmt: skip
#: gSDE: exploration noise that varies smoothly with the state, so that waypoints do not jump from step to step (each
#: jump of a target costs the safe inner loop an RMPC solve: with independent noise per step training is 6x slower).
#: Fine-tuning the clone needs small steps: at log std -5 the waypoints' noise is about 0.04 (actions in [-1, 1]), and
#: learning rate 3e-5 (at log std -1 and 1e-4, or -3 and 1e-5, PPO undid the clone within 10k pursuer-steps)
PURSUER_PPO = {"batch_size": 256, "gamma": 0.995, "learning_rate": 3e-5, "use_sde": True,
               "policy_kwargs": {"log_std_init": -5.0}}  # fmt: skip
EVADER_WORLDS, PURSUER_WORLDS = 16, 8
DEMONSTRATION_SEED = 30_000  # the reference's demonstrations for the pursuers' clone
#: the evader's skills (``train.switch``): each step the network chooses between ``BASE``'s run and hiding in the zone;
#: its untrained network plays ``BASE``, of the scripted evaders the one that escapes the reference most (the test
#: table shows it)
SWITCH, BASE = "hide_or_dash", "dash"
CLONE_EPOCHS, CLONE_LOG_STD = 30, -5.0  # cloning passes; the clone's exploration noise (log std, as PURSUER_PPO's)


def _ppo(base: dict[str, Any], rollout: int, slots: int) -> dict[str, Any]:
    """``base`` with ``rollout`` steps per slot and minibatches no larger than a rollout."""
    return {"n_steps": rollout, **base, "batch_size": min(base["batch_size"], rollout * slots)}


def train_evader(out: Path, z: dict[str, Any], probe_seeds: list[int], resume: bool = False) -> dict[str, Any]:
    """The evader's curriculum (section 1 of the module docstring): a switch between ``BASE`` and hiding (probed
    first: ``BASE`` itself), PPO through the stages; the learned evader is ``best[-1]``.  With ``resume``
    a finished run in ``out/evader`` with the same sizes is read back instead."""
    from train.curriculum import Stage, learn_stages

    overrides = {**REACH_AVOID, "max_steps": int(z["max_steps"])}
    folder = out / "evader"
    sizes = {**_sizes(z, EVADER_SIZES), "switch": SWITCH}
    if resume and (saved := read_run(folder, sizes)) is not None:
        return saved
    folder.mkdir(parents=True, exist_ok=True)
    stages = [Stage("greedy", int(z["greedy_steps"]))] if z["greedy_steps"] else []
    if z["critic_steps"]:
        stages.append(Stage("reference", int(z["critic_steps"]), critic_only=True))
    stages.append(Stage("reference", int(z["evader_steps"])))
    result = learn_stages(
        "evader", stages, folder, SCENARIO, "reference", probe_seeds, int(z["probe_every"]), n_envs=EVADER_WORLDS,
        seed=0, overrides=overrides, shaping=z["shaping"], step_cost=z["step_cost"],
        ppo=_ppo(EVADER_PPO, int(z["rollout"]), EVADER_WORLDS), log=_log, switch=SWITCH,
    )  # fmt: skip
    return write_run(folder, sizes, result)


def train_pursuers(out: Path, evader: str, z: dict[str, Any], probe_seeds: list[int], resume: bool = False) -> dict[str, Any]:
    """Waypoint-mode pursuers: the clone of the reference's targets (probed first), a critic-only warm-up and PPO
    against ``hide_dash``, then a round against the learned ``evader``, probed against ``hide_dash``: the first team
    is ``best[-2]``, the one after the round ``best[-1]``.  With ``resume`` a finished run in ``out/pursuers`` with
    the same sizes, whose round played the same ``evader`` (the digest of its file), is read back instead."""
    from stable_baselines3 import PPO

    from train.curriculum import Stage, learn_stages
    from train.imitation import fit, teach_pursuers
    from train.views import SharedPursuersVecEnv

    folder = out / "pursuers"
    sizes = {**_sizes(z, PURSUER_SIZES), "evader": hashlib.sha256(Path(evader).read_bytes()).hexdigest()[:16]}
    if resume and (saved := read_run(folder, sizes)) is not None:
        return saved
    folder.mkdir(parents=True, exist_ok=True)
    max_steps = int(z["max_steps"])
    venv = SharedPursuersVecEnv(SCENARIO, PURSUER_WORLDS, "hide_dash", action_mode="waypoint", max_steps=max_steps)
    model = PPO("MlpPolicy", venv, seed=100, device="cpu", **_ppo(PURSUER_PPO, max(2, int(z["rollout"]) // 2), venv.num_envs))
    untrained = folder / "untrained_policy.zip"
    model.save(untrained)
    untrained.with_suffix(".json").write_text(json.dumps({"side": "pursuers", "algo": "ppo", "action_mode": "waypoint"}))
    errors = None
    if z["pursuer_demo_episodes"]:
        seeds = range(DEMONSTRATION_SEED, DEMONSTRATION_SEED + int(z["pursuer_demo_episodes"]))
        data = teach_pursuers(model, "reference", "hide_dash", SCENARIO, seeds, max_steps=max_steps)
        errors = fit(model, *data, epochs=CLONE_EPOCHS, log_std=CLONE_LOG_STD)
    model.save(folder / "clone.zip")
    stages = [Stage("hide_dash", int(z["pursuer_critic_steps"]), critic_only=True)] if z["pursuer_critic_steps"] else []
    stages += [Stage("hide_dash", int(z["pursuer_steps"])), Stage(evader, int(z["round_steps"]))]
    result = learn_stages(
        "pursuers", stages, folder, SCENARIO, "hide_dash", probe_seeds, int(z["pursuer_probe_every"]), n_envs=PURSUER_WORLDS,
        seed=100, overrides={**REACH_AVOID, "max_steps": max_steps}, action_mode="waypoint", start_from=folder / "clone.zip",
        log=_log,
    )  # fmt: skip
    return write_run(folder, sizes, {**result, "untrained": str(untrained), "imitation": errors})


#: the sizes a trained side depends on: a run in ``--out`` is reused (``--resume``) only when they are the same
EVADER_SIZES = ("greedy_steps", "critic_steps", "evader_steps", "probe_episodes", "probe_every", "shaping",
                "step_cost", "max_steps", "rollout")  # fmt: skip
PURSUER_SIZES = ("pursuer_demo_episodes", "pursuer_critic_steps", "pursuer_steps", "round_steps", "probe_episodes",
                 "pursuer_probe_every", "max_steps", "rollout")  # fmt: skip
RUN_FILE = "run.json"
PROBE_LISTS = ("probes", "best")  # a result's lists of ``train.curriculum.Probe``


def _sizes(z: dict[str, Any], names: tuple[str, ...]) -> dict[str, Any]:
    return {name: z[name] for name in names}


def write_run(folder: Path, sizes: dict[str, Any], result: dict[str, Any]) -> dict[str, Any]:
    """Record a finished training run in ``folder/run.json`` (its sizes, the commit, the result with the model paths
    relative to ``folder``) so that ``--resume`` can read it back; returns ``result``."""
    from dataclasses import asdict

    def relative(path: str) -> str:
        return Path(path).resolve().relative_to(folder.resolve()).as_posix()

    saved = {**result, "model": relative(result["model"]), "untrained": relative(result["untrained"])}
    for key in PROBE_LISTS:
        saved[key] = [{**asdict(p), "path": relative(p.path)} for p in result[key]]
    commit = report.git_commit(Path(__file__).resolve().parent)
    (folder / RUN_FILE).write_text(json.dumps({"sizes": sizes, "commit": commit, "result": saved}, indent=1))
    return {**result, "commit": commit}


def read_run(folder: Path, sizes: dict[str, Any]) -> dict[str, Any] | None:
    """The result :func:`write_run` recorded in ``folder``, with absolute model paths, if it was trained with
    ``sizes`` and its models are all there; else None (and a line on stderr saying why)."""
    from train.curriculum import Probe

    path = folder / RUN_FILE
    if not path.is_file():
        _log(f"--resume: no {path}; training")
        return None
    saved = json.loads(path.read_text())
    if saved["sizes"] != sizes:
        _log(f"--resume: {path} was trained with other sizes ({saved['sizes']}, now {sizes}); training")
        return None
    result = dict(saved["result"])
    for key in PROBE_LISTS:
        result[key] = [Probe(**{**p, "path": str(folder / p["path"])}) for p in result[key]]
    result.update(model=str(folder / result["model"]), untrained=str(folder / result["untrained"]))
    missing = [p for p in [result["model"], result["untrained"], *(b.path for b in result["best"])] if not Path(p).is_file()]
    if missing:
        _log(f"--resume: {path} names models that are missing ({missing}); training")
        return None
    _log(f"--resume: {folder} read back (trained at {saved['commit']})")
    return {**result, "commit": saved["commit"]}


def _log(line: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {line}", file=sys.stderr, flush=True)
