"""Waypoint actions: a learned high level picks a target point per pursuer; the reference's safe inner loop flies it.

The action ``a`` in [-1, 1]^2 picks the point ``arena_low + (a + 1) / 2 * arena_size``; Algorithm 1 and the robust
MPC (``baselines.tracking.SafeTracker``) turn it into ``[dU, roll, pitch]``, so a learned pursuer inherits the
reference's safety.  The tracker reads the pursuers' own states from their observations, the same float32
observations in training (the VecEnvs, ``PursuersEnv``) and in evaluation (``ModelPursuers``).  With ``n_worlds``
the teams of many worlds are flown by one batched tracker (``SafeTracker(n_worlds=...)``), whose world ``w`` gets
the inputs a one-world tracker computes for it; that is what makes waypoint-mode training over many worlds fast.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.common import inputs_to_action
from baselines.tracking import SafeTracker
from pursuit_env.actions import check_batch
from pursuit_env.checks import integer
from pursuit_env.team import TeamSpec

ACTION_MODES = ("direct", "waypoint")
"""``direct``: the env's ``[dU, roll, pitch]`` actions; ``waypoint``: target points flown by ``WaypointActions``."""


class WaypointActions:
    """Turns waypoint actions (n, 2) into env actions (n, 3) through Algorithm 1 + RMPC, for one world's team, or
    with ``n_worlds`` for the teams of that many worlds at once (:meth:`worlds`).

    :param spec: the team's ``TeamSpec`` (or what ``TeamSpec.of`` takes).
    :param n_worlds: number of worlds flown by :meth:`worlds` (>= 1); ``__call__`` is the one-world interface.
    """

    def __init__(self, spec: Any, n_worlds: int = 1) -> None:
        self.spec = TeamSpec.of(spec)
        self.n_worlds = integer("n_worlds", n_worlds, low=1)
        self.tracker = SafeTracker(self.spec.scenario, self.spec.uncertainty, n_worlds=self.n_worlds)
        arena = np.array(self.spec.scenario.arena, dtype=float)
        self.low, self.size = arena[:2], arena[2:] - arena[:2]

    @property
    def fallback_count(self) -> int:
        """World 0's solver fallbacks of this episode."""
        return self.tracker.fallback_count

    def reset(self, worlds: Any = None) -> None:
        """Start a new episode in ``worlds`` (every world by default)."""
        self.tracker.reset(worlds)

    def targets(self, actions: np.ndarray) -> np.ndarray:
        """The target points (n, 2) that waypoint actions (n, 2) pick (clipped to the arena)."""
        return self.low + (np.clip(actions, -1.0, 1.0) + 1.0) / 2.0 * self.size

    def __call__(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Env actions (n, 3), float32, from the pursuers' ``observations`` (n, P) and waypoint ``actions`` (n, 2)."""
        if self.n_worlds != 1:
            raise ValueError(f"these waypoint actions fly {self.n_worlds} worlds: call worlds(observations, actions)")
        n = self.spec.n_pursuers
        waypoints = check_batch("actions", actions, (n, 2))
        states = self.spec.layout.split(np.asarray(observations, dtype=float))["own_state"]
        return inputs_to_action(self.tracker.track(states, self.targets(waypoints)), self.spec.scenario)

    def worlds(self, observations: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Env actions (W, n, 3), float32, from every world's pursuer ``observations`` (W, n, P) and waypoint
        ``actions`` (W, n, 2)."""
        W, n = self.n_worlds, self.spec.n_pursuers
        waypoints = check_batch("actions", actions, (W, n, 2))
        observations = np.asarray(observations, dtype=float)
        if observations.shape != (W, n, self.spec.layout.size):
            raise ValueError(f"observations must have shape {(W, n, self.spec.layout.size)}, got {observations.shape}")
        states = self.spec.layout.split(observations)["own_state"]
        return inputs_to_action(self.tracker.track_worlds(states, self.targets(waypoints)), self.spec.scenario)


def waypoint_actions(targets: np.ndarray, arena: Any) -> np.ndarray:
    """The waypoint actions (n, 2) that pick the points ``targets`` (n, 2) of ``arena`` (``[xmin, ymin, xmax, ymax]``):
    the inverse of ``WaypointActions.targets``, clipped to [-1, 1] (a point outside the arena: its nearest one)."""
    arena = np.asarray(arena, dtype=float)
    low, size = arena[:2], arena[2:] - arena[:2]
    return np.clip((np.asarray(targets, dtype=float) - low) / size * 2.0 - 1.0, -1.0, 1.0)


def pursuer_action_size(action_mode: str) -> int:
    """Entries per pursuer of an action in ``action_mode``."""
    if action_mode not in ACTION_MODES:
        raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {action_mode!r}")
    return 3 if action_mode == "direct" else 2


class LearnedPursuers:
    """What the learned pursuer policies share (SB3 models, RLlib checkpoints): the team's names, the waypoint
    inner loop of a ``"waypoint"`` policy (its fallbacks counted), and the step ``obs -> actions``; a subclass gives
    ``_act(batch)``, the network's actions for the (n, P) observations of the pursuers in agent order."""

    def __init__(self, spec: Any, action_mode: str) -> None:
        self.spec = TeamSpec.of(spec)
        self.names = list(self.spec.names)
        self.waypoints = WaypointActions(self.spec) if action_mode == "waypoint" else None
        self.diagnostics: dict[str, Any] = {}

    def _act(self, batch: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    @property
    def fallback_count(self) -> int:
        return self.waypoints.fallback_count if self.waypoints is not None else 0

    def reset(self) -> None:
        if self.waypoints is not None:
            self.waypoints.reset()

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        batch = np.stack([observations[a] for a in self.names]).astype(np.float32)
        actions = self._act(batch)
        if self.waypoints is not None:
            actions = self.waypoints(batch, actions)
        return {a: np.asarray(actions[i], dtype=np.float32) for i, a in enumerate(self.names)}
