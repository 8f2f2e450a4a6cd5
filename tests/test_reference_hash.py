"""The reference's actions, hashed over fixed episodes: a refactoring that changes one bit of them fails here.

The reference on every built-in scenario, against the scripted ``hide`` and ``waypoints`` evaders (on the scenarios with
goals, against the goal-seeking ``dash`` or ``hide_dash``), and its variants
(``reference_literal`` on ``paper`` only, 100 steps: it solves at every step; ``reference_goal`` on ``paper_escape``,
where its rule has goals to weight by) against ``hide``; 200 steps each from seed 11
(an episode that ends sooner is followed by the next seed's), with worst-case models.  The hash covers the exact
bytes of every action returned.  When a change is *meant* to change the behaviour, the new hash is written here in
that change's commit, with the reason in its message.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

import baselines
import pursuit_env

SCENARIOS = ("paper", "open", "two_zones", "urban", "paper_escape", "urban_escape")
STEPS = 200
SEED = 11

EXPECTED = {
    ("open", "hide"): "88bb2d34a312848cb47edc90e66a21361e3f9fe1108e23beb50df1b5ca610cf8",
    ("open", "waypoints"): "0ea11fa00383c8f73b25930454c6f85d026f88fd2d9b88224a94665bd67f2ff4",
    ("paper", "hide"): "15e3c344769e04a23fbaa2d8fbdcb1d1210e564ad6a3c5561912c7f33750a520",
    ("paper", "waypoints"): "8271b0a6eedeeb86f9caaa84c7d8f1e05d65e3118e754837697d66cbe31fcde6",
    ("two_zones", "hide"): "5196a0733775df915eb558aa3fc40df9172498e7f91bf31bea5a2746280add1a",
    ("two_zones", "waypoints"): "8e1cf9159270592f1592ecb2768ad0bef00cfbc57bce24de4d239e49a8e89a24",
    ("urban", "hide"): "51730b94ab7b58998083404efe4e2e192b41b65fe5f6d614c625dcecfa737c26",
    ("urban", "waypoints"): "9f8f26d767c0bda09d999a558bfe1f2da467ee54a8353aea72794ed948a5c859",
    ("paper_escape", "dash"): "42ab1ded9da20aa685e27edb639434036531271a174ee356758cea049a633aef",
    ("urban_escape", "hide_dash"): "969c1c8e27626f8b1ca7545df4fe96ad8cef0acf923f766a426884cd10b83f8b",
}


VARIANTS = {
    ("reference_minimax", "paper"): "2440160972d82d54fcc6cb7c7c69d20db3ffb8ca436af4f8109e0709a770faaa",
    ("reference_minimax", "two_zones"): "8181aefe5b49986ad491371f14789db186fc33b2284fc6007c9ebc4aedb674e9",
    ("reference_lloyd", "paper"): "a7c44fdf4a9b26a62dfa178802b3223b3384e3559e8e748a0a3b9c747ae93663",
    ("reference_lloyd", "two_zones"): "f663cc04c68cdb0470abb59bc40ef74502f822679662430eaadf4b142543533a",
    ("reference_goal", "paper_escape"): "121d2b465f467307ea6bdb02679232b9950dd2fae7ed724648d7ac182d6ba43b",
    ("entry_hover", "paper"): "881812fa99d681c4078f5fafd471d4125bf06cfa237098ef72ebeb3a74ba2c28",
    ("entry_hover", "two_zones"): "503fa6ef4c2449e0fc2336dabd96e1541bbac6385cd5c5b0b25cc8acdff29610",
    ("uniform_perimeter", "paper"): "1a961a0e6e8783c2f457452d4686ffd22714543cca332167206d9cbd8c916697",
    ("uniform_perimeter", "two_zones"): "ba9cce70e91d4635723fecd7a576519be2bdd582d50a5f68c17692df44fc79dc",
    ("reference_literal", "paper"): "c94bdb8b81b4132e0829a30d1cf0a98ef9861aeb90868669a7e3b893b081a436",
}


def action_hash(policy: str, scenario: str, evader: str, steps: int = STEPS, seed: int = SEED) -> str:
    env = pursuit_env.parallel_env(scenario, evader_policy=evader, uncertainty="worst")
    controller = baselines.make_pursuer_policy(policy, env)
    digest = hashlib.sha256()
    episode = 0
    observations, _ = env.reset(seed=seed)
    controller.reset()
    for _ in range(steps):
        if not env.agents:  # an episode ended early: the next seed, so every case hashes `steps` steps
            episode += 1
            observations, _ = env.reset(seed=seed + episode)
            controller.reset()
        actions = controller(observations)
        for agent in env.unwrapped.pursuers:
            digest.update(np.ascontiguousarray(actions[agent], dtype=np.float32).tobytes())
        observations, *_ = env.step(actions)
    return digest.hexdigest()


def test_scenarios_are_every_builtin():
    assert set(SCENARIOS) == {scenario for scenario, _ in EXPECTED} == set(pursuit_env.scenario_names())


@pytest.mark.parametrize(("scenario", "evader"), sorted(EXPECTED))
def test_reference_actions_unchanged(scenario, evader):
    assert action_hash("reference", scenario, evader) == EXPECTED[(scenario, evader)]


@pytest.mark.parametrize(("policy", "scenario"), sorted(VARIANTS))
def test_variant_actions_unchanged(policy, scenario):
    """The variants that change the coverage stage, while the evader hides."""
    steps = 100 if policy == "reference_literal" else STEPS
    assert action_hash(policy, scenario, "hide", steps=steps) == VARIANTS[(policy, scenario)]
