"""The scenario: a typed, validated description of one pursuit-evasion world.

Every field has a default, so ``Scenario()`` is a valid world (a lab-sized arena with no zone), and a TOML
file or a constructor call only names what differs.  TOML keys are the field names; see ``Scenario.from_toml``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon, box
from shapely.validation import explain_validity

from . import checks

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

UNCERTAINTY_MODES = ("nominal", "episode", "time_varying", "worst")
DYNAMICS = ("linear", "nonlinear")
VISIBILITY_MODES = ("zones", "line_of_sight")

Point = tuple[float, float]
Box4 = tuple[float, float, float, float]
Disc = tuple[float, float, float]
Goal = Disc | tuple[Point, ...]  # a disc (x, y, r) or a polygon's vertices


@dataclass(frozen=True)
class Scenario:
    """One pursuit-evasion world.  All lengths in metres, times in seconds, angles in radians.

    The source column says where each default comes from: the paper's text (``paper``, with the section), its
    figures (``paper Fig.``), physics, the literature (``literature``, with the title), or our choice (``ours``, with
    the reason).  The paper gives no arena size, no altitudes, no speeds, no sample time and no sizes for the interval
    box of eq. (8): those defaults are ours.

    ========================  ====================  ============================================  =============================
    field                     default               meaning                                       source
    ========================  ====================  ============================================  =============================
    name                      "custom"              label used in logs and plots                  ours
    arena                     (-2.5, -2, 2.5, 2)    [xmin, ymin, xmax, ymax]                      ours: a lab floor (the paper
                                                                                                  gives no size)
    zones                     ()                    no-fly polygons (lists of [x, y]); may be     ours
                                                    non-convex, must be simple, inside the arena
                                                    and disjoint
    evader_goals              ()                    reach-avoid goals: polygons (lists of [x,     ours: none is the paper's
                                                    y]) or discs [x, y, r]; the evader escapes    pure pursuit (the paper has
                                                    when its position is inside or on one. Each   no goals)
                                                    must lie in the arena, touch no zone (an
                                                    escape is seen) and no spawn region or spawn
    n_pursuers                3                     number of quadrotors                          paper (Sec. V)
    pursuer_altitudes         None                  one altitude per pursuer; None spreads them   ours
                                                    evenly over altitude_range
    altitude_range            (0.8, 1.2)            altitudes to spread over; the paper asks      ours
                                                    only h_pi != h_pj (Sec. II)
    pursuer_spawns            None                  fixed [x, y] per pursuer; None draws them at  ours
                                                    random
    evader_spawn              None                  fixed [x, y]; None draws it at random         ours
    pursuer_spawn_region      None                  box for random pursuer spawns (None: the      ours
                                                    arena)
    evader_spawn_region       None                  the same for the evader                       ours
    spawn_clearance           0.3                   random spawns keep this from every zone       ours: above the planner's
                                                                                                  r_min
    min_spawn_distance        1.0                   random pursuers keep this from the evader     ours: no capture at reset
    evader_speed              0.25                  m/s, the ground robot's bound v_max           ours (the m3pi's speed is not
                                                                                                  stated)
    dt                        0.1                   sample time T_s of eq. (6)                    ours (not stated)
    capture_radius            0.1                   horizontal capture distance                   ours, after the paper's
                                                                                                  "within 10 cm" (Sec. V)
    max_steps                 600                   truncation (60 s at dt = 0.1)                 ours
    g                         9.81                  gravitational acceleration in eq. (6)         physics
    hover_thrust              1.0                   U* of eq. (6); thrust is in units of it       ours (units)
    max_tilt                  0.3                   roll/pitch command limit (about 17 deg)       ours: keeps the small-angle
                                                                                                  model fair
    max_thrust_deviation      0.3                   |dU| limit, fraction of U*                    ours
    uncertainty               "episode"             how the true model is drawn from eq. (8):     ours; time_varying is the
                                                    nominal, episode (once per reset),            paper's LTV view (Sec. IV)
                                                    time_varying (every step), worst (a random
                                                    vertex per reset); linear plant only
    uncertainty_a             0.05                  relative bound on A's T_s entries (eq. (8))   ours: eq. (8) gives the form,
                                                                                                  not the size
    uncertainty_b             0.10                  relative bound on B's non-zero entries        ours, as uncertainty_a
    uncertainty_delta         None                  the box's bounds Delta of eq. (8) entry by    ours; python -m
                                                    entry, 6 x 9 (rows of [A | B]), >= 0;         baselines.identify writes
                                                    replaces uncertainty_a / uncertainty_b        one for a plant
    disturbance               0.0                   bound (m/s) of a uniform additive velocity    ours
                                                    disturbance per step
    dynamics                  "linear"              the true plant: linear (eq. (6) with its      ours; linear is the paper's
                                                    model drawn from eq. (8)) or nonlinear (the   model
                                                    quadrotor of pursuit_env.quadrotor: full
                                                    rotation, attitude lag, thrust limits,
                                                    drag, wind); the fields below act only on
                                                    the nonlinear plant
    attitude_lag              0.2                   time constant (s) of the inner attitude loop  literature: the first-order
                                                    (roll and pitch follow their commands         roll/pitch model of a small
                                                    with a first-order lag; 0: at once)           quadrotor (AscTec
                                                                                                  Hummingbird: roll 0.20 s,
                                                                                                  pitch 0.23 s) in "Model
                                                                                                  Predictive Control for
                                                                                                  Trajectory Tracking of
                                                                                                  Unmanned Aerial Vehicles
                                                                                                  Using Robot Operating
                                                                                                  System"
    drag                      0.2                   linear drag (1/s): acceleration -drag x the   literature: "System
                                                    velocity relative to the air (drag x dt <=    Identification of the
                                                    1 on the nonlinear plant)                     Crazyflie 2.0 Nano
                                                                                                  Quadrocopter", its rotor
                                                                                                  drag at hover rotor speed
                                                                                                  per unit mass (about 0.2)
    thrust_to_weight          2.0                   the rotors' largest total thrust in units of  ours: a typical small
                                                    U* (the smallest is 0: rotors do not push     quadrotor's
                                                    down)
    wind_mean                 (0.0, 0.0, 0.0)       mean wind velocity [x, y, z] (m/s)            ours: no wind (the paper
                                                                                                  flew indoors)
    wind_gust                 0.0                   std (m/s) of each wind component's            ours: no gusts
                                                    Ornstein-Uhlenbeck gust, per pursuer
    wind_gust_time            2.0                   correlation time (s) of the gusts             ours
    capture_reward            10.0                  team reward on capture (the evader gets the   ours (the paper has no
                                                    negative)                                     rewards)
    escape_reward             10.0                  minus this team reward on escape (the evader  ours: as capture_reward, so
                                                    gets +escape_reward); capture wins a step     the game stays symmetric
                                                    with both
    distance_weight           1.0                   minus this x the nearest pursuer's distance   ours
                                                    x dt, every step
    zone_penalty              1.0                   minus this per pursuer inside a zone, every   ours
                                                    step
    terminate_on_violation    False                 end the episode when a pursuer enters a zone  ours
    visibility                "zones"               zones: seen iff outside every zone;           paper (Sec. III);
                                                    line_of_sight: and some pursuer's segment to  line_of_sight is its future
                                                    it crosses no zone                            work
    observation_noise         0.0                   std of noise on the seen evader position (m)  ours
    n_rays                    8                     range readings to zone edges per agent        ours
                                                    (world frame, the first along +x)
    ray_range                 None                  range-reading cap; None: the arena diagonal   ours
    ========================  ====================  ============================================  =============================

    Goals (reach-avoid; ``docs/design.md`` gives the reasons): the episode terminates when the evader's position is
    inside or on a goal (a disc ``|e - c| <= r``, a polygon with its boundary), with ``info["escaped"]``; on a step
    with both capture and escape, capture wins.  A goal may not meet a zone, so every escape happens where the evader
    is outside every zone (seen, with ``visibility="zones"``).  With goals, truncation means the pursuers held the
    evader off for ``max_steps``.  Without goals nothing of the game changes.
    """

    name: str = "custom"
    arena: Box4 = (-2.5, -2.0, 2.5, 2.0)
    zones: tuple[tuple[Point, ...], ...] = ()
    evader_goals: tuple[Goal, ...] = ()
    n_pursuers: int = 3
    pursuer_altitudes: tuple[float, ...] | None = None
    altitude_range: tuple[float, float] = (0.8, 1.2)
    pursuer_spawns: tuple[Point, ...] | None = None
    evader_spawn: Point | None = None
    pursuer_spawn_region: Box4 | None = None
    evader_spawn_region: Box4 | None = None
    spawn_clearance: float = 0.3
    min_spawn_distance: float = 1.0
    evader_speed: float = 0.25
    dt: float = 0.1
    capture_radius: float = 0.1
    max_steps: int = 600
    g: float = 9.81
    hover_thrust: float = 1.0
    max_tilt: float = 0.3
    max_thrust_deviation: float = 0.3
    uncertainty: str = "episode"
    uncertainty_a: float = 0.05
    uncertainty_b: float = 0.10
    uncertainty_delta: tuple[tuple[float, ...], ...] | None = None
    disturbance: float = 0.0
    dynamics: str = "linear"
    attitude_lag: float = 0.2
    drag: float = 0.2
    thrust_to_weight: float = 2.0
    wind_mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wind_gust: float = 0.0
    wind_gust_time: float = 2.0
    capture_reward: float = 10.0
    escape_reward: float = 10.0
    distance_weight: float = 1.0
    zone_penalty: float = 1.0
    terminate_on_violation: bool = False
    visibility: str = "zones"
    observation_noise: float = 0.0
    n_rays: int = 8
    ray_range: float | None = None
    _polygons: tuple[Polygon, ...] = field(init=False, repr=False, compare=False)
    _goal_regions: tuple[Polygon, ...] = field(init=False, repr=False, compare=False)

    # ------------------------------------------------------------------ construction
    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "arena", _box("arena", self.arena))
        set_(
            self,
            "zones",
            tuple(_polygon_vertices(f"zones[{i}]", z) for i, z in enumerate(checks.sequence("zones", self.zones))),
        )
        set_(self, "evader_goals", _goals(self.evader_goals))
        set_(self, "n_pursuers", checks.integer("n_pursuers", self.n_pursuers, low=1))
        set_(self, "altitude_range", _point("altitude_range", self.altitude_range))
        if self.pursuer_altitudes is not None:
            alts = tuple(
                _float(f"pursuer_altitudes[{i}]", a)
                for i, a in enumerate(checks.sequence("pursuer_altitudes", self.pursuer_altitudes))
            )
            set_(self, "pursuer_altitudes", alts)
        if self.pursuer_spawns is not None:
            spawns = tuple(
                _point(f"pursuer_spawns[{i}]", p) for i, p in enumerate(checks.sequence("pursuer_spawns", self.pursuer_spawns))
            )
            set_(self, "pursuer_spawns", spawns)
        if self.evader_spawn is not None:
            set_(self, "evader_spawn", _point("evader_spawn", self.evader_spawn))
        for name in ("pursuer_spawn_region", "evader_spawn_region"):
            if getattr(self, name) is not None:
                set_(self, name, _box(name, getattr(self, name)))
        for name in (
            "spawn_clearance",
            "min_spawn_distance",
            "disturbance",
            "observation_noise",
            "capture_reward",
            "escape_reward",
            "distance_weight",
            "zone_penalty",
            "attitude_lag",
            "drag",
            "wind_gust",
        ):
            set_(self, name, _float(name, getattr(self, name), low=0.0))
        for name in ("evader_speed", "dt", "capture_radius", "g", "hover_thrust", "wind_gust_time"):
            set_(self, name, _float(name, getattr(self, name), low=0.0, low_open=True))
        set_(self, "max_steps", checks.integer("max_steps", self.max_steps, low=1))
        set_(self, "n_rays", checks.integer("n_rays", self.n_rays, low=0))
        set_(self, "max_tilt", _float("max_tilt", self.max_tilt, low=0.0, low_open=True, high=math.pi / 2))
        set_(self, "max_thrust_deviation", _float("max_thrust_deviation", self.max_thrust_deviation, low=0.0, low_open=True))
        set_(self, "uncertainty_a", _float("uncertainty_a", self.uncertainty_a, low=0.0, high=1.0))
        set_(self, "uncertainty_b", _float("uncertainty_b", self.uncertainty_b, low=0.0, high=1.0))
        if self.ray_range is not None:
            set_(self, "ray_range", _float("ray_range", self.ray_range, low=0.0, low_open=True))
        checks.choice("uncertainty", self.uncertainty, UNCERTAINTY_MODES)
        self._check_plant()
        checks.choice("visibility", self.visibility, VISIBILITY_MODES)
        checks.flag("terminate_on_violation", self.terminate_on_violation)
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        set_(self, "_polygons", tuple(Polygon(z) for z in self.zones))
        set_(self, "_goal_regions", tuple(map(_goal_region, self.evader_goals)))
        self._check_geometry()

    def _check_geometry(self) -> None:
        arena = box(*self.arena)
        for i, poly in enumerate(self._polygons):
            if not poly.is_valid:
                raise ValueError(f"zones[{i}] is not a simple polygon: {explain_validity(poly)}")
            if poly.area <= 0:
                raise ValueError(f"zones[{i}] has zero area")
            if not arena.contains(poly):
                raise ValueError(f"zones[{i}] must lie inside arena {list(self.arena)}")
            for j in range(i):
                if poly.intersects(self._polygons[j]):
                    raise ValueError(f"zones[{i}] and zones[{j}] overlap or touch; zones must be disjoint")
        self._check_limits_and_altitudes()
        self._check_spawns(arena)
        for i, goal in enumerate(self.evader_goals):
            self._check_goal_shape(f"evader_goals[{i}]", goal, self._goal_regions[i], arena)
            self._check_goal_clear(f"evader_goals[{i}]", goal, self._goal_regions[i])

    def _check_plant(self) -> None:
        """The true plant's fields (``dynamics`` and the nonlinear plant's), and the box ``uncertainty_delta``."""
        set_ = object.__setattr__
        checks.choice("dynamics", self.dynamics, DYNAMICS)
        set_(self, "thrust_to_weight", _float("thrust_to_weight", self.thrust_to_weight, low=1.0, low_open=True))
        wind = checks.sequence("wind_mean", self.wind_mean)
        if len(wind) != 3:
            raise ValueError(f"wind_mean must be [x, y, z] (m/s), got {self.wind_mean!r}")
        set_(self, "wind_mean", tuple(_float(f"wind_mean[{i}]", w) for i, w in enumerate(wind)))
        if self.dynamics == "nonlinear":
            self._check_nonlinear()
        if self.dynamics == "linear" and (self.wind_gust > 0 or any(self.wind_mean)):
            raise ValueError("wind_mean and wind_gust act on the nonlinear plant only: set dynamics='nonlinear'")
        if self.uncertainty_delta is not None:
            delta = checks.matrix("uncertainty_delta", self.uncertainty_delta, (6, 9))
            if np.any(delta < 0):
                i, j = np.argwhere(delta < 0)[0]
                raise ValueError(f"uncertainty_delta entries must be >= 0, got {delta[i, j]} at [{i}][{j}]")
            defaults = {f.name: f.default for f in dataclasses.fields(Scenario)}
            if (self.uncertainty_a, self.uncertainty_b) != (defaults["uncertainty_a"], defaults["uncertainty_b"]):
                raise ValueError("uncertainty_delta replaces uncertainty_a and uncertainty_b: leave those at their defaults")
            set_(self, "uncertainty_delta", tuple(tuple(float(v) for v in row) for row in delta))

    def _check_nonlinear(self) -> None:
        """What the nonlinear plant asks of the other fields: a drag that does not reverse a step's velocity, and no
        model draw (there is no linear model to draw)."""
        if self.drag * self.dt > 1.0:
            raise ValueError(
                f"drag * dt must be <= 1 on the nonlinear plant (a step would reverse the velocity relative to the "
                f"air), got drag {self.drag} and dt {self.dt}"
            )
        if self.uncertainty != "episode":
            raise ValueError(
                f"uncertainty draws the linear plant's true model from eq. (8); the nonlinear plant has none to draw: "
                f"leave it at 'episode' with dynamics='nonlinear', got {self.uncertainty!r}"
            )

    def _check_limits_and_altitudes(self) -> None:
        if self.max_thrust_deviation >= self.hover_thrust:
            raise ValueError(
                f"max_thrust_deviation must be below hover_thrust={self.hover_thrust} (rotors cannot push down), "
                f"got {self.max_thrust_deviation}"
            )
        lo, hi = self.altitude_range
        if not 0 < lo <= hi:
            raise ValueError(f"altitude_range must satisfy 0 < low <= high, got {list(self.altitude_range)}")
        if self.pursuer_altitudes is not None:
            alts = self.pursuer_altitudes
            if len(alts) != self.n_pursuers:
                raise ValueError(f"pursuer_altitudes must have n_pursuers={self.n_pursuers} entries, got {len(alts)}")
            if any(a <= 0 for a in alts):
                raise ValueError(f"pursuer_altitudes must all be > 0, got {list(alts)}")
            if len(set(alts)) != len(alts):
                raise ValueError(f"pursuer_altitudes must be distinct (the paper's h_pi != h_pj), got {list(alts)}")
        elif self.n_pursuers > 1 and lo == hi:
            raise ValueError("altitude_range must have low < high when several pursuers spread over it")

    def _check_spawns(self, arena: Polygon) -> None:
        if self.pursuer_spawns is not None:
            if len(self.pursuer_spawns) != self.n_pursuers:
                raise ValueError(
                    f"pursuer_spawns must have n_pursuers={self.n_pursuers} entries, got {len(self.pursuer_spawns)}"
                )
            for i, p in enumerate(self.pursuer_spawns):
                self._check_free_point(f"pursuer_spawns[{i}]", p)
        if self.evader_spawn is not None:
            self._check_free_point("evader_spawn", self.evader_spawn)
        for name in ("pursuer_spawn_region", "evader_spawn_region"):
            region = getattr(self, name)
            if region is not None and not arena.buffer(1e-9).contains(box(*region)):
                raise ValueError(f"{name} must lie inside arena {list(self.arena)}, got {list(region)}")

    def _check_free_point(self, name: str, p: Point) -> None:
        xmin, ymin, xmax, ymax = self.arena
        if not (xmin <= p[0] <= xmax and ymin <= p[1] <= ymax):
            raise ValueError(f"{name}={list(p)} must lie inside arena {list(self.arena)}")
        for i, poly in enumerate(self._polygons):
            if shapely.intersects_xy(poly, *p):
                raise ValueError(f"{name}={list(p)} lies inside zones[{i}]; spawns must be in free space")

    def _check_goal_shape(self, name: str, goal: Goal, region: Polygon, arena: Polygon) -> None:
        """A goal is a simple polygon of positive area, or a disc, inside the arena."""
        if is_disc(goal):
            x, y, r = goal
            xmin, ymin, xmax, ymax = self.arena
            if not (xmin <= x - r and x + r <= xmax and ymin <= y - r and y + r <= ymax):
                raise ValueError(f"{name}: the disc {list(goal)} must lie inside arena {list(self.arena)}")
            return
        if not region.is_valid:
            raise ValueError(f"{name} is not a simple polygon: {explain_validity(region)}")
        if region.area <= 0:
            raise ValueError(f"{name} has zero area")
        if not arena.contains(region):
            raise ValueError(f"{name} must lie inside arena {list(self.arena)}")

    def _check_goal_clear(self, name: str, goal: Goal, region: Polygon) -> None:
        """A goal meets no zone (an escape must be seen: the evader leaves every zone before it reaches a goal) and no
        spawn region or fixed spawn (no episode starts escaped, or with a pursuer on an exit)."""
        for j, zone in enumerate(self._polygons):
            if _goal_meets(goal, region, zone):
                raise ValueError(
                    f"{name} overlaps or touches zones[{j}]; a goal must lie in free space, so that an escape is seen"
                )
        for spawn in ("evader_spawn_region", "pursuer_spawn_region"):
            box4 = getattr(self, spawn)
            if box4 is not None and _goal_meets(goal, region, box(*box4)):
                raise ValueError(f"{name} overlaps {spawn} {list(box4)}; spawns must lie outside every goal")
        spawns = [("evader_spawn", self.evader_spawn)] if self.evader_spawn is not None else []
        spawns += [(f"pursuer_spawns[{k}]", p) for k, p in enumerate(self.pursuer_spawns or ())]
        for spawn, p in spawns:
            if _goal_meets(goal, region, shapely.Point(p)):
                raise ValueError(f"{name} contains {spawn}={list(p)}; spawns must lie outside every goal")

    # ------------------------------------------------------------------ derived values
    @property
    def polygons(self) -> tuple[Polygon, ...]:
        """The zones as shapely Polygons."""
        return self._polygons

    @property
    def goal_regions(self) -> tuple[Polygon, ...]:
        """The goals as shapely Polygons (a disc as a 64-gon, for drawing; the env tests discs exactly)."""
        return self._goal_regions

    @property
    def arena_diagonal(self) -> float:
        """The arena's diagonal (m): the bound of every goal observation."""
        xmin, ymin, xmax, ymax = self.arena
        return float(math.hypot(xmax - xmin, ymax - ymin))

    @property
    def altitudes(self) -> np.ndarray:
        """Altitude of each pursuer, shape (n_pursuers,)."""
        if self.pursuer_altitudes is not None:
            return np.array(self.pursuer_altitudes, dtype=float)
        lo, hi = self.altitude_range
        if self.n_pursuers == 1:
            return np.array([(lo + hi) / 2])
        return np.linspace(lo, hi, self.n_pursuers)

    @property
    def sensor_range(self) -> float:
        """Cap of the range readings and of the reported zone distance."""
        if self.ray_range is not None:
            return self.ray_range
        return self.arena_diagonal

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated again); unknown names raise ValueError."""
        unknown = sorted(set(changes) - set(field_names()))
        if unknown:
            raise ValueError(f"unknown scenario field(s) {unknown}; allowed: {field_names()}")
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain lists and numbers (what ``from_dict`` and TOML take)."""
        out: dict[str, Any] = {}
        for name in field_names():
            value = getattr(self, name)
            out[name] = _plain(value)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scenario:
        """Build from a mapping of field names; unknown keys raise ValueError naming them."""
        unknown = sorted(set(data) - set(field_names()))
        if unknown:
            raise ValueError(f"unknown scenario key(s) {unknown}; allowed: {field_names()}")
        return cls(**dict(data))

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Load a TOML file whose top-level keys are field names, e.g.::

        name = "corridor"
        arena = [0.0, 0.0, 6.0, 3.0]
        zones = [[[2, 0.5], [4, 0.5], [4, 2.5], [3.5, 2.5], [3.5, 1], [2, 1]]]
        evader_speed = 0.3
        """
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"scenario file {path} is not valid TOML: {exc}") from exc
        data.setdefault("name", path.stem)
        return cls.from_dict(data)


def field_names() -> list[str]:
    """The public scenario fields, in declaration order."""
    return [f.name for f in dataclasses.fields(Scenario) if f.init]


# ---------------------------------------------------------------------- validation helpers
def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _float(name: str, value: Any, low: float | None = None, high: float | None = None, low_open: bool = False) -> float:
    """A finite number ``>= low`` (``> low`` with ``low_open``) and ``< high``."""
    return checks.number(name, value, low, high, low_open=low_open, high_open=True)


def _point(name: str, value: Any) -> Point:
    items = checks.sequence(name, value)
    if len(items) != 2:
        raise ValueError(f"{name} must be [x, y], got {value!r}")
    return (_float(f"{name}[0]", items[0]), _float(f"{name}[1]", items[1]))


def _box(name: str, value: Any) -> Box4:
    items = checks.sequence(name, value)
    if len(items) != 4:
        raise ValueError(f"{name} must be [xmin, ymin, xmax, ymax], got {value!r}")
    xmin, ymin, xmax, ymax = (_float(f"{name}[{i}]", v) for i, v in enumerate(items))
    if not (xmin < xmax and ymin < ymax):
        raise ValueError(f"{name} must satisfy xmin < xmax and ymin < ymax, got {[xmin, ymin, xmax, ymax]}")
    return (xmin, ymin, xmax, ymax)


def is_disc(goal: Goal) -> bool:
    """Whether a (validated) goal is a disc ``(x, y, r)`` rather than a polygon's vertices."""
    return not isinstance(goal[0], tuple)


def _goals(value: Any) -> tuple[Goal, ...]:
    return tuple(_goal(f"evader_goals[{i}]", g) for i, g in enumerate(checks.sequence("evader_goals", value)))


def _goal(name: str, value: Any) -> Goal:
    """A goal as a disc ``(x, y, r)`` with ``r > 0`` or a polygon's vertices (see ``_polygon_vertices``)."""
    items = checks.sequence(name, value)
    numbers = [not isinstance(v, (Sequence, np.ndarray)) or isinstance(v, str) for v in items]
    if items and all(numbers):
        if len(items) != 3:
            raise ValueError(f"{name} must be a disc [x, y, r] or a polygon [[x, y], ...], got {value!r}")
        x, y, r = (_float(f"{name}[{k}]", v) for k, v in enumerate(items))
        if r <= 0:
            raise ValueError(f"{name}: a disc [x, y, r] must have r > 0, got r = {r}")
        return (x, y, r)
    if any(numbers):
        raise ValueError(f"{name} must be a disc [x, y, r] or a polygon [[x, y], ...], got {value!r}")
    return _polygon_vertices(name, value)


def _goal_region(goal: Goal) -> Polygon:
    if is_disc(goal):
        return shapely.Point(goal[:2]).buffer(goal[2], quad_segs=16)
    return Polygon(goal)


def _goal_meets(goal: Goal, region: Polygon, other: Any) -> bool:
    """Whether a goal and a closed geometry share a point (for a disc: exactly, by the centre's distance)."""
    if is_disc(goal):
        return bool(other.distance(shapely.Point(goal[:2])) <= goal[2])
    return bool(region.intersects(other))


def _polygon_vertices(name: str, value: Any) -> tuple[Point, ...]:
    vertices = [_point(f"{name}[{k}]", v) for k, v in enumerate(checks.sequence(name, value))]
    if len(vertices) > 1 and vertices[0] == vertices[-1]:
        vertices = vertices[:-1]  # a closed ring written out in full
    if len(vertices) < 3:
        raise ValueError(f"{name} must have at least 3 vertices, got {len(vertices)}")
    return tuple(vertices)
