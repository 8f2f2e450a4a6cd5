"""One observation and one action space for every agent: the form that libraries assuming homogeneous agents need.

The pursuers and the evader differ by nature (a quadrotor's 34 observations and 3 commands on ``paper``, a ground
robot's 32 and 2), and the plain env keeps them apart, as PettingZoo's own heterogeneous envs do (MPE's
``simple_tag``).  ``UniformSpaces`` (``parallel_env(..., uniform_spaces=True)``) gives every agent

- the observation ``[is_evader, pursuer block, evader block]``: ``is_evader`` is 1 for the evader, 0 for a pursuer;
  the agent's own observation fills its block and the other block is 0 (each block's bounds are its layout's,
  widened to include 0);
- the action ``Box(-1, 1, (3,))``: a pursuer's ``[dU, roll, pitch]``; the evader uses the first two entries as its
  velocity and ignores the third.

So one network can play either side (the role flag tells it which), SuperSuit-style padding is not needed, and
PettingZoo's ``api_test`` passes with warnings as errors.  Nothing else changes: rewards, infos, episodes and
``state()`` are the wrapped env's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils import BaseParallelWrapper

from .team import EVADER


class UniformSpaces(BaseParallelWrapper):
    """``PursuitEvasionEnv`` with one observation space and one action space for all agents (module docstring)."""

    def __init__(self, env: Any) -> None:
        super().__init__(env)
        self.metadata, self.render_mode = env.metadata, env.render_mode
        base = env.unwrapped
        self._pursuer_size = base.sim.pursuer_layout.size
        self._evader_size = base.sim.evader_layout.size
        blocks = (base.sim.pursuer_layout, base.sim.evader_layout)
        low = np.concatenate([[0.0], *(np.minimum(b.low, 0.0) for b in blocks)]).astype(np.float32)
        high = np.concatenate([[1.0], *(np.maximum(b.high, 0.0) for b in blocks)]).astype(np.float32)
        self._observation_space = spaces.Box(low, high, dtype=np.float32)
        self._action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)

    def observation_space(self, agent: str) -> spaces.Box:
        self.env.unwrapped._check_known(agent)
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Box:
        self.env.unwrapped._check_known(agent)
        return self._action_space

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        observations, infos = self.env.reset(seed=seed, options=options)
        return self._uniform(observations), infos

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if EVADER in actions:
            evader = np.asarray(actions[EVADER])
            if evader.shape != (3,):
                raise ValueError(f"action for agent {EVADER!r} must have shape (3,) with uniform_spaces, got {evader.shape}")
            actions = {**actions, EVADER: evader[:2]}
        observations, rewards, terminations, truncations, infos = self.env.step(actions)
        return self._uniform(observations), rewards, terminations, truncations, infos

    def _uniform(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        P = self._pursuer_size
        uniform = {}
        for agent, obs in observations.items():
            row = np.zeros(self._observation_space.shape, np.float32)
            if agent == EVADER:
                row[0] = 1.0
                row[1 + P :] = obs
            else:
                row[1 : 1 + P] = obs
            uniform[agent] = row
        return uniform

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return self.env.render(mode)
