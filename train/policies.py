"""Names and saved models that ``pursuit-eval`` and ``pursuit-train`` accept for either side."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

import baselines
from pursuit_env.evaders import EVADER_POLICIES, make_evader_policy

from .rllib_policy import RLlibEvader, RLlibPursuers, check_checkpoint, is_rllib_path
from .waypoints import ACTION_MODES, LearnedPursuers

SB3_ALGORITHMS = ("PPO", "SAC", "TD3", "A2C")


def describe_policies() -> str:
    return (
        f"pursuer policies: {', '.join(sorted(baselines.PURSUER_POLICIES))}, a saved SB3 model (.zip) or an RLlib "
        f"checkpoint (directory); evaders: {', '.join(sorted(EVADER_POLICIES))}, a saved SB3 model (.zip) or an "
        "RLlib checkpoint (directory)"
    )


def describe_pursuers(spec: Any) -> str:
    """One line naming a pursuer policy: a registered name with the first sentence of its docstring, a saved model's
    path, or a callable's type."""
    if isinstance(spec, str) and spec in baselines.PURSUER_POLICIES:
        doc = (baselines.PURSUER_POLICIES[spec].__doc__ or "").strip()
        first = " ".join(doc.split("\n\n")[0].split()).split(". ")[0].rstrip(".")
        return f"{spec} ({first})" if first else spec
    if _is_rllib(spec, baselines.PURSUER_POLICIES):
        return f"RLlib checkpoint {spec}"
    if isinstance(spec, (str, Path)):
        return f"saved model {spec}"
    return type(spec).__name__


def load_model(path: str | Path) -> Any:
    """Load a saved Stable-Baselines3 model, whichever of PPO/SAC/TD3/A2C saved it; a residual evader's
    (``"residual"`` in its ``.json``) comes with its base added (``train.residual.ResidualPolicy``), a switching
    evader's (``"switch"``) with its skills (``train.switch.SwitchPolicy``)."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"saved model {str(path)!r} does not exist")
    try:
        import stable_baselines3 as sb3
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ValueError("loading a saved model needs the train extra: pip install 'pursuit-env[train]'") from exc
    errors = []
    recorded = str(model_config(path).get("algo", "")).upper()  # pursuit-train writes it beside the model
    order = ([recorded] if recorded in SB3_ALGORITHMS else []) + [a for a in SB3_ALGORITHMS if a != recorded]
    for name in order:
        try:
            model = getattr(sb3, name).load(path, device="cpu")
        except Exception as exc:  # try the next algorithm, report all at the end
            errors.append(f"{name}: {type(exc).__name__}")
            continue
        return with_high_level(model, model_config(path))
    raise ValueError(f"{str(path)!r} is not a loadable SB3 model ({'; '.join(errors)})")


def with_high_level(model: Any, config: dict[str, Any]) -> Any:
    """The evader as its sidecar ``config`` says it plays: a residual's correction ``model`` with its base added
    (``train.residual``), a switch ``model`` with its skills (``train.switch``); any other model as it is."""
    if config.get("residual"):
        from .residual import ResidualPolicy as Played

        kind, name = "residual", config["residual"]
    elif config.get("switch"):
        from .switch import SwitchPolicy as Played

        kind, name = "switching", config["switch"]
    else:
        return model
    if "scenario" not in config:
        raise ValueError(f"a {kind} evader's .json must name its scenario (the skills read its map), got {config}")
    return Played(model, name, config["scenario"])


class ModelEvader:
    """An evader policy from a saved SB3 model (deterministic actions)."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        action, _ = self.model.predict(np.asarray(observation, dtype=np.float32), deterministic=True)
        return np.asarray(action, dtype=np.float32)


class ModelPursuers(LearnedPursuers):
    """Pursuers from a saved SB3 model trained with parameter sharing: one network, each pursuer's observation.

    :param model: the loaded model.
    :param spec: the team's ``TeamSpec`` (or what ``TeamSpec.of`` takes).
    :param action_mode: how the model was trained (``model.json`` beside the .zip says): ``"direct"`` actions, or
        ``"waypoint"`` targets flown by the safe inner loop (its fallbacks are counted here).
    """

    name = "model"

    def __init__(self, model: Any, spec: Any, action_mode: str = "direct") -> None:
        if action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {list(ACTION_MODES)}, got {action_mode!r}")
        super().__init__(spec, action_mode)
        self.model = model

    def _act(self, batch: np.ndarray) -> np.ndarray:
        return self.model.predict(batch, deterministic=True)[0]


def model_config(path: str | Path) -> dict[str, Any]:
    """The ``.json`` that ``pursuit-train`` writes beside a model (empty if there is none)."""
    sidecar = Path(path).with_suffix(".json")
    return json.loads(sidecar.read_text()) if sidecar.is_file() else {}


def _is_model_path(spec: Any) -> bool:
    return isinstance(spec, (str, Path)) and str(spec).endswith(".zip")


def _is_rllib(spec: Any, names: Any) -> bool:
    """A directory that is not a policy name (a name wins over a folder of that name): an RLlib checkpoint or run."""
    return not (isinstance(spec, str) and spec in names) and is_rllib_path(spec)


def check_spec(side: str, spec: Any) -> None:
    """Raise ValueError unless ``spec`` names a known policy for ``side`` ("pursuers" or "evader"), an existing
    saved model, or an RLlib checkpoint (or run directory) holding a policy for ``side``; callables pass."""
    if callable(spec) and not isinstance(spec, (str, Path)):
        return
    names = sorted(baselines.PURSUER_POLICIES) if side == "pursuers" else sorted(EVADER_POLICIES)
    if _is_rllib(spec, names):
        check_checkpoint(side, spec)
        return
    if _is_model_path(spec):
        if not Path(spec).is_file():
            raise ValueError(f"saved model {str(spec)!r} does not exist")
        return
    if spec not in names:
        what = "pursuer policy" if side == "pursuers" else "evader"
        raise ValueError(
            f"{what} must be one of {names}, a saved SB3 model (.zip) or an RLlib checkpoint directory, got {spec!r}"
        )


def make_evader(spec: str | Path | Any) -> Any:
    """A fresh evader policy: a scripted evader by name (a new instance per call: scripted evaders keep per-episode
    state, one per world), a saved SB3 model path, an RLlib checkpoint directory, or a callable (returned as is)."""
    if _is_model_path(spec):
        return ModelEvader(load_model(spec))
    if _is_rllib(spec, EVADER_POLICIES):
        return RLlibEvader(spec)
    if isinstance(spec, str) and spec not in EVADER_POLICIES:
        raise ValueError(
            f"evader must be one of {sorted(EVADER_POLICIES)}, a saved SB3 model (.zip) or an RLlib checkpoint "
            f"directory, got {spec!r}"
        )
    if isinstance(spec, str) or callable(spec):
        return make_evader_policy(spec)
    raise ValueError(f"evader must be a scripted evader name, a saved model (.zip) or a callable, got {type(spec).__name__}")


def make_pursuers(spec: str | Path | Any, team: Any, **kwargs: Any) -> Any:
    """A pursuer controller for ``team`` (a ``TeamSpec`` or what ``TeamSpec.of`` takes) from a name in
    ``baselines.PURSUER_POLICIES`` (built with the keywords ``kwargs``), a saved SB3 model path or an RLlib checkpoint
    directory; a callable is returned as is."""
    if kwargs and (not isinstance(spec, str) or _is_model_path(spec) or _is_rllib(spec, baselines.PURSUER_POLICIES)):
        raise ValueError(f"controller keywords {sorted(kwargs)} apply to a policy built by name, not to {spec!r}")
    if _is_model_path(spec):
        return ModelPursuers(load_model(spec), team, model_config(spec).get("action_mode", "direct"))
    if _is_rllib(spec, baselines.PURSUER_POLICIES):
        return RLlibPursuers(spec, team)
    if isinstance(spec, str):
        return baselines.make_pursuer_policy(spec, team, **kwargs)
    if callable(spec):
        return spec
    raise ValueError(f"pursuers must be a policy name or a saved model path, got {type(spec).__name__}")
