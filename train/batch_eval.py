"""Many seeded evaluation episodes at once, over the batched simulation core.

``run_episodes(pursuers, evader, scenario, seeds)`` plays one episode per seed, as ``pursuit-eval`` plays it (the
same world, the same scripted evader, the same controller), but ``n_worlds`` of them side by side in one
``Simulation``: the reference and its variants step every world's team in one call (``act_worlds``), a waypoint-mode
model's pursuers are flown by one batched safe inner loop, and a learned evader or pursuer network sees one batch per
step.  That makes evaluations over hundreds of held-out seeds (``benchmarks/adversary.py``) affordable.

Worlds work through the seeds as a queue: when a world's episode ends it takes the next seed (its generator re-seeded,
its controllers reset), so an episode does not depend on ``n_worlds`` or on which world plays it.  Per episode the
result holds the outcome (``captured``, ``escaped``, ``held``), its length, the goal reached, the pursuer-steps inside
zones and the steps the evader hid; for the first ``record`` seeds also the evader's and the pursuers' paths and the
evader's observations and actions (a scripted evader's, for imitation: ``train.curriculum.imitate``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from typing import Any

import numpy as np

import baselines
from pursuit_env.checks import integer, number
from pursuit_env.geometry import GoalMap
from pursuit_env.scenarios import load_scenario
from pursuit_env.simulator import Simulation
from pursuit_env.team import TeamSpec

from .policies import _is_model_path, check_spec, load_model, make_evader, make_pursuers, model_config
from .waypoints import WaypointActions, pursuer_action_size

OUTCOMES = ("captured", "escaped", "held")


@dataclasses.dataclass
class Episode:
    """One evaluated episode."""

    seed: int
    outcome: str  # "captured", "escaped" or "held" (neither until truncation)
    steps: int
    time: float  # seconds
    goal: int | None  # index in ``evader_goals`` of the goal reached, None unless escaped
    zone_steps: int  # pursuer-steps that ended inside a zone
    hidden_steps: int  # steps that ended with the evader inside a zone
    fallbacks: int = 0  # the pursuer policy's solver fallbacks in the episode, where it counts them
    evader_path: np.ndarray | None = None  # (steps + 1, 2) with ``record``
    pursuer_paths: np.ndarray | None = None  # (steps + 1, n, 2) with ``record``
    evader_observations: np.ndarray | None = None  # (steps, E) float32, what the evader saw before each step
    evader_actions: np.ndarray | None = None  # (steps, 2), what it did (the scripted evader's or the model's action)


class BatchedPursuers:
    """A pursuer policy over ``n_worlds`` worlds: ``act(observations (W, n, P)) -> actions (W, n, 3)``, ``reset(worlds)``.

    Names in ``baselines.BATCHED_POLICIES`` step every world in one call; a saved model trained with parameter
    sharing predicts one batch of every world's pursuers (in waypoint mode flown by one batched ``WaypointActions``);
    other names (``greedy``, ``nominal_mpc``) run one controller per world.

    :param spec: a pursuer policy name, a saved SB3 model (.zip) or a loaded one (anything with ``predict``).
    :param team: the team's ``TeamSpec``.
    :param n_worlds: number of worlds (>= 1).
    :param action_mode: a loaded model's ``"direct"`` or ``"waypoint"`` actions (a saved one's ``model.json`` says).
    """

    def __init__(self, spec: Any, team: TeamSpec, n_worlds: int, action_mode: str = "direct") -> None:
        self.n_worlds = integer("n_worlds", n_worlds, low=1)
        self.team = team
        self.batched = self.model = self.waypoints = None
        self.controllers: list[Any] = []
        if _is_model_path(spec):
            check_spec("pursuers", spec)
            spec, action_mode = load_model(spec), model_config(spec).get("action_mode", "direct")
        if hasattr(spec, "predict"):
            pursuer_action_size(action_mode)  # a ValueError naming action_mode
            self.model = spec
            if action_mode == "waypoint":
                self.waypoints = WaypointActions(team, n_worlds=self.n_worlds)
        elif isinstance(spec, str) and spec in baselines.BATCHED_POLICIES:
            self.batched = baselines.make_pursuer_policy(spec, team, n_worlds=self.n_worlds)
        else:
            check_spec("pursuers", spec)
            self.controllers = [make_pursuers(spec, team) for _ in range(self.n_worlds)]

    def reset(self, worlds: Any = None) -> None:
        """Start new episodes in ``worlds`` (every world by default)."""
        chosen = range(self.n_worlds) if worlds is None else [int(w) for w in worlds]
        if self.batched is not None:
            self.batched.reset(None if worlds is None else list(chosen))
        elif self.waypoints is not None:
            self.waypoints.reset(None if worlds is None else list(chosen))
        for w in chosen if self.controllers else ():
            self.controllers[w].reset()

    def act(self, observations: np.ndarray) -> np.ndarray:
        """Actions (W, n, 3) from every world's pursuer observations (W, n, P)."""
        if self.batched is not None:
            return self.batched.act_worlds(observations)
        W, n = self.n_worlds, self.team.n_pursuers
        if self.model is not None:
            flat = np.asarray(observations, dtype=np.float32).reshape(W * n, -1)
            actions, _ = self.model.predict(flat, deterministic=True)
            actions = np.asarray(actions, dtype=float).reshape(W, n, -1)
            return self.waypoints.worlds(observations, actions) if self.waypoints is not None else actions
        names = self.team.names
        out = np.zeros((W, n, 3))
        for w, controller in enumerate(self.controllers):
            chosen = controller({a: observations[w, i] for i, a in enumerate(names)})
            out[w] = [chosen[a] for a in names]
        return out

    @property
    def fallbacks(self) -> np.ndarray:
        """Solver fallbacks of each world's current episode (W,), where the policy counts them."""
        tracker = getattr(self.batched, "tracker", None) or getattr(self.waypoints, "tracker", None)
        if tracker is not None:
            return tracker.world_fallbacks.sum(axis=1)
        return np.array([getattr(c, "fallback_count", 0) for c in self.controllers] or [0] * self.n_worlds)


def run_episodes(
    pursuers: Any,
    evader: Any,
    scenario: Any = "paper_escape",
    seeds: Iterable[int] = range(10),
    n_worlds: int = 32,
    record: int = 0,
    action_noise: float = 0.0,
    **overrides: Any,
) -> list[Episode]:
    """One episode per seed of ``pursuers`` against ``evader`` (names or saved models, as ``pursuit-eval`` takes
    them, or loaded SB3 models: pursuers then ``(model, action_mode)``), ``n_worlds`` at a time; the episodes in the
    order of ``seeds``.

    :param scenario: a scenario name, TOML path or ``Scenario``; ``overrides`` are ``Scenario`` fields.
    :param seeds: the episodes' seeds (distinct integers >= 0, at least one).
    :param n_worlds: worlds played side by side (>= 1; at most one per seed is used).
    :param record: keep the evader's and pursuers' paths of the first ``record`` episodes (>= 0).
    :param action_noise: a scripted evader's executed actions get Gaussian noise of this standard deviation (>= 0;
        drawn from a generator seeded with the episode's seed), while the recorded actions stay the evader's own:
        demonstrations that also show how the evader recovers from a deviation (DART).
    """
    seeds = [integer("seeds", int(s), low=0) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be at least one distinct integer, got {len(seeds)} with {len(set(seeds))} distinct")
    integer("n_worlds", n_worlds, low=1)
    record = integer("record", record, low=0)
    action_noise = number("action_noise", action_noise, low=0.0)
    s = load_scenario(scenario, **overrides)
    W = min(n_worlds, len(seeds))
    model = _evader_model(evader, action_noise)
    sim = Simulation(s, n_worlds=W, evader_policies=None if model is not None else [make_evader(evader) for _ in range(W)])
    spec, action_mode = pursuers if isinstance(pursuers, tuple) else (pursuers, "direct")
    controller = BatchedPursuers(spec, TeamSpec.from_scenario(s), W, action_mode)
    queue = _Queue(seeds, record, W, GoalMap(s.evader_goals, s.arena_diagonal))
    sim.reset(seeds=seeds[:W])
    controller.reset()
    queue.begin(sim, range(W))
    while (queue.episode_of >= 0).any():
        pursuer_obs, evader_obs = sim.observe()
        actions = controller.act(pursuer_obs)
        if model is None:
            moves = sim.scripted_evader_actions()  # what sim.step(actions) would ask the scripted evaders
        else:
            moves = np.asarray(model.predict(evader_obs, deterministic=True)[0], dtype=float)
        queue.saw(evader_obs, moves)
        if action_noise:
            moves = moves + np.stack([rng.normal(0.0, action_noise, 2) for rng in queue.noise])
        restart = queue.after(sim, sim.step(actions, moves), controller.fallbacks)
        if restart:
            sim.reset(worlds=restart, seeds=[seeds[queue.episode_of[w]] for w in restart])
            controller.reset(restart)
            queue.begin(sim, restart)
    return queue.results  # type: ignore[return-value]


def _evader_model(evader: Any, action_noise: float) -> Any:
    """The SB3 model that ``evader`` is or names, or None for a scripted evader (checked)."""
    model = evader if hasattr(evader, "predict") else None
    if model is None:
        check_spec("evader", evader)
        model = load_model(evader) if _is_model_path(evader) else None
    if model is not None and action_noise:
        raise ValueError("action_noise is for scripted evaders; a model's actions are its own")
    return model


class _Queue:
    """The seeds that the ``n_worlds`` worlds of one ``run_episodes`` work through, and what each world's current
    episode has counted and recorded so far (read from the simulation its methods are given).  ``episode_of[w]``: the
    index in ``seeds`` of the episode world ``w`` plays (-1: none left)."""

    def __init__(self, seeds: list[int], record: int, n_worlds: int, goals: GoalMap) -> None:
        W = n_worlds
        self.seeds, self.record, self.goals = seeds, record, goals
        self.episode_of = np.arange(W)
        self.next_episode = W
        self.zone_steps, self.hidden_steps = np.zeros(W, np.int64), np.zeros(W, np.int64)
        self.trails: dict[int, list[np.ndarray]] = {}  # world -> positions so far, while its episode is recorded
        self.seen: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}  # world -> (observation, action) so far
        self.noise: list[Any] = [None] * W  # each world's noise generator, set by begin
        self.results: list[Episode | None] = [None] * len(seeds)

    def begin(self, sim: Simulation, worlds: Iterable[int]) -> None:
        """Count and record afresh in ``worlds``, just reset to the episodes ``episode_of`` names."""
        worlds = list(worlds)
        for w in worlds:
            k = int(self.episode_of[w])
            self.noise[w] = np.random.default_rng([self.seeds[k], 1])  # one stream per episode, from its seed
            self.zone_steps[w] = self.hidden_steps[w] = 0
            if k < self.record:
                self.trails[w], self.seen[w] = [], []
        self._note(sim, worlds)

    def saw(self, evader_observations: np.ndarray, moves: np.ndarray) -> None:
        """Record what the evaders of the recorded episodes saw and did (before any action noise)."""
        for w in self.trails:
            self.seen[w].append((evader_observations[w].copy(), np.asarray(moves[w], dtype=float)))

    def after(self, sim: Simulation, outcome: Any, fallbacks: np.ndarray) -> list[int]:
        """Count a step, close the episodes it ended (with each world's ``fallbacks`` so far) and hand their worlds
        the next seeds; returns the worlds to reset (those with an episode left)."""
        self.zone_steps += outcome.inside.sum(axis=1)
        self.hidden_steps += sim.zones.inside(sim.evader_position)
        self._note(sim, list(self.trails))
        done = np.flatnonzero((outcome.terminated | outcome.truncated) & (self.episode_of >= 0)).tolist()
        for w in done:
            k = int(self.episode_of[w])
            trail, pairs = self.trails.pop(w, None), self.seen.pop(w, None)
            zones, hidden = int(self.zone_steps[w]), int(self.hidden_steps[w])
            self.results[k] = _episode(self.seeds[k], sim, outcome, self.goals, w, zones, hidden, trail, pairs)
            self.results[k].fallbacks = int(fallbacks[w])
            self.episode_of[w] = self.next_episode if self.next_episode < len(self.seeds) else -1
            self.next_episode += 1
        return [w for w in done if self.episode_of[w] >= 0]

    def _note(self, sim: Simulation, worlds: Iterable[int]) -> None:
        for w in worlds:
            if w in self.trails:
                positions = sim.pursuer_state[w, :, :2], sim.evader_position[w][None]
                self.trails[w].append(np.concatenate(positions))


def _episode(
    seed: int, sim: Simulation, outcome: Any, goals: GoalMap, w: int, zones: int, hidden: int, path: Any, pairs: Any
) -> Episode:
    """World ``w``'s episode, ended at this step."""
    kind = "captured" if outcome.captured[w] else "escaped" if outcome.escaped[w] else "held"
    goal = None
    if kind == "escaped":
        goal = int(np.argmax(goals.query(sim.evader_position[w])[2]))
    steps = int(sim.step_count[w])
    trail = np.stack(path) if path is not None else None
    episode = Episode(seed, kind, steps, steps * sim.scenario.dt, goal, zones, hidden)
    if trail is not None:
        episode.evader_path, episode.pursuer_paths = trail[:, -1], trail[:, :-1]
        episode.evader_observations = np.stack([o for o, _ in pairs]).astype(np.float32)
        episode.evader_actions = np.stack([a for _, a in pairs])
    return episode


def summarize(episodes: list[Episode]) -> dict[str, Any]:
    """Aggregate of a list of episodes: counts and rates of each outcome, mean time to escape and to capture (None
    without one), pursuer-steps in zones, and how many escapes went through each goal."""
    n = len(episodes)
    outcome = [e.outcome for e in episodes]

    def mean_time(kind: str) -> float | None:
        times = [e.time for e in episodes if e.outcome == kind]
        return float(np.mean(times)) if times else None

    goals: dict[int, int] = {}
    for e in episodes:
        if e.goal is not None:
            goals[e.goal] = goals.get(e.goal, 0) + 1
    return {
        "episodes": n,
        **{kind: outcome.count(kind) for kind in OUTCOMES},
        "escape_rate": outcome.count("escaped") / n if n else 0.0,
        "capture_rate": outcome.count("captured") / n if n else 0.0,
        "mean_time_to_escape": mean_time("escaped"),
        "mean_time_to_capture": mean_time("captured"),
        "zone_steps": int(sum(e.zone_steps for e in episodes)),
        "fallbacks": int(sum(e.fallbacks for e in episodes)),
        "escapes_by_goal": dict(sorted(goals.items())),
    }
