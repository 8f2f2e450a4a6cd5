"""``pursuit-eval``: seeded episodes of a pursuer policy against an evader, with the paper's metrics.

    pursuit-eval                                   # the reference on `paper` against `waypoints`, a table
    pursuit-eval --pursuers greedy --evader hide --episodes 20 --uncertainty worst --json out.json --plot fig4.png
    pursuit-eval --episodes 200 --ray [--address HOST:PORT] [--ray-workers N]   # episodes as Ray tasks
    pursuit-eval --dynamics nonlinear --wind-mean 1 0.5 0 --wind-gust 0.5 --settings identified.toml

Episode ``k`` uses seed ``--seed + k``, so two policies evaluated with the same arguments meet the same worlds
(same spawns, same true models, same scripted evader), whether they run here or, with ``--ray``, as Ray tasks on
this machine or a cluster (``train.distributed``; the report is the same to the bit, outside the ``controller_ms_*``
wall times).  Metric definitions are in ``train.metrics``.  The plant options (``--dynamics``, ``--wind-mean``, ...)
set the true plant; ``--settings FILE`` (``baselines.settings``, as ``python -m baselines.identify`` writes them) sets
its plant and box in the scenario and its controller keywords on the reference and its variants.
"""

from __future__ import annotations

import argparse
import csv
import functools
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import baselines
import pursuit_env
from baselines.settings import Settings, add_plant_arguments, plant_overrides
from pursuit_env.checks import integer
from pursuit_env.scenario import UNCERTAINTY_MODES

from .metrics import EpisodeRecorder, EpisodeTrace, aggregate
from .distributed import RayOptions, RayUnavailable
from .distributed import add_arguments as add_ray_arguments
from .distributed import options as ray_options
from .policies import check_spec, describe_policies, describe_pursuers, make_evader, make_pursuers

DEFAULT_EPISODES = 5
DEFAULT_MAX_STEPS = 400


def run_episode(
    env: Any, pursuers: Any, seed: int, frames: list | None = None
) -> tuple[dict[str, Any], EpisodeTrace, np.ndarray]:
    """One episode; returns its summary, its trace and the controller time of every step (ms).
    ``frames`` collects rendered frames when given."""
    observations, _ = env.reset(seed=seed)
    pursuers.reset()
    recorder = EpisodeRecorder(env)
    if frames is not None:
        frames.append(env.render())
    while env.agents:
        start = time.perf_counter()
        actions = pursuers({a: observations[a] for a in env.unwrapped.pursuers})
        elapsed = time.perf_counter() - start
        observations, _, _, _, infos = env.step(actions)
        info = infos[env.unwrapped.pursuers[0]]
        recorder.observe(elapsed, captured=bool(info["captured"]), escaped=bool(info["escaped"]))
        if frames is not None:
            frames.append(env.render())
    summary = recorder.summary(seed, getattr(pursuers, "fallback_count", 0), getattr(pursuers, "solves", 0))
    return summary, recorder.trace, np.array(recorder.controller_seconds) * 1e3


def _run_episodes(env: Any, policy: Any, seed: int, indices: Any, record: bool) -> tuple:
    """Episodes ``seed + k`` for ``k`` in ``indices``: ``(summaries, traces, controller ms per step, featured, frames)``,
    where ``featured`` is the first episode in which the evader hid (else 0) and, with ``record``, ``frames`` are its
    rendered frames (frames are rendered until that episode is known)."""
    results, traces, controller_ms = [], [], []
    featured, featured_frames = None, None
    for k in indices:
        frames = [] if record and featured is None else None
        summary, trace, step_ms = run_episode(env, policy, seed + k, frames)
        results.append(summary)
        traces.append(trace)
        controller_ms.append(step_ms)
        if featured is None and (summary["hidden_steps"] or k == 0):
            featured_frames = frames
            featured = k if summary["hidden_steps"] else None
    return results, traces, controller_ms, 0 if featured is None else featured, featured_frames


def evaluate(
    pursuers: str = "reference",
    evader: str = "waypoints",
    scenario: str = "paper",
    uncertainty: str | None = None,
    seed: int = 0,
    episodes: int = DEFAULT_EPISODES,
    max_steps: int | None = DEFAULT_MAX_STEPS,
    progress: bool = False,
    video: str | Path | None = None,
    distributed: RayOptions | None = None,
    plant: dict[str, Any] | None = None,
    settings: str | Path | None = None,
) -> tuple[dict[str, Any], list[EpisodeTrace]]:
    """Evaluate and return ``({"aggregate": ..., "episodes": [...], "config": ..., "featured": k}, traces)``.

    ``featured`` is the episode the plot and the video show: the first in which the evader hid (the paper's Fig. 4
    shows a hiding phase), else episode 0.  With ``video`` frames are rendered until that episode is known.
    With ``distributed`` the episodes run as Ray tasks (``train.distributed``), with the same report (outside the
    ``controller_ms_*`` timings) and traces; the video's episode is then run again here to render it.
    ``plant``: scenario fields of the true plant (``baselines.settings.PLANT_FIELDS``); ``settings``: an identified
    settings file (its plant must agree with ``plant``)."""
    integer("episodes", episodes, low=1)
    overrides, controller = _settings(settings, plant, pursuers, uncertainty=uncertainty, max_steps=max_steps)
    render_mode = "rgb_array" if video is not None else None
    env = _make_env(evader, scenario, overrides, render_mode)
    if distributed is None:
        policy = make_pursuers(pursuers, env.unwrapped.team_spec, **controller)
        if video is not None and hasattr(policy, "draw"):
            env.unwrapped.set_overlay(policy.draw)
        iterator = range(episodes)
        if progress:
            from tqdm import tqdm

            iterator = tqdm(iterator, desc=f"{pursuers} vs {evader}", unit="episode", file=sys.stderr)
        results, traces, controller_ms, featured, frames = _run_episodes(env, policy, seed, iterator, video is not None)
    else:
        check_spec("pursuers", pursuers)
        job = functools.partial(_episode_chunk, pursuers, evader, scenario, overrides, controller, seed)
        done = distributed.map(job, range(episodes), progress=f"{pursuers} vs {evader}" if progress else None)
        results, traces, controller_ms = (list(column) for column in zip(*done, strict=True))
        featured = next((k for k, summary in enumerate(results) if summary["hidden_steps"]), 0)
        if video is not None:
            policy = make_pursuers(pursuers, env.unwrapped.team_spec, **controller)
            if hasattr(policy, "draw"):
                env.unwrapped.set_overlay(policy.draw)
            frames = []
            run_episode(env, policy, seed + featured, frames)
    env.close()
    if video is not None:
        from pursuit_env.rendering import save_video

        save_video(frames, video, fps=env.metadata["render_fps"])
    report = {
        "config": {
            "pursuers": pursuers,
            "evader": evader,
            "scenario": env.unwrapped.scenario.name,
            "seed": seed,
            "episodes": episodes,
            "uncertainty": env.unwrapped.scenario.uncertainty,
            "dynamics": env.unwrapped.scenario.dynamics,
            "settings": None if settings is None else str(settings),
            "max_steps": env.unwrapped.scenario.max_steps,
            "goals": len(env.unwrapped.scenario.evader_goals),
        },
        "aggregate": aggregate(results, np.concatenate(controller_ms)),
        "episodes": results,
        "featured": featured,
    }
    return report, traces


def _make_env(evader: Any, scenario: Any, overrides: dict[str, Any], render_mode: str | None) -> Any:
    """The evaluation's ParallelEnv: ``scenario`` with its ``overrides`` (scenario fields) and a fresh ``evader``."""
    return pursuit_env.parallel_env(scenario, render_mode=render_mode, evader_policy=make_evader(evader), **overrides)


def _episode_chunk(
    pursuers: Any, evader: Any, scenario: Any, overrides: dict[str, Any], controller: dict[str, Any], seed: int, indices: list
) -> list[tuple[dict[str, Any], EpisodeTrace, np.ndarray]]:
    """Episodes ``seed + k`` for ``k`` in ``indices`` on one env and controller (built with the keywords
    ``controller``): ``(summary, trace, controller ms)`` each (what a Ray task of ``evaluate(distributed=...)`` runs)."""
    env = _make_env(evader, scenario, overrides, None)
    policy = make_pursuers(pursuers, env.unwrapped.team_spec, **controller)
    results, traces, controller_ms, _, _ = _run_episodes(env, policy, seed, indices, False)
    env.close()
    return list(zip(results, traces, controller_ms, strict=True))


def _settings(
    path: str | Path | None, plant: dict[str, Any] | None, pursuers: Any, **fields: Any
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(scenario overrides, controller keywords)`` from the plant options, an identified settings file and the
    other scenario ``fields`` given (those that are not None)."""
    plant = plant or {}
    unknown = sorted(set(plant) - set(plant_overrides(plant)))
    if unknown:
        raise ValueError(f"plant may set only the plant's fields, got {unknown}")
    given = {k: v for k, v in fields.items() if v is not None}
    if path is None:
        return {**plant, **given}, {}
    found = Settings.load(path)
    clash = {k: v for k, v in plant.items() if k in found.plant and found.plant[k] != v}
    if clash:
        raise ValueError(f"--settings {path} was identified on another plant: {found.plant}, not {clash}")
    if found.controller and pursuers not in baselines.BATCHED_POLICIES:
        raise ValueError(f"--settings: [controller] keywords apply to the reference and its variants, not {pursuers!r}")
    return {**found.scenario, **plant, **given}, dict(found.controller)


ESCAPE_METRICS = ("escape_rate", "mean_time_to_escape")


def format_table(report: dict[str, Any]) -> str:
    """The aggregate as a markdown table.  On a scenario without goals the escape metrics read "n/a (no goals)":
    an escape rate of 0 there says nothing about the pursuers."""
    c = report["config"]
    lines = [
        f"pursuers: {describe_pursuers(c['pursuers'])}",
        f"{c['pursuers']} vs {c['evader']} on {c['scenario']} ({c['episodes']} episodes, seeds {c['seed']}.."
        f"{c['seed'] + c['episodes'] - 1}, {_plant_text(c)}, max {c['max_steps']} steps)",
        "",
        "| metric | value |",
        "|---|---|",
    ]
    for key, value in report["aggregate"].items():
        shown = "n/a" if value is None else (f"{value:.4g}" if isinstance(value, float) else str(value))
        if key in ESCAPE_METRICS and not c["goals"]:
            shown = "n/a (no goals)"
        lines.append(f"| {key} | {shown} |")
    return "\n".join(lines)


def _plant_text(config: dict[str, Any]) -> str:
    """``uncertainty worst`` (the linear plant's draw) or ``nonlinear plant`` (and the settings file, if any)."""
    text = f"uncertainty {config['uncertainty']}" if config.get("dynamics", "linear") == "linear" else "nonlinear plant"
    return text + (f", settings {config['settings']}" if config.get("settings") else "")


def write_csv(report: dict[str, Any], path: str | Path) -> None:
    episodes = report["episodes"]
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(episodes[0]))
        writer.writeheader()
        writer.writerows(episodes)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pursuit-eval",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=describe_policies(),
    )
    parser.add_argument(
        "--pursuers", default="reference", help="pursuer policy name, saved SB3 model (.zip) or RLlib checkpoint (dir)"
    )
    parser.add_argument(
        "--evader", default="waypoints", help="scripted evader name, saved SB3 model (.zip) or RLlib checkpoint (dir)"
    )
    parser.add_argument("--scenario", default="paper", help=f"one of {pursuit_env.scenario_names()} or a .toml path")
    parser.add_argument("--uncertainty", choices=UNCERTAINTY_MODES, default=None, help="override the scenario's model draw")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the first episode")
    parser.add_argument("--episodes", type=positive_int, default=DEFAULT_EPISODES)
    parser.add_argument("--max-steps", type=positive_int, default=DEFAULT_MAX_STEPS, help="truncate episodes after this")
    parser.add_argument("--json", type=Path, default=None, help="write {aggregate, episodes, config} here")
    parser.add_argument("--csv", type=Path, default=None, help="write one row per episode here")
    parser.add_argument(
        "--plot",
        type=_optional_path,
        default=Path("eval_fig4.png"),
        help="Figure 4 of the first episode in which the evader hid ('' to skip)",
    )
    parser.add_argument("--video", type=Path, default=None, help="GIF/MP4 of the first episode in which the evader hid")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    add_ray_arguments(parser)
    parser.add_argument("--settings", type=Path, default=None, help="identified settings (python -m baselines.identify)")
    add_plant_arguments(parser)
    return parser


def cli(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the command line and return the report (``main`` is the console-script entry point)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_arguments(parser, args)
    try:
        distributed = ray_options(args.ray, args.address, args.ray_workers)
        report, traces = evaluate(
            args.pursuers,
            args.evader,
            args.scenario,
            args.uncertainty,
            args.seed,
            args.episodes,
            args.max_steps,
            progress=not args.no_progress,
            video=args.video,
            distributed=distributed,
            plant=plant_overrides(args),
            settings=args.settings,
        )
    except (ValueError, RayUnavailable) as exc:
        parser.error(str(exc))
    print(format_table(report))
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2))
    if args.csv is not None:
        write_csv(report, args.csv)
    k = report["featured"]
    seed = args.seed + k
    if args.plot is not None:
        from .plots import plot_episode

        scenario = pursuit_env.load_scenario(args.scenario)
        plot_episode(traces[k], scenario, args.plot, title=f"{args.pursuers} vs {args.evader}, seed {seed}")
    written = [str(path) for path in (args.plot, args.video) if path is not None]
    if written:
        hid = report["episodes"][k]["hidden_steps"] > 0
        why = "the first in which the evader hid" if hid else "no episode had the evader hide"
        print(f"\nFigure 4 / video of episode {k} (seed {seed}; {why}) written to {' and '.join(written)}")
    return report


def main(argv: list[str] | None = None) -> None:
    cli(argv)


def _check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Exit with a message on what argparse cannot check alone: output folders, video format, Ray options."""
    for name in ("json", "csv", "plot", "video"):
        path = getattr(args, name)
        if path is not None and not path.resolve().parent.is_dir():
            parser.error(f"--{name}: directory {str(path.parent)!r} does not exist")
    if args.video is not None and args.video.suffix.lower() not in (".gif", ".mp4"):
        parser.error(f"--video must end in .gif or .mp4, got {str(args.video)!r}")
    if args.ray_workers is not None and not args.ray:
        parser.error("--ray-workers needs --ray")


def _optional_path(text: str) -> Path | None:
    return Path(text) if text else None


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    return _integer_at_least(text, 1)


def non_negative_int(text: str) -> int:
    """An argparse type: an integer >= 0."""
    return _integer_at_least(text, 0)


def _integer_at_least(text: str, low: int) -> int:
    try:
        return integer("value", int(text), low=low)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None


if __name__ == "__main__":
    main()
