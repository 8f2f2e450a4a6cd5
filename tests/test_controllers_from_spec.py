"""Pursuer controllers are built from a TeamSpec alone and act on observations only.

Each registered controller (on ``paper``, and ``reference_goal`` also on ``paper_escape``, whose goals its rule
reads) is built from ``TeamSpec.from_scenario`` with no env in existence, then flown in an env it has never seen;
nothing it holds can reach a simulator or an env (checked on its whole object graph), and its actions are
bit-identical to those of the same controller built from the env.
"""

from __future__ import annotations

import gc
import weakref

import numpy as np
import pytest

import baselines
import pursuit_env
from pursuit_env.environment import PursuitEvasionEnv
from pursuit_env.simulator import Simulation
from pursuit_env.team import TeamSpec

NAMES = sorted(baselines.PURSUER_POLICIES)
PROXIES = (weakref.ProxyType, weakref.CallableProxyType)
CASES = [(name, "paper") for name in NAMES] + [("reference_goal", "paper_escape")]  # the goal rule with goals


def _reachable(root: object, kinds: tuple[type, ...]) -> list[str]:
    """Type names of the ``kinds`` instances reachable from ``root`` through references."""
    seen, stack, found = set(), [root], []
    while stack:
        obj = stack.pop()
        if type(obj) in PROXIES:  # a weak proxy holds nothing; a dead one raises on isinstance
            continue
        if id(obj) in seen or isinstance(obj, (type, type(gc))):
            continue
        seen.add(id(obj))
        if isinstance(obj, kinds):
            found.append(type(obj).__name__)
        stack.extend(gc.get_referents(obj))
    return found


def test_reachability_check_finds_an_env():
    env = pursuit_env.parallel_env("paper")
    holder = {"nested": [env]}
    assert _reachable(holder, (PursuitEvasionEnv, Simulation)) == ["PursuitEvasionEnv", "Simulation"]


@pytest.mark.parametrize(("name", "scenario"), CASES)
def test_controller_from_a_spec_flies_like_one_from_the_env(name, scenario):
    spec = TeamSpec.from_scenario(pursuit_env.load_scenario(scenario, uncertainty="worst"))
    controller = baselines.make_pursuer_policy(name, spec)
    assert _reachable(controller, (PursuitEvasionEnv, Simulation)) == []

    env = pursuit_env.parallel_env(scenario, evader_policy="hide", uncertainty="worst")
    twin = baselines.make_pursuer_policy(name, env)
    steps = 0
    for c in (controller, twin):
        obs, _ = env.reset(seed=4)
        c.reset()
        actions_seen = []
        while env.agents and len(actions_seen) < 60:
            actions = c(obs)
            actions_seen.append(np.stack([actions[a] for a in spec.names]))
            obs, *_ = env.step(actions)
        steps = len(actions_seen)
        if c is controller:
            first = np.array(actions_seen)
    assert steps > 10
    np.testing.assert_array_equal(first, np.array(actions_seen))
    assert _reachable(controller, (PursuitEvasionEnv, Simulation)) == []


def test_spec_of_accepts_specs_scenarios_names_and_envs():
    spec = TeamSpec.from_scenario("urban")
    assert TeamSpec.of(spec) is spec
    assert TeamSpec.of("urban").names == spec.names == tuple(f"pursuer_{i}" for i in range(4))
    env = pursuit_env.parallel_env("urban")
    assert TeamSpec.of(env) is env.unwrapped.team_spec
    assert TeamSpec.of(pursuit_env.env("urban")).names == spec.names  # the AEC wrapper's unwrapped env
    np.testing.assert_array_equal(env.unwrapped.team_spec.uncertainty.nominal, env.unwrapped.sim.uncertainty.nominal)
    with pytest.raises(ValueError, match="built from a TeamSpec, a Scenario, a scenario name or an env, got int"):
        TeamSpec.of(3)
