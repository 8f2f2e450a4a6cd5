"""Policies from RLlib checkpoints (``pursuit-train rllib``), for ``pursuit-eval`` and as training opponents.

A checkpoint is a directory with ``rllib_checkpoint.json`` (an RLlib Algorithm checkpoint) and ``pursuit_train.json``
(what ``pursuit-train rllib`` trained: mode, scenario, action mode); a run directory (``--out``) stands for its
newest checkpoint.  Only the RLModules are read (``RLModule.from_checkpoint``), so no Ray cluster is started, and
actions are deterministic: the mean of the action distribution (a diagonal Gaussian for these Box spaces), clipped
to ``[-1, 1]`` as RLlib's action normalization does for these spaces.

Which module plays which side:

| mode of the run | ``--evader`` | ``--pursuers`` |
|---|---|---|
| ``selfplay`` | module ``evader`` | module ``pursuer``, shared: applied to each pursuer's own observation |
| ``evader`` | ``default_policy`` | (none) |
| ``pursuers`` | (none) | ``default_policy``, joint: all observations concatenated in agent order, all actions out |
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np


from .waypoints import ACTION_MODES, LearnedPursuers

CHECKPOINT_FILE = "rllib_checkpoint.json"
SIDECAR = "pursuit_train.json"
MODES = ("selfplay", "evader", "pursuers")
PURSUER_MODULE = "pursuer"
EVADER_MODULE = "evader"
SINGLE_MODULE = "default_policy"  # RLlib's module id for a single-agent run
INSTALL_HINT = 'pip install "pursuit-env[rllib]" -c constraints.txt'
_ITERATION = re.compile(r"iter_(\d+)$")


def require_rllib() -> None:
    """Raise ``ValueError`` with the install command when Ray RLlib is missing."""
    try:
        import ray.rllib  # noqa: F401
    except ImportError as exc:
        raise ValueError(f"RLlib training and RLlib checkpoints need Ray RLlib: {INSTALL_HINT}") from exc


def checkpoints(run: str | Path) -> list[Path]:
    """The checkpoints of a run directory (``run/checkpoints/iter_NNNNNN``), oldest first, by iteration."""
    found = []
    for path in (Path(run) / "checkpoints").glob("iter_*"):
        match = _ITERATION.search(path.name)
        if match and (path / CHECKPOINT_FILE).is_file():
            found.append((int(match.group(1)), path))
    return [path for _, path in sorted(found)]


def is_rllib_path(spec: Any) -> bool:
    """Whether ``spec`` names a directory, i.e. is meant as an RLlib checkpoint or run (names and .zip are not)."""
    return isinstance(spec, (str, Path)) and Path(spec).is_dir()


def resolve_checkpoint(path: str | Path) -> Path:
    """The checkpoint directory ``path`` stands for: itself, or a run directory's newest checkpoint."""
    path = Path(path)
    if (path / CHECKPOINT_FILE).is_file():
        return path
    found = checkpoints(path)
    if not found:
        raise ValueError(
            f"{str(path)!r} is neither an RLlib checkpoint (no {CHECKPOINT_FILE}) nor a pursuit-train rllib run "
            "(no checkpoints/iter_* in it)"
        )
    return found[-1]


def checkpoint_config(path: str | Path) -> dict[str, Any]:
    """What ``pursuit-train rllib`` recorded beside a checkpoint (``pursuit_train.json``)."""
    checkpoint = resolve_checkpoint(path)
    sidecar = checkpoint / SIDECAR
    if not sidecar.is_file():
        raise ValueError(f"{str(checkpoint)!r} has no {SIDECAR}: it was not written by pursuit-train rllib")
    return json.loads(sidecar.read_text())


def check_checkpoint(side: str, path: str | Path) -> dict[str, Any]:
    """The recorded config of ``path`` if it holds a policy for ``side`` ("evader" or "pursuers"), else ValueError."""
    config = checkpoint_config(path)
    mode = config.get("mode")
    if mode not in MODES:
        raise ValueError(f"{str(path)!r}: recorded mode must be one of {list(MODES)}, got {mode!r}")
    if mode != "selfplay" and mode != side:
        raise ValueError(f"{str(path)!r} was trained with --mode {mode}: it holds no {side} policy")
    return config


def load_module(path: str | Path, module_id: str) -> Any:
    """One RLModule of a checkpoint, in eval mode, without starting Ray."""
    require_rllib()
    from ray.rllib.core.rl_module.rl_module import RLModule

    checkpoint = resolve_checkpoint(path)
    module_dir = checkpoint / "learner_group" / "learner" / "rl_module" / module_id
    if not module_dir.is_dir():
        raise ValueError(f"{str(checkpoint)!r} has no RLModule {module_id!r}")
    module = RLModule.from_checkpoint(module_dir)
    module.eval()
    return module


class ModuleActor:
    """Deterministic actions of an RLModule: the action distribution's mean, clipped to ``[-1, 1]``.

    :param module: a torch RLModule with Box observation and action spaces.
    """

    def __init__(self, module: Any) -> None:
        self.module = module
        self.observation_size = int(np.prod(module.observation_space.shape))
        self.action_size = int(np.prod(module.action_space.shape))
        self._distribution = module.get_inference_action_dist_cls()

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        """Actions ``(B, action_size)`` for observations ``(B, observation_size)``."""
        import torch

        batch = np.asarray(batch, dtype=np.float32)
        if batch.ndim != 2 or batch.shape[1] != self.observation_size:
            raise ValueError(f"observations must have shape (B, {self.observation_size}) for this RLModule, got {batch.shape}")
        threads = torch.get_num_threads()
        torch.set_num_threads(1)  # a few rows through a small MLP: threads only add waiting (and thread-count bits)
        try:
            with torch.no_grad():
                out = self.module.forward_inference({"obs": torch.from_numpy(batch)})
                mean = self._distribution.from_logits(out["action_dist_inputs"]).to_deterministic().sample()
        finally:
            torch.set_num_threads(threads)
        return np.clip(mean.numpy().astype(np.float32), -1.0, 1.0)


def _check_size(actor: ModuleActor, expected: int, what: str, path: Any) -> None:
    if actor.observation_size != expected:
        raise ValueError(
            f"{str(path)!r}: the {what} module takes {actor.observation_size} observation values, this scenario "
            f"gives {expected} (evaluate it on the scenario it was trained on)"
        )


class RLlibEvader:
    """An evader policy from an RLlib checkpoint (``selfplay`` or ``evader`` mode)."""

    def __init__(self, path: str | Path) -> None:
        config = check_checkpoint("evader", path)
        self.path = resolve_checkpoint(path)
        self.actor = ModuleActor(load_module(self.path, EVADER_MODULE if config["mode"] == "selfplay" else SINGLE_MODULE))
        self.observation_size = config["evader_observation_size"]
        _check_size(self.actor, self.observation_size, "evader", path)

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        observation = np.asarray(observation, dtype=np.float32).reshape(1, -1)
        if observation.shape[1] != self.observation_size:
            raise ValueError(f"evader observation must have {self.observation_size} values, got {observation.shape[1]}")
        return self.actor(observation)[0]


class RLlibPursuers(LearnedPursuers):
    """Pursuers from an RLlib checkpoint: the shared ``pursuer`` module of a self-play run applied to every
    pursuer, or the joint module of a ``pursuers`` run (its recorded action mode; waypoint fallbacks are counted).

    :param path: a checkpoint or run directory.
    :param spec: the team's ``TeamSpec`` (or what ``TeamSpec.of`` takes).
    """

    name = "rllib"

    def __init__(self, path: str | Path, spec: Any) -> None:
        config = check_checkpoint("pursuers", path)
        self.path = resolve_checkpoint(path)
        self.shared = config["mode"] == "selfplay"
        action_mode = config.get("action_mode", "direct")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"{str(path)!r}: recorded action_mode must be one of {list(ACTION_MODES)}, got {action_mode!r}")
        super().__init__(spec, action_mode)
        self.actor = ModuleActor(load_module(self.path, PURSUER_MODULE if self.shared else SINGLE_MODULE))
        size = self.spec.layout.size
        _check_size(self.actor, size if self.shared else size * len(self.names), "pursuer", path)

    def _act(self, batch: np.ndarray) -> np.ndarray:
        if self.shared:
            return self.actor(batch)
        return self.actor(batch.reshape(1, -1))[0].reshape(len(self.names), -1)
