"""Per-episode measurement for ``pursuit-eval``: what the paper plots and what a safety claim needs.

The recorder reads the env's ground truth (an evaluator may; controllers may not).  Definitions:

- ``outcome``: ``captured``, ``escaped`` (the evader reached a goal; only with goals) or ``held`` (neither: the
  pursuers held the evader off until truncation); ``time``: the seconds the episode lasted.
- ``time_to_capture`` / ``time_to_escape``: seconds until capture / escape (None if it did not happen).
- ``zone_violations``: pursuer-steps that end inside a zone.
- ``min_clearance``: the smallest signed distance (m) from any pursuer to any zone over the episode (negative:
  it was inside).
- ``mean_hidden_distance``: nearest pursuer's horizontal distance to the true evader, averaged over the steps
  it hides; ``hidden_distance_ratio`` divides that mean by the mean of the reachable bound ``v_max (t - tau)``
  over the same steps (the paper's Fig. 4 red line).
- ``mean_emergence_distance``: nearest pursuer's distance on each step the evader becomes visible again after
  hiding, averaged over emergences.
- ``cost_of_capture``: equation (2) for the pursuers' actual positions over the reachable set
  ``B(e(tau), v_max (t - tau)) ∩ Z_j``, averaged over the hidden steps (uniform density, exact).
- ``controller_ms_mean`` / ``controller_ms_p95``: wall time of the pursuer policy call per step.
- ``fallbacks``: solver fallbacks the policy reported (``policy.fallback_count``).
- ``solves`` / ``solves_per_step``: RMPC solves the policy reported (``policy.solves``), per episode and per env step
  (all pursuers together).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from baselines.area_coverage import capture_cost, reachable_set
from pursuit_env.geometry import ZoneMap


@dataclass
class EpisodeTrace:
    """Arrays over the steps of one episode (index 0 is the reset state)."""

    time: list[float] = field(default_factory=list)
    pursuers: list[np.ndarray] = field(default_factory=list)  # (n, 2) per step
    evader: list[np.ndarray] = field(default_factory=list)
    hidden: list[bool] = field(default_factory=list)
    min_distance: list[float] = field(default_factory=list)
    bound: list[float] = field(default_factory=list)  # v_max (t - tau) while hidden, nan otherwise


class EpisodeRecorder:
    """Accumulates one episode's metrics from ``env.unwrapped`` after every step.

    :param env: the ParallelEnv (its ``unwrapped.ground_truth()`` and scenario are read).
    """

    def __init__(self, env: Any) -> None:
        self.env = env.unwrapped
        self.scenario = self.env.scenario
        self.zones = ZoneMap(self.scenario.polygons, self.scenario.sensor_range)
        self.trace = EpisodeTrace()
        self.controller_seconds: list[float] = []
        self.violations = 0
        self.min_clearance = np.inf
        self.hidden_distances: list[float] = []
        self.hidden_bounds: list[float] = []
        self.emergence_distances: list[float] = []
        self.costs: list[float] = []
        self.captured_at: float | None = None
        self.escaped_at: float | None = None
        self._was_hidden = False
        self.observe()

    def observe(self, controller_seconds: float | None = None, captured: bool = False, escaped: bool = False) -> None:
        truth = self.env.ground_truth()
        s = self.scenario
        p = truth["pursuer_states"][:, :2]
        e = truth["evader_position"]
        distance = float(np.min(np.linalg.norm(p - e, axis=1)))
        inside = self.zones.inside(p)
        _, clearance = self.zones.nearest_boundary(p, inside)
        if self.scenario.zones:
            self.min_clearance = min(self.min_clearance, float(clearance.min()))
        if controller_seconds is not None:  # a step was taken (the reset state counts for clearance only)
            self.violations += int(inside.sum())
        hidden = bool(truth["evader_hidden"])
        bound = np.nan
        if hidden and truth["entry_point"] is not None:
            bound = s.evader_speed * truth["time_since_seen"]
            self.hidden_distances.append(distance)
            self.hidden_bounds.append(bound)
            zone = s.polygons[truth["zone_index"]]
            region = reachable_set(zone, truth["entry_point"], s.evader_speed, truth["time_since_seen"])
            if not region.is_empty and region.area > 1e-9:
                self.costs.append(capture_cost(region, p))
        if self._was_hidden and not hidden:
            self.emergence_distances.append(distance)
        self._was_hidden = hidden
        if controller_seconds is not None:
            self.controller_seconds.append(controller_seconds)
        if captured and self.captured_at is None:
            self.captured_at = truth["time"]
        if escaped and self.escaped_at is None:
            self.escaped_at = truth["time"]
        t = self.trace
        t.time.append(truth["time"])
        t.pursuers.append(p.copy())
        t.evader.append(e.copy())
        t.hidden.append(hidden)
        t.min_distance.append(distance)
        t.bound.append(bound)

    def summary(self, seed: int, fallbacks: int, solves: int = 0) -> dict[str, Any]:
        ms = np.array(self.controller_seconds) * 1e3 if self.controller_seconds else np.zeros(1)
        hidden_mean = _mean(self.hidden_distances)
        bound_mean = _mean(self.hidden_bounds)
        captured, escaped = self.captured_at is not None, self.escaped_at is not None
        return asdict(
            EpisodeSummary(
                seed=seed,
                outcome="captured" if captured else "escaped" if escaped else "held",
                time=self.trace.time[-1],
                captured=captured,
                time_to_capture=self.captured_at,
                escaped=escaped,
                time_to_escape=self.escaped_at,
                steps=len(self.controller_seconds),
                zone_violations=self.violations,
                min_clearance=float(self.min_clearance) if np.isfinite(self.min_clearance) else None,
                hidden_steps=len(self.hidden_distances),
                mean_hidden_distance=hidden_mean,
                hidden_distance_ratio=(hidden_mean / bound_mean) if hidden_mean is not None and bound_mean else None,
                emergences=len(self.emergence_distances),
                mean_emergence_distance=_mean(self.emergence_distances),
                cost_of_capture=_mean(self.costs),
                controller_ms_mean=float(ms.mean()),
                controller_ms_p95=float(np.percentile(ms, 95)),
                fallbacks=int(fallbacks),
                solves=int(solves),
            )
        )


@dataclass
class EpisodeSummary:
    seed: int
    outcome: str
    time: float
    captured: bool
    time_to_capture: float | None
    escaped: bool
    time_to_escape: float | None
    steps: int
    zone_violations: int
    min_clearance: float | None
    hidden_steps: int
    mean_hidden_distance: float | None
    hidden_distance_ratio: float | None
    emergences: int
    mean_emergence_distance: float | None
    cost_of_capture: float | None
    controller_ms_mean: float
    controller_ms_p95: float
    fallbacks: int
    solves: int


def aggregate(episodes: list[dict[str, Any]], controller_ms: np.ndarray | None = None) -> dict[str, Any]:
    """The aggregate over episodes (means over the episodes where a metric is defined).  ``controller_ms``, every
    step's controller time, gives the exact mean and 95th percentile; without it they come from the episodes."""
    if not episodes:
        raise ValueError("episodes must not be empty")
    emergences = sum(e["emergences"] for e in episodes)
    emergence_sum = sum(e["mean_emergence_distance"] * e["emergences"] for e in episodes if e["emergences"])
    clearances = _defined(episodes, "min_clearance")
    if controller_ms is not None and len(controller_ms):
        ms_mean, ms_p95 = float(np.mean(controller_ms)), float(np.percentile(controller_ms, 95))
    else:
        ms_mean = float(np.mean([e["controller_ms_mean"] for e in episodes]))
        ms_p95 = float(np.max([e["controller_ms_p95"] for e in episodes]))
    return {
        "episodes": len(episodes),
        "capture_rate": float(np.mean([e["captured"] for e in episodes])),
        "mean_time_to_capture": _mean(_defined(episodes, "time_to_capture")),
        "escape_rate": float(np.mean([e["escaped"] for e in episodes])),  # 0 without goals
        "mean_time_to_escape": _mean(_defined(episodes, "time_to_escape")),  # None without escapes
        "zone_violations": _total(episodes, "zone_violations"),
        "min_clearance": float(min(clearances)) if clearances else None,
        "mean_hidden_distance": _mean(_defined(episodes, "mean_hidden_distance")),
        "hidden_distance_ratio": _mean(_defined(episodes, "hidden_distance_ratio")),
        "mean_emergence_distance": emergence_sum / emergences if emergences else None,  # over all emergences
        "cost_of_capture": _mean(_defined(episodes, "cost_of_capture")),
        "controller_ms_mean": ms_mean,
        "controller_ms_p95": ms_p95,
        "fallbacks": _total(episodes, "fallbacks"),
        "solves_per_step": _total(episodes, "solves") / max(1, _total(episodes, "steps")),
    }


def _total(episodes: list[dict[str, Any]], key: str) -> int:
    return int(sum(e[key] for e in episodes))


def _defined(episodes: list[dict[str, Any]], key: str) -> list[float]:
    """``key`` of every episode where it is defined (not None)."""
    return [e[key] for e in episodes if e[key] is not None]


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None
