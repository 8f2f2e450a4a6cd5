"""SuperSuit's vectorisation of the ParallelEnv for Stable-Baselines3, with a distinct world per copy.

SuperSuit turns a ParallelEnv into a vector env with one slot per agent (``pettingzoo_env_to_vec_env_v1``, parameter
sharing) and concatenates copies (``concat_vec_envs_v1``).  Two things go wrong with it as it is:

- ``concat_vec_envs_v1`` copies one env by pickling, random state included, so every copy that is reset without a
  seed draws the same world;
- SB3 seeds its env with ``env.seed(seed)``, which SuperSuit's ``ConcatVecEnv`` does not have
  (``AttributeError``), so ``PPO(..., seed=0)`` fails.

``sb3_vec_env`` builds the same SuperSuit stack and wraps it in ``SeededVecEnv``: ``seed(s)`` (SB3's call) is kept
and the next ``reset()`` resets copy ``k`` with seed ``s + k`` (SuperSuit's own convention for a seeded reset), so the
copies play different worlds and a seed fixes them all; after that each copy goes on with its own stream.  Unseeded,
the first reset draws one seed from the OS for the copies.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from pursuit_env.checks import integer


class SeededVecEnv(VecEnvWrapper):
    """SuperSuit's SB3 vector env with SB3's ``seed`` and a distinct seed per copy at the next reset."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self._seed: int | None = None
        self._started = False

    def seed(self, seed: int | None = None) -> list[int | None]:
        if seed is not None:
            seed = integer("seed", seed, low=0)
        self._seed = seed
        self._started = False
        return [seed] * self.num_envs

    def reset(self) -> np.ndarray:
        if not self._started and self._seed is None:
            self._seed = int(np.random.SeedSequence().generate_state(1)[0] >> 1)
        seed, self._started = (None if self._started else self._seed), True
        # past SuperSuit's SB3 wrapper, whose reset(seed) calls the seed() that ConcatVecEnv lacks
        observations, self.venv.reset_infos = self.venv.venv.reset(seed=seed)
        return observations

    def step_wait(self):
        return self.venv.step_wait()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name == "render_mode":  # SuperSuit's concatenation answers it once, SB3 asks per copy
            return [self.venv.render_mode] * self.num_envs
        return self.venv.get_attr(attr_name, indices)


def sb3_vec_env(parallel_env: Any, copies: int, num_cpus: int = 0) -> SeededVecEnv:
    """``copies`` copies of ``parallel_env`` as one SB3 VecEnv (``copies x agents`` slots, agents in each copy's
    order), through SuperSuit, each copy its own world (module docstring).  Needs the ``marl`` extra (SuperSuit)."""
    try:
        import supersuit as ss
    except ImportError as error:  # pragma: no cover - depends on the install
        raise ImportError('sb3_vec_env needs SuperSuit: pip install "pursuit-env[marl]" -c constraints.txt') from error
    copies = integer("copies", copies, low=1)
    num_cpus = integer("num_cpus", num_cpus, low=0)
    markov = ss.pettingzoo_env_to_vec_env_v1(parallel_env)
    return SeededVecEnv(ss.concat_vec_envs_v1(markov, copies, num_cpus=num_cpus, base_class="stable_baselines3"))
