"""The simulation core: N worlds of one scenario stepped as arrays (leading dimension = world).

This is the only place where physics, sensing, rewards and observations are computed; the PettingZoo env is a
batch-of-one view over it, and vectorized views use it with many worlds.  Each world owns a
``numpy.random.Generator``, drawn from in a fixed order, so a world's episode depends only on its seed and its
actions, never on how many worlds are stepped beside it.  A world's generator draws, at reset: the spawns, the
true models (linear plant, unless ``nominal``) or the gusts (nonlinear plant, with ``wind_gust``), then the scripted
evader's seed; at each step: the models (``time_varying``, linear plant) or the gusts, the disturbance, the
observation noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import kernels
from .actions import check_action
from .checks import integer
from .geometry import GoalMap, ZoneMap, ray_directions
from .observations import evader_layout, pursuer_layout, state_layout
from .quadrotor import QuadrotorPlant
from .scenario import Scenario
from .team import EVADER, input_limits, model_set

_SPAWN_BATCH = 64
_SPAWN_ROUNDS = 50


@dataclass(frozen=True)
class StepOutcome:
    """What one step produced, per world (shape (W,) unless noted)."""

    reward: np.ndarray  # team reward of the pursuers; the evader's is its negative
    captured: np.ndarray
    escaped: np.ndarray  # the evader reached a goal (and was not captured on the same step)
    terminated: np.ndarray
    truncated: np.ndarray
    inside: np.ndarray  # (W, n): pursuer inside a zone after the step
    evader_visible: np.ndarray
    min_distance: np.ndarray  # nearest pursuer's horizontal distance to the true evader


class Simulation:
    """``n_worlds`` independent copies of ``scenario``.

    State arrays (public, read-only by convention):

    - ``pursuer_state`` (W, n, 6): ``[x, y, z, vx, vy, vz]`` of each pursuer.
    - ``evader_position`` (W, 2).
    - ``step_count`` (W,): steps since reset.
    - ``evader_visible`` (W,): seen by the pursuers this step.
    - ``last_seen`` (W, 2) and ``last_seen_step`` (W,): the last observed evader position (the entry point while
      it hides) and when.
    - ``zeta`` (W, n, n_delta): each pursuer's true model as coefficients of eq. (9); ``A``, ``B`` the matrices
      (the linear plant's; with ``dynamics="nonlinear"`` ``zeta`` is zero and the matrices are unused).
    - ``plant``: the nonlinear plant (``pursuit_env.quadrotor.QuadrotorPlant``: attitudes and gusts), or None.

    :param scenario: the world.
    :param n_worlds: number of worlds stepped together (>= 1).
    :param evader_policies: optional scripted evader per world (see ``pursuit_env.evaders``); each is reset with a
        generator derived from its world's seed, and drives the evader when ``step`` gets no evader actions.
    """

    def __init__(self, scenario: Scenario, n_worlds: int = 1, evader_policies: Sequence[Any] | None = None) -> None:
        n_worlds = integer("n_worlds", n_worlds, low=1)
        if evader_policies is not None and len(evader_policies) != n_worlds:
            raise ValueError(f"evader_policies must hold one policy per world ({n_worlds}), got {len(evader_policies)}")
        self.evader_policies = list(evader_policies) if evader_policies is not None else None
        s = self.scenario = scenario
        self.n_worlds = W = n_worlds
        self.n_pursuers = n = s.n_pursuers
        self.uncertainty = model_set(s)
        self.zones = ZoneMap(s.polygons, s.sensor_range)
        self.goals = GoalMap(s.evader_goals, s.arena_diagonal)
        self.ray_directions = ray_directions(s.n_rays)
        self._ray_inverse = self.zones.ray_inverse(self.ray_directions)  # (K, E)
        self.input_scale = input_limits(s)
        self.altitudes = s.altitudes
        self.arena_low = np.array(s.arena[:2])
        self.arena_high = np.array(s.arena[2:])
        self._arena = np.array(s.arena, dtype=float)
        self._evader_step = s.evader_speed * s.dt
        self.pursuer_layout = pursuer_layout(s)
        self.evader_layout = evader_layout(s)
        self.state_layout = state_layout(s)
        self._others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=int).reshape(n, n - 1)
        self._observation_gathers()
        self._bounds = tuple(
            getattr(layout, side).astype(np.float64)
            for layout in (self.pursuer_layout, self.evader_layout)
            for side in ("low", "high")
        )

        self.rngs = [np.random.default_rng() for _ in range(W)]
        self.pursuer_state = np.zeros((W, n, 6))
        self.evader_position = np.zeros((W, 2))
        self.step_count = np.zeros(W, dtype=np.int64)
        self.evader_visible = np.ones(W, dtype=bool)
        self.last_seen = np.zeros((W, 2))
        self.last_seen_step = np.zeros(W, dtype=np.int64)
        self.zeta = np.zeros((W, n, self.uncertainty.n_delta))
        self.A, self.B = self.uncertainty.matrices(self.zeta)
        self.plant = QuadrotorPlant(s, W) if s.dynamics == "nonlinear" else None
        self._observation_cache: tuple[np.ndarray, np.ndarray] | None = None
        self._inside: np.ndarray | None = None  # (W, n + 1): pursuers and evader inside a zone, as of the last step

    # ------------------------------------------------------------------ reset
    def reset(self, worlds: np.ndarray | list[int] | None = None, seeds: list[int | None] | None = None) -> None:
        """Start new episodes in ``worlds`` (default: all).  A seed re-creates that world's generator;
        ``None`` continues its current stream (Gymnasium's convention)."""
        worlds = np.arange(self.n_worlds) if worlds is None else np.asarray(worlds, dtype=int)
        if seeds is None:
            seeds = [None] * len(worlds)
        if len(seeds) != len(worlds):
            raise ValueError(f"seeds must have one entry per world ({len(worlds)}), got {len(seeds)}")
        for w, seed in zip(worlds.tolist(), seeds, strict=True):
            if seed is not None:
                self.rngs[w] = np.random.default_rng(seed)
            self._reset_world(w)
        self._observation_cache = None
        self._inside = None

    def _reset_world(self, w: int) -> None:
        s, rng = self.scenario, self.rngs[w]
        evader = np.array(s.evader_spawn) if s.evader_spawn is not None else self._draw_free(rng, s.evader_spawn_region, None)
        if s.pursuer_spawns is not None:
            pursuers = np.array(s.pursuer_spawns)
        else:
            pursuers = np.stack([self._draw_free(rng, s.pursuer_spawn_region, evader) for _ in range(self.n_pursuers)])
        self.evader_position[w] = evader
        self.pursuer_state[w] = 0.0
        self.pursuer_state[w, :, :2] = pursuers
        self.pursuer_state[w, :, 2] = self.altitudes
        self.step_count[w] = 0
        self.last_seen[w] = evader  # the pursuers are briefed on the evader's start, as in the paper's runs
        self.last_seen_step[w] = 0
        evader = self.evader_position[w : w + 1]
        self.evader_visible[w] = self._visible(self.pursuer_state[w : w + 1], evader, self.zones.inside(evader))[0]
        mode = s.uncertainty
        if self.plant is not None:
            self.zeta[w] = 0.0
            self.plant.reset_world(w, rng)
        elif mode == "nominal":
            self.zeta[w] = 0.0
        else:
            self.zeta[w] = self.uncertainty.sample_zeta(rng, (self.n_pursuers,), vertex=(mode == "worst"))
        self.A[w], self.B[w] = self.uncertainty.matrices(self.zeta[w])
        if self.evader_policies is not None and hasattr(self.evader_policies[w], "reset"):
            self.evader_policies[w].reset(self.scenario, np.random.default_rng(rng.integers(0, 2**63)))

    def scripted_evader_actions(self) -> np.ndarray:
        """Each world's scripted evader action for the current observation, shape (W, 2) (checked)."""
        if self.evader_policies is None:
            raise RuntimeError("this simulation has no evader_policies")
        evader_obs = self.observe()[1]
        return np.stack(
            [
                check_action(EVADER, policy(evader_obs[w]), 2, source="evader_policy")
                for w, policy in enumerate(self.evader_policies)
            ]
        )

    def _draw_free(self, rng: np.random.Generator, region: tuple | None, evader: np.ndarray | None) -> np.ndarray:
        """A uniform point of ``region`` (default arena) at least ``spawn_clearance`` from every zone and every goal
        and, when ``evader`` is given, ``min_spawn_distance`` from it."""
        s = self.scenario
        lo, hi = (np.array(region[:2]), np.array(region[2:])) if region is not None else (self.arena_low, self.arena_high)
        for _ in range(_SPAWN_ROUNDS):
            candidates = rng.uniform(lo, hi, size=(_SPAWN_BATCH, 2))
            _, distance = self.zones.nearest_boundary(candidates)
            ok = distance >= s.spawn_clearance
            if self.goals.n_goals:
                ok &= self.goals.query(candidates)[1].min(axis=-1) >= s.spawn_clearance
            if evader is not None:
                ok &= np.linalg.norm(candidates - evader, axis=-1) >= s.min_spawn_distance
            if ok.any():
                return candidates[np.argmax(ok)]
        who = "pursuer" if evader is not None else "evader"
        raise ValueError(
            f"could not draw a free {who} spawn in {_SPAWN_BATCH * _SPAWN_ROUNDS} tries: the spawn region is too "
            f"crowded; lower spawn_clearance ({s.spawn_clearance}) or min_spawn_distance ({s.min_spawn_distance}), "
            "or give pursuer_spawns / evader_spawn"
        )

    # ------------------------------------------------------------------ step
    def step(self, pursuer_actions: np.ndarray, evader_actions: np.ndarray | None = None) -> StepOutcome:
        """Advance every world by one step.

        :param pursuer_actions: (W, n, 3) in [-1, 1] (clipped), scaled to ``[dU, phi, theta]`` limits.
        :param evader_actions: (W, 2); the norm is clipped to 1 and scaled to ``evader_speed``.  ``None``: the
            scripted ``evader_policies`` act.
        """
        s = self.scenario
        if evader_actions is None:
            evader_actions = self.scripted_evader_actions()
        if s.uncertainty == "time_varying":  # the linear plant only (Scenario refuses it with the nonlinear one)
            for w in range(self.n_worlds):
                self.zeta[w] = self.uncertainty.sample_zeta(self.rngs[w], (self.n_pursuers,))
            self.A, self.B = self.uncertainty.matrices(self.zeta)
        actions = np.ascontiguousarray(pursuer_actions, dtype=float)
        if actions.shape != (self.n_worlds, self.n_pursuers, 3):
            raise ValueError(f"pursuer_actions must have shape {(self.n_worlds, self.n_pursuers, 3)}, got {actions.shape}")
        if self.plant is not None:
            x_next = self.plant.step(self.pursuer_state, actions, self.input_scale, self.rngs)
        else:
            x_next = np.empty_like(self.pursuer_state)
            kernels.pursuer_dynamics(self.A, self.B, self.pursuer_state, actions, self.input_scale, x_next)
        if s.disturbance > 0:
            for w in range(self.n_worlds):
                x_next[w, :, 3:] += self.rngs[w].uniform(-s.disturbance, s.disturbance, size=(self.n_pursuers, 3))
        self.pursuer_state = x_next

        moves = np.ascontiguousarray(evader_actions, dtype=float)
        if moves.shape != (self.n_worlds, 2):
            raise ValueError(f"evader_actions must have shape {(self.n_worlds, 2)}, got {moves.shape}")
        evader = np.empty((self.n_worlds, 2))
        kernels.move_evader(self.evader_position, moves, self._evader_step, self._arena, evader)
        self.evader_position = evader
        self.step_count += 1

        inside_all = self.zones.inside(np.concatenate([x_next[..., :2], evader[:, None, :]], axis=1))
        visible = self._visible(x_next, evader, inside_all[:, -1])
        observed = evader
        if s.observation_noise > 0:
            noise = np.stack([rng.normal(0.0, s.observation_noise, size=2) for rng in self.rngs])
            observed = observed + noise
        self.evader_visible = visible
        self.last_seen = np.where(visible[:, None], observed, self.last_seen)
        self.last_seen_step = np.where(visible, self.step_count, self.last_seen_step)
        self._observation_cache = None
        self._inside = inside_all

        inside = inside_all[:, :-1]
        W = self.n_worlds
        reward, min_distance = np.empty(W), np.empty(W)
        captured, escaped, terminated, truncated = (np.empty(W, bool) for _ in range(4))
        g = self.goals
        kernels.step_outcome(
            x_next, evader, visible, inside, self.step_count, s.max_steps, s.capture_radius, s.capture_reward,
            s.distance_weight * s.dt, s.zone_penalty, s.terminate_on_violation, g.discs, g.bounds, g.edges,
            s.escape_reward, reward, captured, escaped, terminated, truncated, min_distance,
        )  # fmt: skip
        return StepOutcome(reward, captured, escaped, terminated, truncated, inside, visible, min_distance)

    def _visible(self, pursuer_state: np.ndarray, evader_position: np.ndarray, evader_inside: np.ndarray) -> np.ndarray:
        visible = ~evader_inside
        if self.scenario.visibility == "line_of_sight":
            clear = self.zones.segment_clear(pursuer_state[..., :2], evader_position[:, None, :])
            visible &= clear.any(axis=-1)
        return visible

    def step_info(self, w: int, outcome: StepOutcome | None = None) -> tuple[dict[str, Any], list[float]]:
        """World ``w``'s per-step info, shared by its agents (``captured``, ``escaped``, ``evader_visible``,
        ``violation``, ``pursuers_in_zones``), and each pursuer's ``cost`` (1.0 inside a zone, else 0.0), after
        ``outcome`` (``None``: at reset).  Every env and VecEnv builds its infos from this."""
        if outcome is None:
            inside, visible = self.zones.inside(self.pursuer_state[w, :, :2]), self.evader_visible[w]
            captured = escaped = False
        else:
            inside, visible = outcome.inside[w], outcome.evader_visible[w]
            captured, escaped = outcome.captured[w], outcome.escaped[w]
        flags = inside.tolist()
        shared = {
            "captured": bool(captured),
            "escaped": bool(escaped),
            "evader_visible": bool(visible),
            "violation": any(flags),
            "pursuers_in_zones": sum(flags),
        }
        return shared, [1.0 if flag else 0.0 for flag in flags]

    # ------------------------------------------------------------------ sensing
    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """``(pursuer_obs, evader_obs)`` as float32 arrays of shape (W, n, P) and (W, E) (layouts in
        ``observations``).  Cached until the next step or reset."""
        if self._observation_cache is not None:
            return self._observation_cache
        s, n, W = self.scenario, self.n_pursuers, self.n_worlds
        if self._inside is None:
            points = np.concatenate([self.pursuer_state[..., :2], self.evader_position[:, None, :]], axis=1)
            self._inside = self.zones.inside(points)
        pursuer_obs = np.empty((W, n, self.pursuer_layout.size), dtype=np.float32)
        evader_obs = np.empty((W, self.evader_layout.size), dtype=np.float32)
        kernels.observe(
            self.pursuer_state, self.evader_position, self.last_seen, self.evader_visible,
            (self.step_count - self.last_seen_step) * s.dt, self._inside, self.zones.edges, self._ray_inverse,
            self.ray_directions, self.zones.sensor_range, s.evader_speed, self.goals.discs, self.goals.bounds,
            self.goals.edges, self.goals.goal_range, self._source_offsets,
            self._pursuer_gather, self._evader_gather, self._bounds[0], self._bounds[1], self._bounds[2], self._bounds[3],
            pursuer_obs, evader_obs,
        )  # fmt: skip
        self._observation_cache = (pursuer_obs, evader_obs)
        return self._observation_cache

    def _observation_gathers(self) -> None:
        """The source row of ``kernels.observe`` (``_source_offsets``: where each field starts, then the row's
        size) and, per observation entry, the pair of source indices whose difference it is (``_pursuer_gather``
        (2, n, P), ``_evader_gather`` (2, E))."""
        n, k, G = self.n_pursuers, self.scenario.n_rays, self.goals.n_goals
        sizes = {
            "state": 6 * n, "evader": 2, "last_seen": 2, "visible": 1, "time_since": 1, "reach": 1, "inside": 1,
            "zero": 1, "zone_vector": 2 * (n + 1), "zone_distance": n + 1, "ranges": k * (n + 1),
            "goal_vector": 2 * G * (n + 1), "goal_distance": G * (n + 1),
        }  # fmt: skip
        first: dict[str, int] = {}  # where each field starts in the source row
        start = 0
        for name, size in sizes.items():
            first[name] = start
            start += size
        zero = first["zero"]

        def state(i: int, c: int) -> int:
            return first["state"] + 6 * i + c

        pursuers = [self._pursuer_pairs(i, first, state) for i in range(n)]
        evader = [(first["evader"] + c, zero) for c in range(2)]
        for i in range(n):
            evader += [(state(i, c), first["evader"] + c if c < 2 else zero) for c in range(6)]
        evader += [(first["inside"], zero)]
        evader += [(first["zone_vector"] + 2 * n + c, zero) for c in range(2)]
        evader += [(first["zone_distance"] + n, zero)]
        evader += [(first["ranges"] + k * n + r, zero) for r in range(k)]
        evader += self._goal_pairs(n, first)
        self._source_offsets = np.array([*first.values(), start], dtype=np.int64)  # kernels.observe
        self._pursuer_gather = np.moveaxis(np.array(pursuers, dtype=np.intp).reshape(n, -1, 2), -1, 0).copy()
        self._evader_gather = np.array(evader, dtype=np.intp).T.copy()
        if (
            self._pursuer_gather.shape[-1] != self.pursuer_layout.size
            or self._evader_gather.shape[-1] != self.evader_layout.size
        ):
            raise AssertionError("observation gathers do not match the layouts")  # pragma: no cover

    def _pursuer_pairs(self, i: int, first: dict[str, int], state: Any) -> list[tuple[int, int]]:
        """Pursuer ``i``'s observation entries as ``(source, subtracted source)`` pairs (see ``_observation_gathers``)."""
        k, zero = self.scenario.n_rays, first["zero"]
        pairs = [(state(i, c), zero) for c in range(6)]
        for j in self._others[i]:
            pairs += [(state(j, c), state(i, c) if c < 3 else zero) for c in range(6)]
        pairs += [(first["last_seen"] + c, state(i, c)) for c in range(2)]
        pairs += [(first["visible"], zero), (first["time_since"], zero), (first["reach"], zero)]
        pairs += [(first["zone_vector"] + 2 * i + c, zero) for c in range(2)]
        pairs += [(first["zone_distance"] + i, zero)]
        pairs += [(first["ranges"] + k * i + r, zero) for r in range(k)]
        return pairs + self._goal_pairs(i, first)

    def _goal_pairs(self, body: int, first: dict[str, int]) -> list[tuple[int, int]]:
        """Body ``body``'s goal entries (pursuer ``i``, or ``n`` for the evader): every goal's vector, then every
        goal's distance."""
        G, zero = self.goals.n_goals, first["zero"]
        pairs = [(first["goal_vector"] + 2 * (G * body + g) + c, zero) for g in range(G) for c in range(2)]
        return pairs + [(first["goal_distance"] + G * body + g, zero) for g in range(G)]

    def state(self) -> np.ndarray:
        """Global state (W, S) for centralized critics (layout ``observations.state_layout``, clipped to its bounds)."""
        s, W = self.scenario, self.n_worlds
        time_since = (self.step_count - self.last_seen_step) * s.dt
        state = np.concatenate(
            [
                self.pursuer_state.reshape(W, -1),
                self.evader_position,
                self.evader_visible[:, None],
                self.last_seen,
                time_since[:, None],
                (self.step_count * s.dt)[:, None],
            ],
            axis=-1,
        )
        return self.state_layout.clip(state)

    def ground_truth(self, w: int = 0) -> dict:
        """World ``w``'s true state, for plots and metrics (never for pursuer policies).  ``pursuer_models`` are the
        linear plant's true ``(A, B)`` (None on the nonlinear plant, whose ``attitudes`` (n, 2) and ``wind`` (n, 3)
        are given instead)."""
        s = self.scenario
        hidden = bool(self.zones.inside(self.evader_position[w]))
        plant = {}
        if self.plant is not None:
            plant = {"attitudes": self.plant.attitude[w].copy(), "wind": self.plant.wind(w)}
        return {
            "pursuer_states": self.pursuer_state[w].copy(),
            "evader_position": self.evader_position[w].copy(),
            "evader_hidden": hidden,
            "evader_visible": bool(self.evader_visible[w]),
            "time": float(self.step_count[w] * s.dt),
            "step": int(self.step_count[w]),
            "entry_point": self.last_seen[w].copy() if not self.evader_visible[w] else None,
            "time_since_seen": float((self.step_count[w] - self.last_seen_step[w]) * s.dt),
            "zone_index": int(self.zones.zone_index(self.evader_position[w])),
            "pursuer_models": self.uncertainty.matrices(self.zeta[w]) if self.plant is None else None,
            **plant,
        }
