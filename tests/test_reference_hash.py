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
    ("open", "hide"): "bde0921dfd2d170dee0ffb42f38c637e9d1aa53bf89db9bfe30214dc849392cb",
    ("open", "waypoints"): "241ddc6a44fc2cb6c3315575b74aa54b445f0e46808d1393c220c3429aeb9594",
    ("paper", "hide"): "9b53e0b629f3ee8d9a7924e71efa6626bc30b35d0888c0e522b417803099b5e7",
    ("paper", "waypoints"): "e67282633d0476f34f3daae14e47cb52288332e1d460df18fe68bcaf31306871",
    ("two_zones", "hide"): "fbeaa8b0ca233a7007b6702548887c23e3827972e117b67c9176b19be69500e0",
    ("two_zones", "waypoints"): "e3c57951506c8bb7daff44ebc390819a487b77286da2e9f977435ba756458e76",
    ("urban", "hide"): "5d464951bfa9c7c20dd13dd5778dabc1ef98d555e99373199e2d2265c0313f42",
    ("urban", "waypoints"): "b2ac60f44137108cb2de2c5235d8f31f610f904a7a056f9931c9369beb07eee2",
    ("paper_escape", "dash"): "57e95d7add3ab4aaf26ac76b943d5f13b2b75d2ba55bc6fafb2b923906c232b6",
    ("urban_escape", "hide_dash"): "ae2e7e19da67ec8553d8fbfa2d7f35826accdc47b47481abf7ee100d962d1353",
}


VARIANTS = {
    ("reference_minimax", "paper"): "720e3804fccc7ae542e6e9077e485bfccb6c5893237832fad4f00334b68f7b66",
    ("reference_minimax", "two_zones"): "ce95fd238befccb21664b4ffb5ba130adcf21d641f3809d29872d4219e565645",
    ("reference_lloyd", "paper"): "3c9614bd8afdfb0e89937b948d87a0a57d2355d4a5ef51d7d835983b3022b94d",
    ("reference_lloyd", "two_zones"): "dc227c3306d1d95221796f6874c91a653aaa66ef9a3316cf5e2bdaf6dc22790f",
    ("reference_goal", "paper_escape"): "beee3e4ff04f990ae7daa91653abe659bed0e6f33dbb8b67d2cb172e37b3805d",
    ("entry_hover", "paper"): "ba32e0c731296c5f99f7f9ff63613de6587bb3ff0a38fbab253601ebf722b8db",
    ("entry_hover", "two_zones"): "be2e26154da50a461dd6267d942f080ace00ca52c13c18aec95e5e4e4a9a090b",
    ("uniform_perimeter", "paper"): "ed141100a4a7d3eb16f4f7564184d62f66aabdbb83b68dbae57fe1d4cad51e92",
    ("uniform_perimeter", "two_zones"): "084d35450911b3d6ed644316bfe2483409d85b79dfc4ffc8566185889336422a",
    ("reference_literal", "paper"): "79ead2886c8efd5ba980e3ebd8b74cbdb4a816706dadc70dcaa06b9a13834768",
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
