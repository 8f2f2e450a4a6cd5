"""``TeamSpec``: everything a pursuer controller may know before an episode starts, made from a scenario.

A controller is built from a spec and then fed observations: ``controller = Controller(spec)``, ``controller.reset()``
at each episode start, ``actions = controller(observations)`` every step.  The spec holds the pursuers' agent names,
the layout of their observations, the map (zone polygons), the arena, ``dt``, each pursuer's altitude, the input
limits, the evader's speed bound, and the nominal model with its interval uncertainty set (eq. (8)).  It holds no
state of any world: the true models, positions and the evader's whereabouts reach a controller only through the
observations.

``TeamSpec.of(source)`` takes a spec, a ``Scenario``, a scenario name or TOML path, or any env whose ``unwrapped``
has a ``team_spec`` (the PettingZoo env and the Gymnasium views), so ``Controller(env)`` keeps working.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon, box

from .checks import number

from .dynamics import UncertaintySet, quadrotor_model
from .observations import Layout, pursuer_layout
from .scenario import Scenario
from .scenarios import load_scenario

EVADER = "evader_0"
"""The evader's agent name, ``<type>_<n>`` as PettingZoo recommends (SuperSuit's ``agent_indicator_v0`` and
others parse it)."""


def pursuer_names(n_pursuers: int) -> tuple[str, ...]:
    """The pursuers' agent names, ``pursuer_0`` ... ``pursuer_{n-1}``."""
    return tuple(f"pursuer_{i}" for i in range(n_pursuers))


def input_limits(scenario: Scenario) -> np.ndarray:
    """``[max dU, max roll, max pitch]``: the inputs that pursuer actions of +-1 map to, shape (3,)."""
    return np.array([scenario.max_thrust_deviation, scenario.max_tilt, scenario.max_tilt])


def model_set(scenario: Scenario) -> UncertaintySet:
    """The nominal model of eq. (6) for the scenario's ``dt``, ``g`` and hover thrust, with the interval set of
    eq. (8) given by the scenario's bounds: ``uncertainty_delta`` entry by entry when it is set, else the relative
    bounds ``uncertainty_a`` / ``uncertainty_b``."""
    A, B = quadrotor_model(scenario.dt, scenario.g, scenario.hover_thrust)
    if scenario.uncertainty_delta is not None:
        return UncertaintySet(A, B, np.array(scenario.uncertainty_delta))
    return UncertaintySet.relative(A, B, scenario.uncertainty_a, scenario.uncertainty_b)


@dataclass(frozen=True, eq=False)
class TeamSpec:
    """What the pursuer team knows a priori (see the module docstring).  Build it with :meth:`from_scenario` or
    :meth:`of`; the fields are derived from the scenario and must not be given by hand.

    :ivar scenario: the world's description (map, limits, speeds, rewards, how models and spawns are drawn); never a
        world's state.  It is the experiment's setup, which the team is told as the paper's pursuers know their lab;
        what the draws produce (the true models, the spawns, the evader's path) reaches a controller only through the
        observations.
    :ivar names: the pursuers' agent names, in the order of every per-pursuer array.
    :ivar layout: the layout of one pursuer's observation (``layout.split(obs)`` names its fields).
    :ivar uncertainty: the nominal model and its interval set (what a robust controller may assume).
    """

    scenario: Scenario
    names: tuple[str, ...]
    layout: Layout
    uncertainty: UncertaintySet

    @classmethod
    def from_scenario(cls, scenario: Scenario | str | Path) -> TeamSpec:
        s = load_scenario(scenario)
        return cls(s, pursuer_names(s.n_pursuers), pursuer_layout(s), model_set(s))

    @classmethod
    def of(cls, source: Any) -> TeamSpec:
        """The spec of ``source``: a ``TeamSpec`` (returned as is), a ``Scenario``, a scenario name or path, or an
        env (its ``unwrapped.team_spec``)."""
        if isinstance(source, TeamSpec):
            return source
        if isinstance(source, (Scenario, str, Path)):
            return cls.from_scenario(source)
        spec = getattr(getattr(source, "unwrapped", source), "team_spec", None)
        if isinstance(spec, TeamSpec):
            return spec
        what = type(source).__name__
        raise ValueError(f"a pursuer controller is built from a TeamSpec, a Scenario, a scenario name or an env, got {what}")

    def dilated(self, margin: float) -> TeamSpec:
        """This spec with every zone grown by ``margin`` (m, >= 0): what a controller that keeps ``margin`` more
        from the zones plans with (``ReferencePursuers(zone_margin=...)``).  Each zone is grown by mitred offsets
        (a superset of the Minkowski sum with the disc of radius ``margin``) and clipped to the arena; zones that
        then meet are merged, holes filled.  The copy keeps no fixed spawns (they belong to the world, not to the
        plan).  A goal that meets a grown zone raises ``ValueError``."""
        margin = number("zone_margin", margin, low=0.0)
        if margin == 0:
            return self
        s = self.scenario
        grown = shapely.unary_union([z.buffer(margin, join_style="mitre", mitre_limit=2.0) for z in s.polygons])
        grown = shapely.intersection(grown, box(*s.arena))
        parts = [g for g in getattr(grown, "geoms", [grown]) if g.geom_type == "Polygon" and g.area > 0]
        owners = [next(k for k, g in enumerate(parts) if g.intersects(z.representative_point())) for z in s.polygons]
        parts = [parts[k] for k in dict.fromkeys(owners)]  # in the order of the zones they grew from
        zones = [list(Polygon(g.exterior).simplify(0.0).exterior.coords)[:-1] for g in parts]
        try:
            scenario = dataclasses.replace(s, zones=zones, pursuer_spawns=None, evader_spawn=None)
        except ValueError as exc:
            raise ValueError(f"zone_margin={margin}: the grown zones do not make a valid map ({exc})") from exc
        return dataclasses.replace(self, scenario=scenario)

    # ------------------------------------------------------------------ derived facts
    @property
    def n_pursuers(self) -> int:
        return len(self.names)

    @property
    def zones(self) -> tuple[Polygon, ...]:
        """The no-fly zones as shapely Polygons."""
        return self.scenario.polygons

    @property
    def altitudes(self) -> np.ndarray:
        """Each pursuer's altitude, shape (n_pursuers,)."""
        return self.scenario.altitudes

    @property
    def input_limits(self) -> np.ndarray:
        """``[max dU, max roll, max pitch]``, shape (3,): the inputs that actions of +-1 map to."""
        return input_limits(self.scenario)

    @property
    def dt(self) -> float:
        return self.scenario.dt

    @property
    def evader_speed(self) -> float:
        return self.scenario.evader_speed
