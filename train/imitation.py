"""A warm start for reinforcement learning: behaviour cloning of a scripted evader into a PPO policy.

``demonstrations(evader, opponent, scenario, seeds)`` plays a scripted evader (e.g. ``hide_dash``) against a pursuer
policy on the batched core and keeps what the evader saw and did.  ``imitate(model, episodes)`` then fits the PPO
model's mean action to the demonstrated actions (mean squared error; the policy's exploration noise is set apart, to
``log_std``) and its critic to the demonstrations' discounted returns under the training reward (the reach-avoid
outcome and the ``GoalShaping`` potential), so that the first PPO updates start from a critic that roughly knows
the game rather than from a random one.  A memoryless network cannot copy a scripted evader that keeps a timer
(``hide_dash`` waits a drawn time in the zone), so the clone starts near its teacher, not at it; PPO goes on from
there.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from pursuit_env.checks import integer, number
from pursuit_env.observations import evader_layout
from pursuit_env.scenarios import load_scenario

from .batch_eval import Episode, run_episodes
from .waypoints import waypoint_actions


def demonstrations(
    evader: str, opponent: str, scenario: Any, seeds: Sequence[int], action_noise: float = 0.0, **overrides: Any
) -> list[Episode]:
    """Episodes of the scripted ``evader`` against ``opponent`` on ``seeds``, with the evader's observations and
    actions (``train.batch_eval.run_episodes`` with ``record``); with ``action_noise`` the executed actions are
    perturbed and the recorded ones are the evader's own, so the clone also sees how to recover (DART)."""
    seeds = list(seeds)
    n_worlds = min(32, len(seeds))
    return run_episodes(opponent, evader, scenario, seeds, n_worlds, len(seeds), action_noise, **overrides)


def returns(
    episode: Episode, gamma: float, shaping: float, goal_slice: slice, win: float, loss: float, step_cost: float = 0.0
) -> np.ndarray:
    """The discounted return from every step of ``episode`` under the training reward: ``win`` on an escape, ``-loss``
    on a capture, nothing when held, plus ``GoalShaping``'s ``shaping * (gamma * phi' - phi) - step_cost`` with
    ``phi = -distance to the nearest goal`` (0 after the last step: the end counts as terminal, also when held)."""
    phi = -episode.evader_observations[:, goal_slice].min(axis=1).astype(float)
    following = np.append(phi[1:], 0.0)
    rewards = shaping * (gamma * following - phi) - step_cost
    rewards[-1] += {"escaped": win, "captured": -loss}.get(episode.outcome, 0.0)
    out = np.zeros_like(rewards)
    running = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        running = rewards[t] + gamma * running
        out[t] = running
    return out


def imitate(
    model: Any,
    episodes: Sequence[Episode],
    scenario: Any,
    shaping: float = 0.0,
    step_cost: float = 0.0,
    win: float = 10.0,
    loss: float = 10.0,
    epochs: int = 30,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    log_std: float = -1.0,
    seed: int = 0,
) -> dict[str, float]:
    """Fit ``model`` (an SB3 PPO evader with an ``MlpPolicy``) to ``episodes`` (with observations and actions);
    returns the final mean squared errors ``{"actions": ..., "values": ...}``.

    :param scenario: the episodes' scenario (for the observation layout of the goal distances).
    :param shaping: the ``GoalShaping`` weight the model will train with (0: none), ``step_cost`` its cost per step;
        ``win`` / ``loss``: the rewards of an escape and a capture (the scenario's ``escape_reward`` /
        ``capture_reward``).
    :param epochs: passes over the data (>= 1); ``batch_size`` (>= 1) samples per gradient step, Adam at
        ``learning_rate``.
    :param log_std: the policy's exploration noise afterwards (log of the standard deviation of each action entry).
    :param seed: the order of the minibatches.
    """
    if not episodes or any(e.evader_observations is None for e in episodes):
        raise ValueError("episodes must be at least one, each recorded with its observations and actions")
    slices = evader_layout(load_scenario(scenario)).slices
    if shaping and "goal_distances" not in slices:
        raise ValueError("shaping needs a scenario with goals (evader_goals)")
    goal_slice = slices.get("goal_distances", slice(0, 0))
    observations = np.concatenate([e.evader_observations for e in episodes])
    actions = np.concatenate([e.evader_actions for e in episodes])
    targets = np.concatenate([returns(e, float(model.gamma), shaping, goal_slice, win, loss, step_cost) for e in episodes])
    return fit(model, observations, actions, targets, epochs, batch_size, learning_rate, log_std, seed)


def teach_pursuers(
    model: Any, teacher: str, evader: str, scenario: Any, seeds: Sequence[int], **overrides: Any
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Demonstrations for waypoint-mode pursuers: the ``teacher``'s (a ``ReferencePursuers`` variant's) coverage
    targets as waypoint actions, every pursuer's observation beside them, against ``evader`` on ``seeds``; with the
    discounted team return (``model.gamma``) of each step.  Returns ``(observations, actions, returns)`` for ``fit``.

    The targets are the teacher's stage 1 (``diagnostics["targets"]``: the evader while seen, the coverage rule's
    points while it hides), mapped to waypoint actions (``train.waypoints.waypoint_actions``); its safe inner loop is
    the same one that flies the learned waypoints."""
    import pursuit_env
    from baselines import make_pursuer_policy

    from .policies import make_evader

    env = pursuit_env.parallel_env(scenario, evader_policy=make_evader(evader), **overrides)
    spec = env.unwrapped.team_spec
    controller = make_pursuer_policy(teacher, spec)
    observations, actions, returns_ = [], [], []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        controller.reset()
        rewards = []
        while env.agents:
            team = np.stack([obs[a] for a in spec.names])
            moves = controller(obs)
            observations.append(team)
            actions.append(waypoint_actions(controller.diagnostics["targets"], spec.scenario.arena))
            obs, reward, _, _, _ = env.step(moves)
            rewards.append(float(reward[spec.names[0]]))
        running, episode = 0.0, []
        for r in reversed(rewards):
            running = r + model.gamma * running
            episode.append(running)
        returns_.extend(reversed(episode))
    n = spec.n_pursuers
    flat = np.concatenate(observations).astype(np.float32)
    return flat, np.concatenate(actions), np.repeat(np.asarray(returns_), n)


def fit(
    model: Any,
    observations: np.ndarray,
    actions: np.ndarray,
    returns_: np.ndarray,
    epochs: int = 30,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    log_std: float = -1.0,
    seed: int = 0,
) -> dict[str, float]:
    """Fit an SB3 PPO ``model``'s mean action to ``actions`` and its critic to ``returns_`` on ``observations``
    (mean squared errors, Adam); then set its exploration noise to ``log_std``.  Returns the final errors
    ``{"actions": ..., "values": ...}``.

    :param epochs: passes over the data (>= 1); ``batch_size`` (>= 1) samples per gradient step.
    :param log_std: log of the standard deviation of each action entry afterwards (with gSDE: of the noise weights).
    :param seed: the order of the minibatches.
    """
    import torch

    integer("epochs", epochs, low=1)
    integer("batch_size", batch_size, low=1)
    number("learning_rate", learning_rate, low=0.0, low_open=True)
    if not len(observations) or not len(observations) == len(actions) == len(returns_):
        raise ValueError(
            f"observations, actions and returns_ must have one row per sample, got {len(observations)}, {len(actions)}, "
            f"{len(returns_)}"
        )
    policy = model.policy
    obs_t = torch.as_tensor(np.asarray(observations, dtype=np.float32))
    act_t = torch.as_tensor(np.clip(actions, -1.0, 1.0).astype(np.float32))
    ret_t = torch.as_tensor(np.asarray(returns_, dtype=np.float32))
    parameters = [p for name, p in policy.named_parameters() if name != "log_std"]
    optimizer = torch.optim.Adam(parameters, lr=learning_rate)
    rng = np.random.default_rng(seed)

    def errors(batch: Any) -> tuple[Any, Any]:
        latent_pi, latent_vf = policy.mlp_extractor(policy.extract_features(obs_t[batch]))
        action_error = ((policy.action_net(latent_pi) - act_t[batch]) ** 2).mean()
        return action_error, ((policy.value_net(latent_vf).squeeze(-1) - ret_t[batch]) ** 2).mean()

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # a small network: more threads only contend for the cores (and change the bits)
    try:
        policy.set_training_mode(True)
        for _ in range(epochs):
            order = rng.permutation(len(obs_t))
            for start in range(0, len(order), batch_size):
                action_error, value_error = errors(torch.as_tensor(order[start : start + batch_size]))
                optimizer.zero_grad()
                (action_error + value_error).backward()
                optimizer.step()
        policy.set_training_mode(False)
        with torch.no_grad():
            policy.log_std.fill_(float(log_std))
            action_error, value_error = errors(slice(None))
    finally:
        torch.set_num_threads(threads)  # the caller's setting, which the initialisation of its next model depends on
    return {"actions": float(action_error), "values": float(value_error)}
