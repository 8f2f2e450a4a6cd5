"""``pursuit-play``: drive the evader yourself, live, against a pursuer policy (the paper's second experiment has a
person steer the ground robot against the quadrotors).

    pursuit-play                                          # arrows / WASD against the reference on `paper`
    pursuit-play --pursuers reference_minimax --scenario two_zones --record game.keys
    pursuit-play --keys game.keys --headless              # replay a game without a window, as fast as it runs

The arrows or WASD steer the evader at full speed (diagonals too), space or no key stands still, a gamepad's stick
or hat steers as the same keys; p pauses, r restarts the episode (same seed, same world), q, Esc or closing the
window quits.  The env steps at its ``dt`` in real time.  The window shows the zones, the pursuers with their
altitudes, their safety ellipses and dummy evaders, and while the evader hides its reachable set and the coverage
targets; the text bar gives the time, the hidden time, the nearest pursuer's distance and the controller's time
per step, and says when the controller falls behind real time (a step's controller call longer than ``dt``).

On exit it prints the metrics table of ``pursuit-eval`` and writes the episode being played: ``--json`` (the
``pursuit-eval`` report of one episode, each hidden interval added, with wall-clock timing in a separate
``timing`` field), ``--video`` (a GIF or MP4 of the frames shown, at half size), ``--record`` (the key log) and
``--screenshot`` (the last frame, full size).  ``--keys FILE`` replays a key log (format: ``train.keylog``), in
the window or, with ``--headless``, with none; a replay runs as fast as it can unless ``--realtime``.  A replay of
a game's key log gives the game's JSON again, bit for bit, outside ``timing``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import pursuit_env
from pursuit_env.scenario import UNCERTAINTY_MODES
from pursuit_env.team import EVADER

from .evaluate import format_table, non_negative_int, positive_int
from .keylog import Keys, keys_to_action, read_key_log, write_key_log
from .metrics import EpisodeRecorder, EpisodeTrace, aggregate
from .play_input import Keyboard, Replay, WindowLoop
from .policies import describe_policies, make_pursuers

DEFAULT_MAX_STEPS = 400
TIMING_KEYS = ("controller_ms_mean", "controller_ms_p95")
HELP_LINE = "arrows/WASD move, space stands still, p pause, r restart, q quit"


class Game:
    """A person's evader against a pursuer policy, one episode at a time, with its metrics, key log and frames.

    :param pursuers: a pursuer policy name (``baselines.PURSUER_POLICIES``) or a saved SB3 model (.zip).
    :param scenario: a scenario name or TOML path.
    :param seed: the episode's seed (a restart replays the same world).
    :param uncertainty: override of the scenario's model draw, or None.
    :param max_steps: truncate the episode after this many steps.
    :param window: the ``pursuit_env.window.Window`` frames are drawn in (shown or off screen), or None.
    :param keep_frames: keep every step's frame (half size) for a video.
    """

    def __init__(
        self,
        pursuers: str = "reference",
        scenario: str = "paper",
        seed: int = 0,
        uncertainty: str | None = None,
        max_steps: int | None = DEFAULT_MAX_STEPS,
        window: Any = None,
        keep_frames: bool = False,
    ) -> None:
        overrides: dict[str, Any] = {}
        if uncertainty is not None:
            overrides["uncertainty"] = uncertainty
        if max_steps is not None:
            overrides["max_steps"] = max_steps
        self.env = pursuit_env.parallel_env(scenario, **overrides)
        self.scenario = self.env.unwrapped.scenario
        self.pursuer_names = list(self.env.unwrapped.pursuers)
        self.pursuers = pursuers
        self.policy = make_pursuers(pursuers, self.env.unwrapped.team_spec)
        self.seed = seed
        self.window = window
        self.keep_frames = keep_frames
        self.restart()

    def restart(self) -> None:
        """Start the episode afresh: same seed, a reset policy, an empty key log and no frames."""
        self.observations, _ = self.env.reset(seed=self.seed)
        self.policy.reset()
        self.recorder = EpisodeRecorder(self.env)
        self.key_log: list[Keys] = []
        self.frames: list[np.ndarray] = []
        self.last_ms = 0.0
        self.behind = 0

    @property
    def over(self) -> bool:
        """Whether the episode has ended (capture, escape or truncation)."""
        return not self.env.agents

    def step(self, keys: Keys) -> None:
        """One env step with the evader steered by the held ``keys`` and the pursuers by the policy (timed)."""
        if self.over:
            raise RuntimeError("the episode has ended; restart() first")
        start = time.perf_counter()
        actions = self.policy({a: self.observations[a] for a in self.pursuer_names})
        elapsed = time.perf_counter() - start
        actions[EVADER] = keys_to_action(keys)
        self.observations, _, _, _, infos = self.env.step(actions)
        info = infos[self.pursuer_names[0]]
        self.recorder.observe(elapsed, captured=bool(info["captured"]), escaped=bool(info["escaped"]))
        self.key_log.append(keys)
        self.last_ms = elapsed * 1e3
        self.behind += elapsed > self.scenario.dt

    # ------------------------------------------------------------------ the view
    def status(self, state: str = "") -> list[str]:
        """The text bar: time, hidden time, nearest distance, controller time per step; then ``state``."""
        truth = self.env.unwrapped.ground_truth()
        trace, dt = self.recorder.trace, self.scenario.dt
        hidden = f"hidden {len(self.recorder.hidden_distances) * dt:.1f} s"
        if truth["evader_hidden"]:
            hidden += f" (now {truth['time_since_seen']:.1f})"
        ms = self.recorder.controller_seconds
        mean = f"{np.mean(ms) * 1e3:.1f}" if ms else "-"
        behind = "   BEHIND REAL TIME" if self.last_ms > dt * 1e3 else ""
        first = (
            f"t {truth['time']:.1f} s   {hidden}   nearest {trace.min_distance[-1]:.2f} m   "
            f"controller {self.last_ms:.1f} ms/step (mean {mean}, real time {dt * 1e3:.0f}){behind}"
        )
        return [first, state or HELP_LINE]

    def outcome(self) -> str:
        """How the episode ended ("captured at 12.3 s", "escaped ...", "held ..."), or "" while it runs."""
        if not self.over:
            return ""
        r = self.recorder
        how = "captured" if r.captured_at is not None else "escaped" if r.escaped_at is not None else "held"
        return f"{how} at {r.trace.time[-1]:.1f} s"

    def draw(self, state: str = "", keep: bool = False) -> None:
        """Draw the current state in the window (if any); ``keep`` adds the frame to the video."""
        if self.window is None:
            return
        trace = self.recorder.trace
        overlay = self.policy.overlay() if hasattr(self.policy, "overlay") else None
        self.window.draw(
            self.env.unwrapped.ground_truth(), np.array(trace.pursuers), np.array(trace.evader), overlay, self.status(state)
        )
        if keep and self.keep_frames:
            self.frames.append(self.window.frame(scale=0.5))

    # ------------------------------------------------------------------ the record
    def report(self) -> dict[str, Any]:
        """The episode in ``pursuit-eval``'s report form (one episode, evader ``human``), with each hidden interval
        in the episode and the wall-clock fields in ``timing`` (the rest is the same on every replay)."""
        summary = self.recorder.summary(
            self.seed, getattr(self.policy, "fallback_count", 0), getattr(self.policy, "solves", 0)
        )
        ms = np.array(self.recorder.controller_seconds) * 1e3
        totals = aggregate([summary], ms)
        timing = {key: summary.pop(key) for key in TIMING_KEYS}
        for key in TIMING_KEYS:
            totals.pop(key)
        timing.update(steps_behind_real_time=int(self.behind), real_time_ms=self.scenario.dt * 1e3)
        summary["hidden_intervals"] = hidden_intervals(self.recorder.trace)
        s = self.scenario
        config = {
            "pursuers": self.pursuers if isinstance(self.pursuers, str) else str(self.pursuers),
            "evader": "human",
            "scenario": s.name,
            "seed": self.seed,
            "episodes": 1,
            "uncertainty": s.uncertainty,
            "max_steps": s.max_steps,
            "goals": len(s.evader_goals),
        }
        return {"config": config, "aggregate": totals, "episodes": [summary], "featured": 0, "timing": timing}

    def close(self) -> None:
        self.env.close()
        if self.window is not None:
            self.window.close()


def hidden_intervals(trace: EpisodeTrace) -> list[list[float | None]]:
    """``[start, end]`` seconds of each stretch the evader hid: from its first hidden step to the step it was seen
    again (``end`` None if it still hid at the end)."""
    intervals: list[list[float | None]] = []
    for t, hidden, was in zip(trace.time[1:], trace.hidden[1:], trace.hidden[:-1], strict=True):
        if hidden and not was:
            intervals.append([t, None])
        elif was and not hidden and intervals:
            intervals[-1][1] = t
    return intervals


def replay_headless(game: Game, steps: list[Keys], realtime: bool = False) -> None:
    """Step ``game`` through the key log ``steps`` until it or the episode ends, drawing frames only if the game has
    an (off-screen) window; ``realtime`` paces the steps at ``dt``."""
    game.draw(keep=True)
    deadline = time.perf_counter()
    for n, keys in enumerate(steps, start=1):
        if game.over:
            break
        game.step(keys)
        game.draw(game.outcome() or f"replay: step {n} of {len(steps)}", keep=True)
        if realtime:
            deadline += game.scenario.dt
            time.sleep(max(0.0, deadline - time.perf_counter()))


def play(
    pursuers: str = "reference",
    scenario: str = "paper",
    seed: int = 0,
    uncertainty: str | None = None,
    max_steps: int | None = DEFAULT_MAX_STEPS,
    keys: str | Path | None = None,
    headless: bool = False,
    realtime: bool = False,
    video: bool = False,
    screenshot: str | Path | None = None,
) -> Game:
    """Play (or with ``keys`` replay) one game and return it, ended; ``video`` keeps its frames.  Without
    ``headless`` the game runs in a window; with it a window is drawn off screen only if ``video`` or
    ``screenshot`` needs frames.  ``game.report()`` is the record."""
    steps = read_key_log(keys) if keys is not None else None
    if headless and steps is None:
        raise ValueError("headless needs a key log to replay (keys)")
    game = Game(pursuers, scenario, seed, uncertainty, max_steps, keep_frames=video)
    try:
        if not headless or video or screenshot is not None:
            from pursuit_env.window import Window

            game.window = Window(game.scenario, show=not headless, title="pursuit-play")
        _run(game, steps, headless, realtime)
        if screenshot is not None:
            game.window.save(screenshot)
    finally:
        game.close()
    return game


def _run(game: Game, steps: list[Keys] | None, headless: bool, realtime: bool) -> None:
    """The game live (no ``steps``) or replayed, in its window or headless; says so if the log outlasted it."""
    if headless:
        replay_headless(game, steps, realtime)
    else:
        source = Keyboard(game.window.pygame) if steps is None else Replay(steps)
        WindowLoop(game, source, realtime=steps is None or realtime).run()
    if steps is not None and game.over and len(game.key_log) < len(steps):
        left = len(steps) - len(game.key_log)
        print(f"the episode ended after {len(game.key_log)} steps; the key log's last {left} lines were not played")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pursuit-play",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=describe_policies(),
    )
    parser.add_argument("--pursuers", default="reference", help="pursuer policy name or saved SB3 model (.zip)")
    parser.add_argument("--scenario", default="paper", help=f"one of {pursuit_env.scenario_names()} or a .toml path")
    parser.add_argument("--uncertainty", choices=UNCERTAINTY_MODES, default=None, help="override the scenario's model draw")
    parser.add_argument("--seed", type=non_negative_int, default=0, help="seed of the episode (a restart keeps it)")
    parser.add_argument("--max-steps", type=positive_int, default=DEFAULT_MAX_STEPS, help="truncate the episode after this")
    parser.add_argument("--json", type=_optional_path, default=Path("play.json"), help="the episode's report ('' to skip)")
    parser.add_argument("--video", type=_optional_path, default=Path("play.gif"), help="GIF/MP4 of the episode ('' to skip)")
    parser.add_argument("--record", type=Path, default=None, help="write the episode's key log here")
    parser.add_argument("--keys", type=Path, default=None, help="replay this key log instead of reading the keyboard")
    parser.add_argument("--headless", action="store_true", help="replay --keys without a window")
    parser.add_argument("--realtime", action="store_true", help="replay --keys at dt per step, not as fast as it can")
    parser.add_argument("--screenshot", type=Path, default=None, help="write the last frame here (PNG)")
    return parser


def _check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    for name in ("json", "video", "record", "screenshot"):
        path = getattr(args, name)
        if path is not None and not path.resolve().parent.is_dir():
            parser.error(f"--{name}: directory {str(path.parent)!r} does not exist")
    if args.video is not None and args.video.suffix.lower() not in (".gif", ".mp4"):
        parser.error(f"--video must end in .gif or .mp4, got {str(args.video)!r}")
    if args.keys is None and (args.headless or args.realtime):
        flag = "headless" if args.headless else "realtime"
        parser.error(f"--{flag} needs --keys FILE (a live game runs in a window, in real time)")


def cli(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the command line and return the report (``main`` is the console-script entry point)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_arguments(parser, args)
    try:
        game = play(
            args.pursuers, args.scenario, args.seed, args.uncertainty, args.max_steps, args.keys, args.headless,
            args.realtime, video=args.video is not None, screenshot=args.screenshot,
        )  # fmt: skip
    except (ValueError, ImportError, RuntimeError) as exc:
        parser.error(str(exc))
    report = game.report()
    print(format_table(report))
    t = report["timing"]
    print(
        f"\ncontroller {t['controller_ms_mean']:.2f} ms per step (p95 {t['controller_ms_p95']:.2f}; real time "
        f"{t['real_time_ms']:.0f}); {t['steps_behind_real_time']} steps behind real time"
    )
    written = []
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2))
        written.append(args.json)
    if args.video is not None and game.frames:
        from pursuit_env.rendering import save_video

        save_video(game.frames, args.video, fps=max(1, round(1 / game.scenario.dt)))
        written.append(args.video)
    if args.record is not None:
        written.append(write_key_log(args.record, game.key_log))
    if args.screenshot is not None:
        written.append(args.screenshot)
    if written:
        print(f"written: {', '.join(str(p) for p in written)}")
    return report


def main(argv: list[str] | None = None) -> None:
    cli(argv)


def _optional_path(text: str) -> Path | None:
    return Path(text) if text else None


if __name__ == "__main__":
    main()
