"""The reference over many worlds at once: each world's actions are those of a one-world controller, to the bit.

``ReferencePursuers(n_worlds=W).act_worlds`` steps W teams through one compiled tracker (``SafeTracker(n_worlds=W)``)
with a coverage rule per world; ``EvaderVecEnv`` uses it for the reference and its variants.  Worlds share nothing
but the library, so world ``w`` must act exactly as a controller that only ever saw world ``w``.
"""

from __future__ import annotations

import numpy as np
import pytest

import baselines
import pursuit_env
from pursuit_env.team import TeamSpec
from train.views import EvaderVecEnv

STEPS = 60


def _observation_array(observations: dict, names: list[str]) -> np.ndarray:
    return np.stack([observations[a] for a in names])


def _run_side_by_side(policy: str, scenario: str, evader: str, worlds: int, steps: int) -> int:
    """Step ``worlds`` envs with one batched controller and one controller per world; assert equal actions at every
    step; returns how many steps some world spent with the evader hidden."""
    envs = [pursuit_env.parallel_env(scenario, evader_policy=evader, uncertainty="worst") for _ in range(worlds)]
    spec = TeamSpec.of(envs[0])
    names = list(spec.names)
    batch = baselines.make_pursuer_policy(policy, spec, n_worlds=worlds)
    alone = [baselines.make_pursuer_policy(policy, spec) for _ in range(worlds)]
    seeds = [100 * w for w in range(worlds)]
    observations = [env.reset(seed=seed)[0] for env, seed in zip(envs, seeds, strict=True)]
    hidden = 0
    for _ in range(steps):
        together = batch.act_worlds(np.stack([_observation_array(o, names) for o in observations]))
        for w, env in enumerate(envs):
            single = alone[w](observations[w])
            np.testing.assert_array_equal(together[w], _observation_array(single, names))
            observations[w], *_ = env.step(single)
            hidden += not env.unwrapped.sim.evader_visible[0]
            tracker, single_tracker = batch.tracker, alone[w].tracker
            assert tracker.fallback_counts(w) == single_tracker.fallbacks
            assert tracker.world_solves[w] == single_tracker.solves
            assert tracker.world_library_hits[w] == single_tracker.library_hits
            assert tracker.world_reused[w] == single_tracker.reused
            if not env.agents:  # the episode ended: the next seed, in both controllers
                seeds[w] += 1
                observations[w] = env.reset(seed=seeds[w])[0]
                batch.reset([w])
                alone[w].reset()
    return hidden


@pytest.mark.parametrize("scenario", pursuit_env.scenario_names())
def test_batched_reference_acts_as_each_world_alone(scenario):
    hidden = _run_side_by_side("reference", scenario, "hide", worlds=3, steps=STEPS)
    if scenario != "open":
        assert hidden > 0  # the coverage stage ran too


@pytest.mark.parametrize(
    ("policy", "scenario", "evader"),
    [
        ("reference_minimax", "paper", "hide"),
        ("uniform_perimeter", "paper", "hide"),
        ("reference_literal", "paper", "hide"),
        ("reference_goal", "paper_escape", "hide_dash"),
    ],
)
def test_batched_variants_act_as_each_world_alone(policy, scenario, evader):
    _run_side_by_side(policy, scenario, evader, worlds=2, steps=25 if policy == "reference_literal" else STEPS)


def test_evader_vec_env_steps_the_reference_batched():
    venv = EvaderVecEnv("paper", n_envs=3, opponent="reference")
    assert venv.batched and venv.opponent.n_worlds == 3
    other = EvaderVecEnv("paper", n_envs=3, opponent="greedy")
    assert not other.batched and len(other.opponents) == 3
    venv.seed(0)
    venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(10):
        venv.step(rng.uniform(-1, 1, (3, 2)).astype(np.float32))
    assert venv.opponent.tracker.world_solves.shape == (3,)


def test_a_batched_controller_refuses_the_one_world_interface_and_wrong_shapes():
    spec = TeamSpec.of("paper")
    batch = baselines.ReferencePursuers(spec, n_worlds=2)
    env = pursuit_env.parallel_env("paper")
    observations, _ = env.reset(seed=0)
    with pytest.raises(ValueError, match="act_worlds"):
        batch(observations)
    with pytest.raises(ValueError, match="observations must have shape"):
        batch.act_worlds(np.zeros((3, 3, spec.layout.size)))
    with pytest.raises(ValueError, match="n_worlds"):
        baselines.ReferencePursuers(spec, n_worlds=0)
    for bad in ([2], [-1], [0.5]):
        with pytest.raises(ValueError, match=r"worlds must be indices in \[0, 2\)"):
            batch.reset(bad)
