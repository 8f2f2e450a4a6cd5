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
    ("open", "hide"): "59aab69756e7b1c6efa4818becfc507148a2cd08c8c30b945adc812a7df94e30",
    ("open", "waypoints"): "5848f8e0fd4a11eb26460404174fdfd6f4c7ca91d5396bc787c01265e31f1233",
    ("paper", "hide"): "97ecf85fe585c84496b5d899a6e62e7008adbb1e59c143363ca6d6bb9936654f",
    ("paper", "waypoints"): "c5ba27ef3eca1efc00f379fecc1504893c8b3b75140375b75da32735ff69d082",
    ("two_zones", "hide"): "bd004c62b368526c65e15b73656d32058f30cbc4b1355c567d1af64c1343ef76",
    ("two_zones", "waypoints"): "a3d6cc4550e86772a3ef9201a429d55de55f08a441d41d3e0b8e2b190a0d78c9",
    ("urban", "hide"): "2804846fe4f9f79c595baf8f628b68af71631d15a65a3a2450d13d4e04d31475",
    ("urban", "waypoints"): "adb4855f85f4e9939e415eb78fd12cbd2b3e833e39ba1970688fd4de435e756b",
    ("paper_escape", "dash"): "c20b4dd7dffe66a39f3d0e3fdf1c0f2ae6aaf87c30127ea20d293e312e51d401",
    ("urban_escape", "hide_dash"): "83d47995a823e0f2a766d2a2a42dd7eb3862bc110ac484a39601fec2508cec62",
}


VARIANTS = {
    ("reference_minimax", "paper"): "cb344e07b9f5126c68177c78dabb48604d7070a13c131ec1172e3a6815656bc0",
    ("reference_minimax", "two_zones"): "4f1d3c05c576924dd730c5846779d5372f9cd801b31ec56639c1ed6c89c73c19",
    ("reference_lloyd", "paper"): "24bde32c89078231398e8b52b558b6cc6b0a5f2e6e70dab207f108e67e99d670",
    ("reference_lloyd", "two_zones"): "f4ad8751c8ddab55bc605146cb65c99f7bc58a7e73cebef1ce711600cd0be4dd",
    ("reference_goal", "paper_escape"): "f3bf40b98f1d4edcedd42caab5fe22cd3a5d3c535e13b061f6291db3806df8cf",
    ("entry_hover", "paper"): "5aca8992257683a671c75d76260fef18d442149ab6ec4a8fe0ba30a8944c6606",
    ("entry_hover", "two_zones"): "eab7e31e53a4aa7f4a5a61f28a132920af747bec5e52a75e5aef9f9428673fd9",
    ("uniform_perimeter", "paper"): "a4b1dd13a002ca9f6dfec0a8d73b2e3060026378b36a800853ca793bb8f9908d",
    ("uniform_perimeter", "two_zones"): "ff382b081e976457aeebe29ffd7ff51584c30d8ff7a0cc99719ca4c2b66f3832",
    ("reference_literal", "paper"): "fef40934a6f94d25590fb1598a7e31788245dbd4f7ccc7136bbf3423884e2e7e",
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
