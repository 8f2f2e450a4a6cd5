"""Identified settings: the file ``python -m baselines.identify`` writes and ``pursuit-eval --settings``,
``benchmarks/safety.py --settings`` and ``ReferencePursuers`` take, and the plant options the command lines share.

The file is TOML with three tables::

    [scenario]          # scenario fields: the plant it was identified on and the box of eq. (8) it found
    dynamics = "nonlinear"
    wind_mean = [1.0, 0.5, 0.0]
    uncertainty_delta = [[...], ...]    # 6 x 9, Delta of eq. (8) entry by entry

    [controller]        # keywords of ReferencePursuers (and its variants)
    zone_margin = 0.06

    [identification]    # how it was found, for the record (read by nothing)

Use::

    settings = Settings.load("identified.toml")
    env = pursuit_env.parallel_env(settings.apply("paper"), evader_policy="hide")
    controller = ReferencePursuers(env, **settings.controller)

Only the plant's fields (:data:`PLANT_FIELDS`) and the box (:data:`MODEL_FIELDS`) may appear under ``[scenario]``
(the map comes from wherever the user runs), only :data:`CONTROLLER_KEYS` under ``[controller]``; anything else, a
missing file or bad TOML raises ``ValueError`` naming it, and the values are checked as scenario fields are.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pursuit_env.checks import number
from pursuit_env.scenario import DYNAMICS, Scenario
from pursuit_env.scenarios import load_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: Scenario fields of the true plant (the nonlinear quadrotor's, see ``pursuit_env.quadrotor``).
PLANT_FIELDS = ("dynamics", "attitude_lag", "drag", "thrust_to_weight", "wind_mean", "wind_gust", "wind_gust_time")
#: Scenario fields of the team's model: the box of eq. (8).
MODEL_FIELDS = ("uncertainty_delta",)
#: ``ReferencePursuers`` keywords a settings file may set.
CONTROLLER_KEYS = ("zone_margin",)
_TABLES = ("scenario", "controller", "identification")


@dataclass(frozen=True)
class Settings:
    """Scenario fields (the plant and the box), controller keywords, and the record of how they were found."""

    scenario: dict[str, Any] = field(default_factory=dict)
    controller: dict[str, Any] = field(default_factory=dict)
    identification: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.scenario) - set(PLANT_FIELDS) - set(MODEL_FIELDS))
        if unknown:
            raise ValueError(f"settings [scenario] may set only {[*PLANT_FIELDS, *MODEL_FIELDS]}, got {unknown}")
        unknown = sorted(set(self.controller) - set(CONTROLLER_KEYS))
        if unknown:
            raise ValueError(f"settings [controller] may set only {list(CONTROLLER_KEYS)}, got {unknown}")
        for key, value in self.controller.items():
            number(key, value, low=0.0)
        Scenario().replace(**self.scenario)  # every value checked as a scenario field

    @property
    def plant(self) -> dict[str, Any]:
        """The ``[scenario]`` fields of the plant (without the box)."""
        return {k: v for k, v in self.scenario.items() if k in PLANT_FIELDS}

    def apply(self, scenario: Any) -> Scenario:
        """``scenario`` (anything ``load_scenario`` takes) with the ``[scenario]`` fields set."""
        return load_scenario(scenario).replace(**self.scenario)

    @classmethod
    def load(cls, path: str | Path) -> Settings:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"settings file {str(path)!r} does not exist")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"settings file {path} is not valid TOML: {exc}") from exc
        unknown = sorted(set(data) - set(_TABLES))
        if unknown:
            raise ValueError(f"settings file {path}: unknown table(s) {unknown}; allowed: {list(_TABLES)}")
        return cls(*(dict(data.get(name, {})) for name in _TABLES))

    def write(self, path: str | Path, header: str = "") -> Path:
        """Write the file (TOML; ``header`` as comment lines on top)."""
        lines = [f"# {line}".rstrip() for line in header.splitlines()]
        for name in _TABLES:
            lines += ["", f"[{name}]"] + [f"{key} = {_toml(value)}" for key, value in getattr(self, name).items()]
        path = Path(path)
        path.write_text("\n".join(lines).lstrip("\n") + "\n")
        return path


def _toml(value: Any) -> str:
    """A TOML value of a string, bool, number or (nested) list of them."""
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"settings values must be finite, got {value}")
        return repr(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    raise ValueError(f"settings values are strings, numbers or lists, got {type(value).__name__}")


# ---------------------------------------------------------------------- the plant options of the command lines
def add_plant_arguments(parser: argparse.ArgumentParser) -> None:
    """``--dynamics``, ``--attitude-lag``, ``--drag``, ``--wind-mean X Y Z``, ``--wind-gust``, ``--wind-gust-time``
    (each overrides the scenario field of that name; absent: the scenario's)."""
    group = parser.add_argument_group("true plant (scenario fields; pursuit_env.quadrotor)")
    group.add_argument("--dynamics", choices=DYNAMICS, default=None, help="the true plant (default: the scenario's)")
    group.add_argument("--attitude-lag", type=float, default=None, help="attitude time constant (s), nonlinear plant")
    group.add_argument("--drag", type=float, default=None, help="linear drag (1/s), nonlinear plant")
    group.add_argument("--wind-mean", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"), help="mean wind (m/s)")
    group.add_argument("--wind-gust", type=float, default=None, help="std (m/s) of the Ornstein-Uhlenbeck gusts")
    group.add_argument("--wind-gust-time", type=float, default=None, help="correlation time (s) of the gusts")


def plant_overrides(args: argparse.Namespace | Mapping[str, Any]) -> dict[str, Any]:
    """The scenario fields the plant options of ``args`` set (those given), e.g. ``{"dynamics": "nonlinear"}``."""
    values = vars(args) if isinstance(args, argparse.Namespace) else dict(args)
    return {name: values[name] for name in PLANT_FIELDS if values.get(name) is not None}
