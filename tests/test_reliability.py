"""Solver faults injected into the ellipse SDP and the RMPC, and reproducibility across processes."""

import hashlib
import subprocess
import sys

import numpy as np
import pytest

import pursuit_env
from baselines import ReferencePursuers
from baselines.ellipsoid_sdp import SafetyEllipsoidSDP
from train.evaluate import evaluate


class FlakySolver:
    """A test double of a solver call: fails in the given ways on a fixed schedule, else calls the real one."""

    def __init__(self, real, every, failure):
        self.real, self.every, self.failure, self.calls = real, every, failure, 0

    def __call__(self, *args):
        self.calls += 1
        if self.calls % self.every:
            return self.real(*args)
        if self.failure == "raise":
            raise RuntimeError("injected solver crash")
        return self.failure(*args)


SDP_FAILURES = {
    "raise": "raise",
    "infeasible": lambda self, solver: ("infeasible", None),
    "garbage": lambda self, solver: ("optimal", np.array([np.nan, 1.0, -5.0])),
}
RMPC_FAILURES = {
    "raise": "raise",
    "infeasible": lambda self, problem: "infeasible",
    "inaccurate": lambda self, problem: "optimal_inaccurate",
}


def _run(env, controller, seed, steps):
    obs, _ = env.reset(seed=seed)
    controller.reset()
    inside = 0
    for _ in range(steps):
        actions = controller(obs)
        for a in actions.values():
            assert np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
        obs, _, _, _, info = env.step(actions)
        inside += info["pursuer_0"]["pursuers_in_zones"]
        if not env.agents:
            break
    return inside


@pytest.mark.parametrize(("sdp", "rmpc"), [("raise", "infeasible"), ("infeasible", "raise"), ("garbage", "inaccurate")])
def test_reference_stays_safe_when_both_solvers_fail(monkeypatch, sdp, rmpc):
    env = pursuit_env.parallel_env("paper", evader_policy="hide", uncertainty="worst")
    controller = ReferencePursuers(env, resolve="every_step")
    real_sdp = SafetyEllipsoidSDP._solve_problem
    sdp_double = FlakySolver(lambda *a: real_sdp(*a), 3, SDP_FAILURES[sdp])
    monkeypatch.setattr(SafetyEllipsoidSDP, "_solve_problem", lambda self, solver: sdp_double(self, solver))
    real_rmpc = controller.rmpc._solve_problem
    rmpc_double = FlakySolver(lambda self, problem: real_rmpc(problem), 2, RMPC_FAILURES[rmpc])
    monkeypatch.setattr(controller.rmpc, "_solve_problem", lambda problem: rmpc_double(controller.rmpc, problem))
    assert _run(env, controller, seed=4, steps=70) == 0
    assert sdp_double.calls > 0 and rmpc_double.calls > 0
    assert controller.fallback_count > 0


def test_fallbacks_reach_pursuit_eval_output(monkeypatch):
    monkeypatch.setattr(SafetyEllipsoidSDP, "_solve_problem", lambda self, solver: ("infeasible", None))
    report, _ = evaluate("reference", "waypoints", "paper", uncertainty="time_varying", episodes=1, max_steps=30)
    assert report["aggregate"]["fallbacks"] > 0 and report["episodes"][0]["fallbacks"] > 0
    assert report["aggregate"]["zone_violations"] == 0


_EPISODE = """
import hashlib, numpy as np, pursuit_env
env = pursuit_env.parallel_env("two_zones", evader_policy="hide", uncertainty="time_varying", observation_noise=0.05,
                               disturbance=0.01)
obs, _ = env.reset(seed=2024)
digest = hashlib.sha256()
rng = np.random.default_rng(1)
while env.agents:
    obs, rew, *_ = env.step({a: rng.uniform(-1, 1, 3) for a in env.agents})
    for a in sorted(obs):
        digest.update(obs[a].tobytes())
    digest.update(np.float64(rew["pursuer_0"]).tobytes())
print(digest.hexdigest())
"""


def test_same_seed_same_episode_in_two_processes():
    runs = [
        subprocess.run([sys.executable, "-c", _EPISODE], capture_output=True, text=True, check=True).stdout.strip()
        for _ in range(2)
    ]
    assert runs[0] == runs[1] and len(runs[0]) == 64
    assert hashlib.sha256(b"").hexdigest() not in runs
