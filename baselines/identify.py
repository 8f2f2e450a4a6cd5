"""Identify the controller's model from a plant: ``[A B]`` by least squares, a box (Delta of eq. (8)) and an additive
disturbance bound that cover the residuals, and the zone margin that bound asks for.

    python -m baselines.identify --scenario paper --dynamics nonlinear --wind-mean 1 0.5 0 --wind-gust 0.5 \\
        [--episodes 60] [--max-steps 200] [--excitation 0.1] [--level 1.0] [--max-relative 0.3] [--seed 0] \\
        [--out identified.toml]

1. Record (:func:`record`): the reference (``ReferencePursuers`` with the scenario's box) flies episodes against the
   ``hide`` and ``flee`` evaders on the chosen plant, each action perturbed by an independent uniform excitation of
   ``excitation`` (in action units, so the inputs are not a function of the state and ``[A B]`` is identifiable).
   A transition is ``(z, x+)`` with ``z = [x, u]``, ``x`` the pursuer's true state minus the hover point its
   controller used at that step (``(e*, h_i, 0)``: the coordinates of the controller's model), ``u`` the input
   applied, ``x+`` the next state minus the same hover point.
2. Fit (:func:`fit`): ``x+ = D z + c`` by least squares, ``D = [A B]`` and an offset ``c`` (a mean wind is one).
3. Box (:func:`cover`): centred on the controller's nominal model ``D-bar`` (eq. (6): the controller keeps it),
   row by row the linear program ``min sum_j Delta_ij mean|z_j| + w_i`` subject to ``|r_ki| <= sum_j Delta_ij |z_kj|
   + w_i`` for the transitions ``k`` kept, ``r = x+ - D-bar z``: the narrowest band, on average over the data, that
   holds the kept residuals.  A residual inside ``sum_j Delta_ij |z_j|`` is exactly one that some model of the box
   produces (the box is the set of eq. (8), time variation included), so ``w`` is what no model of the box explains:
   the additive disturbance bound.  Uncertain entries are allowed in the velocity and input columns only (the plant
   is translation invariant, so a position column's bound would depend on where the target is, not on the
   plant), each at most ``max_relative`` of its nominal entry (a box whose input gains could reach zero certifies
   nothing).  ``level``: the fraction of each row's transitions kept, the smallest residuals (1.0: all).
4. Margin (:func:`recorded_margin`): the largest horizontal push that the recorded disturbances beyond the box, in
   their recorded order, give the nominal closed loop (eq. (6) with the controller's LQR gain); the controller grows
   the zones by it.  For the record also the worst case within ``w`` at every step (:func:`zone_margin`, the l1
   norm of the loop's impulse response times ``w``); ``docs/design.md`` ("Beyond the linear model") says why the
   first is the starting margin.
5. Calibrate (:func:`calibrate`): the reference with the identified box and the margin flies ``episodes`` fresh
   episodes (no excitation, seeds after the recorded ones) on the same maps; while a pursuer gets inside the zones
   as the controller grew them, by ``d`` at the deepest, the margin grows by ``d`` and the flights are repeated
   (at most ``rounds`` times).  The disturbances' effect through the real closed loop, fallbacks and all, is what
   no linear counterfactual predicts; this measures it.  The margin written is ``safety_factor`` (2) times the
   calibrated one: a few dozen calibration flights do not show the rarest excursions.

The result is written as settings (``baselines.settings``): the plant's fields and ``uncertainty_delta`` under
``[scenario]``, ``zone_margin`` under ``[controller]``, the fit under ``[identification]``.  Everything is seeded:
the same arguments give the same file.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linprog

import pursuit_env
from pursuit_env.checks import integer, number
from pursuit_env.dynamics import UncertaintySet
from pursuit_env.geometry import ZoneMap
from pursuit_env.scenario import Scenario
from pursuit_env.scenarios import load_scenario
from pursuit_env.team import TeamSpec, input_limits

from .common import discrete_lqr
from .reference import ReferencePursuers
from .rmpc import default_weights
from .settings import PLANT_FIELDS, Settings, add_plant_arguments, plant_overrides

#: The columns of ``z = [x, u]`` whose entries the identified box may make uncertain: velocities and inputs.
UNCERTAIN_COLUMNS = (3, 4, 5, 6, 7, 8)
EVADERS = ("hide", "flee")
#: Entries of Delta and of the bound below this are zero (the linear program's round-off).
_TINY = 1e-9


@dataclass(frozen=True)
class Transitions:
    """Recorded transitions: ``z`` (N, 9) ``[x, u]`` in the controller's coordinates, ``x_next`` (N, 6), and
    ``track`` (N,): which pursuer of which episode made each (a track's rows are in time order)."""

    z: np.ndarray
    x_next: np.ndarray
    track: np.ndarray

    def __len__(self) -> int:
        return len(self.z)


@dataclass(frozen=True)
class Identified:
    """What :func:`identify` found (shapes: ``fitted`` (6, 9), ``offset`` (6,), ``delta`` (6, 9), ``bound`` (6,))."""

    fitted: np.ndarray  # least-squares [A B]
    offset: np.ndarray  # least-squares offset c
    nominal: np.ndarray  # the controller's [A-bar B-bar] (eq. (6)), the box's centre
    delta: np.ndarray  # the box's Delta
    bound: np.ndarray  # additive disturbance bound per state row
    margin: float  # zone margin (m): safety_factor times the calibrated one (step 5)
    calibrated_margin: float  # the margin the calibration flights ended with
    recorded_margin: float  # the recorded excess residuals' largest push on the nominal closed loop (step 4)
    worst_case_margin: float  # the same for the worst disturbance within the bound at every step
    calibration: tuple[tuple[float, float], ...]  # per round: (margin flown, deepest intrusion into the grown zones)
    coverage: np.ndarray  # per row, the fraction of all transitions inside box + bound
    residual_rms: np.ndarray  # per row, rms of the least-squares residuals
    transitions: int


def record(scenarios: Sequence[Scenario], episodes: int, max_steps: int, excitation: float, seed: int = 0) -> Transitions:
    """Transitions of the reference flying ``episodes`` episodes (seed ``seed + k``, scenario ``k`` modulo their
    number, evader ``hide`` for even ``k``, else ``flee``) with a uniform excitation in ``[-excitation, excitation]``
    added to every action (its own generator, seeded by ``(seed, k)``)."""
    integer("episodes", episodes, low=1)
    integer("max_steps", max_steps, low=1)
    number("excitation", excitation, low=0.0, high=1.0)
    z, x_next, track = [], [], []
    for k in range(episodes):
        env = pursuit_env.parallel_env(scenarios[k % len(scenarios)], evader_policy=EVADERS[k % 2], max_steps=max_steps)
        controller = ReferencePursuers(env)
        names, limits = env.unwrapped.pursuers, input_limits(env.unwrapped.scenario)
        altitudes = env.unwrapped.scenario.altitudes
        noise = np.random.default_rng([seed, k])
        observations, _ = env.reset(seed=seed + k)
        controller.reset()
        while env.agents:
            commanded = controller(observations)
            hover = np.zeros((len(names), 6))
            hover[:, :2] = controller.diagnostics["dummy_evaders"]
            hover[:, 2] = altitudes
            excited = np.stack([commanded[a] for a in names]) + noise.uniform(-excitation, excitation, (len(names), 3))
            actions = np.clip(excited, -1, 1)
            state = env.unwrapped.ground_truth()["pursuer_states"]
            observations, *_ = env.step({a: actions[i].astype(np.float32) for i, a in enumerate(names)})
            applied = np.clip(actions.astype(np.float32).astype(float), -1, 1) * limits  # what the plant applies
            z.append(np.hstack([state - hover, applied]))
            x_next.append(env.unwrapped.ground_truth()["pursuer_states"] - hover)
            track.append(len(names) * k + np.arange(len(names)))
        env.close()
    return Transitions(np.concatenate(z), np.concatenate(x_next), np.concatenate(track))


def fit(data: Transitions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(D, c, residuals)``: the least-squares ``x+ = D z + c`` (``D`` (6, 9), ``c`` (6,)) and its residuals (N, 6)."""
    if len(data) < 4 * data.z.shape[1]:
        raise ValueError(f"too few transitions to fit [A B]: {len(data)} (record more episodes or steps)")
    regressors = np.hstack([data.z, np.ones((len(data), 1))])
    coefficients, *_ = np.linalg.lstsq(regressors, data.x_next, rcond=None)
    return coefficients[:-1].T, coefficients[-1], data.x_next - regressors @ coefficients


def cover(
    data: Transitions, nominal: np.ndarray, level: float = 1.0, max_relative: float = 0.3
) -> tuple[np.ndarray, np.ndarray]:
    """``(Delta, w)``: the box around ``nominal`` (6, 9) and the additive bound (6,) that hold, row by row, the
    smallest ``level`` fraction of the residuals ``|x+ - nominal z|`` (module docstring, step 3), with every
    ``Delta_ij <= max_relative |nominal_ij|``."""
    level = number("level", level, low=0.0, high=1.0, low_open=True)
    max_relative = number("max_relative", max_relative, low=0.0, high=1.0, high_open=True)
    residuals = np.abs(data.x_next - data.z @ nominal.T)
    delta, bound = np.zeros_like(nominal), np.zeros(nominal.shape[0])
    for i in range(nominal.shape[0]):
        columns = [j for j in UNCERTAIN_COLUMNS if nominal[i, j] != 0]
        size = np.abs(data.z[:, columns])
        kept = residuals[:, i] <= np.quantile(residuals[:, i], level)
        cost = np.append(size[kept].mean(axis=0), 1.0)
        lhs = -np.hstack([size[kept], np.ones((int(kept.sum()), 1))])
        bounds = [(0.0, max_relative * abs(nominal[i, j])) for j in columns] + [(0.0, None)]
        result = linprog(cost, A_ub=lhs, b_ub=-residuals[kept, i], bounds=bounds, method="highs")
        if not result.success:  # pragma: no cover - the problem is always feasible (w = max residual)
            raise RuntimeError(f"the covering linear program of row {i} failed: {result.message}")
        solution = np.where(result.x > _TINY, result.x, 0.0)
        delta[i, columns], bound[i] = solution[:-1], solution[-1]
    return delta, bound


def coverage(data: Transitions, nominal: np.ndarray, delta: np.ndarray, bound: np.ndarray) -> np.ndarray:
    """Per row, the fraction of the transitions whose residual the box and the bound hold."""
    residuals = np.abs(data.x_next - data.z @ nominal.T)
    reach = np.abs(data.z) @ delta.T + bound
    return np.mean(residuals <= reach * (1 + 1e-9) + 1e-12, axis=0)


def excess(data: Transitions, nominal: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """The residuals ``x+ - nominal z`` less what the box explains, per entry: ``sign(r) max(0, |r| - Delta |z|)``,
    shape (N, 6): the additive disturbance the transitions had beyond the box."""
    residuals = data.x_next - data.z @ nominal.T
    return np.sign(residuals) * np.maximum(0.0, np.abs(residuals) - np.abs(data.z) @ delta.T)


def _closed_loop(uncertainty: UncertaintySet) -> np.ndarray:
    """``A + B K``: the nominal model under the controller's LQR gain ``K`` (``default_weights``)."""
    gain, _ = discrete_lqr(uncertainty.A, uncertainty.B, *default_weights())
    return uncertainty.A + uncertainty.B @ gain


def recorded_margin(data: Transitions, uncertainty: UncertaintySet, delta: np.ndarray) -> float:
    """The largest horizontal distance (m) by which the recorded disturbances beyond the box (:func:`excess`), fed
    in their recorded order into the nominal closed loop ``e+ = (A + B K) e + w`` (``e = 0`` at each track's
    start), push it from where it would be without them."""
    closed, disturbance = _closed_loop(uncertainty), excess(data, uncertainty.nominal, delta)
    largest = 0.0
    for t in np.unique(data.track):
        error = np.zeros(closed.shape[0])
        for w in disturbance[data.track == t]:
            error = closed @ error + w
            largest = max(largest, float(np.hypot(error[0], error[1])))
    return largest


def zone_margin(uncertainty: UncertaintySet, bound: np.ndarray, tolerance: float = 1e-6, max_steps: int = 10_000) -> float:
    """The horizontal distance (m) an additive disturbance ``|w_j| <= bound_j`` at every step, the worst one each
    time, can push the nominal closed loop ``x+ = (A + B K) x + w`` (``K`` the controller's LQR gain): with
    ``Phi = A + B K``, per horizontal axis ``sum_i sum_j |Phi^i|_aj bound_j`` (the l1 norm of the impulse response)
    over the steps until ``Phi^i`` has decayed below ``tolerance``, then the length of the two axes' bounds."""
    bound = np.asarray(bound, dtype=float)
    if not np.any(bound):
        return 0.0
    closed = _closed_loop(uncertainty)
    power, total = np.eye(closed.shape[0]), np.zeros(2)
    for _ in range(max_steps):
        term = np.abs(power[:2]) @ bound
        total += term
        if np.abs(power).max() < tolerance:
            break
        power = closed @ power
    return float(np.hypot(*total))


def intrusion(
    scenarios: Sequence[Scenario], delta: np.ndarray, margin: float, episodes: int, max_steps: int, seed: int
) -> float:
    """How far (m) pursuers of the reference with the box ``delta`` and ``zone_margin=margin`` got inside the zones
    grown by ``margin`` at the deepest, over ``episodes`` episodes (seed ``seed + k``, as :func:`record` chooses maps
    and evaders; no excitation); 0 when they kept out (``margin`` minus the smallest distance to the true zones)."""
    closest = np.inf
    for k in range(episodes):
        scenario = scenarios[k % len(scenarios)].replace(uncertainty_delta=delta.tolist())
        env = pursuit_env.parallel_env(scenario, evader_policy=EVADERS[k % 2], max_steps=max_steps)
        controller = ReferencePursuers(env, zone_margin=margin)
        zones = ZoneMap(scenario.polygons, scenario.sensor_range)
        observations, _ = env.reset(seed=seed + k)
        controller.reset()
        while env.agents:
            observations, *_ = env.step(controller(observations))
            positions = env.unwrapped.ground_truth()["pursuer_states"][:, :2]
            closest = min(closest, float(zones.nearest_boundary(positions)[1].min()))
        env.close()
    return max(0.0, margin - closest)


def calibrate(
    scenarios: Sequence[Scenario], delta: np.ndarray, margin: float, episodes: int, max_steps: int, seed: int,
    rounds: int = 3,
) -> tuple[float, list[tuple[float, float]]]:  # fmt: skip
    """``(margin, rounds flown)``: grow ``margin`` by the deepest :func:`intrusion` until a round keeps out of the
    grown zones, at most ``rounds`` rounds (the margin after the last one is then one round short of checked)."""
    integer("rounds", rounds, low=1)
    history = []
    for _ in range(rounds):
        depth = intrusion(scenarios, delta, margin, episodes, max_steps, seed)
        history.append((margin, depth))
        if depth == 0:
            break
        margin += depth
    return margin, history


def identify(
    scenarios: Sequence[Scenario], episodes: int = 60, max_steps: int = 200, excitation: float = 0.1,
    level: float = 1.0, max_relative: float = 0.3, seed: int = 0, rounds: int = 3, safety_factor: float = 2.0,
) -> Identified:  # fmt: skip
    """Record, fit, cover and size the margin (module docstring) for the plant of ``scenarios`` (all alike in their
    plant and box fields)."""
    factor = number("safety_factor", safety_factor, low=1.0)
    # every size checked before the recording, which takes minutes, rather than where each is used
    integer("episodes", episodes, low=1)
    integer("max_steps", max_steps, low=1)
    number("excitation", excitation, low=0.0, high=1.0)
    number("level", level, low=0.0, high=1.0, low_open=True)
    number("max_relative", max_relative, low=0.0, high=1.0, high_open=True)
    integer("rounds", rounds, low=0)
    plants = {tuple(getattr(s, f) for f in (*PLANT_FIELDS, "uncertainty_delta", "dt", "g", "hover_thrust")) for s in scenarios}
    if len(plants) != 1:
        raise ValueError("scenarios must share the plant, the box, dt, g and hover_thrust: one plant is identified")
    data = record(scenarios, episodes, max_steps, excitation, seed)
    fitted, offset, residuals = fit(data)
    uncertainty = TeamSpec.from_scenario(scenarios[0]).uncertainty
    nominal = uncertainty.nominal
    delta, bound = cover(data, nominal, level, max_relative)
    start = recorded_margin(data, uncertainty, delta)
    margin, history = start, []
    if integer("rounds", rounds, low=0):
        margin, history = calibrate(scenarios, delta, start, episodes, max_steps, seed + episodes, rounds)
    return Identified(
        fitted, offset, nominal, delta, bound, factor * margin, margin, start, zone_margin(uncertainty, bound), tuple(history),
        coverage(data, nominal, delta, bound), np.sqrt(np.mean(residuals**2, axis=0)), len(data),
    )  # fmt: skip


def settings(result: Identified, scenario: Scenario, how: dict[str, Any]) -> Settings:
    """The settings file's content: the plant of ``scenario`` and the identified box, the margin, and the record."""
    plant = {name: _plain(getattr(scenario, name)) for name in PLANT_FIELDS}
    record_ = {
        **how,
        "transitions": result.transitions,
        "fitted_A": result.fitted[:, :6].tolist(),
        "fitted_B": result.fitted[:, 6:].tolist(),
        "fitted_offset": result.offset.tolist(),
        "residual_rms": result.residual_rms.tolist(),
        "disturbance_bound": result.bound.tolist(),
        "recorded_margin": result.recorded_margin,
        "calibrated_margin": result.calibrated_margin,
        "worst_case_margin": result.worst_case_margin,
        "calibration": [list(r) for r in result.calibration],
        "coverage": result.coverage.tolist(),
    }
    return Settings({**plant, "uncertainty_delta": result.delta.tolist()}, {"zone_margin": result.margin}, record_)


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, tuple) else value


def summary(result: Identified) -> str:
    """The result as text: the fit's deviation from the nominal model, the box, the bound, the margin."""
    rows = ("x", "y", "z", "vx", "vy", "vz")
    cols = (*rows, "dU", "roll", "pitch")
    header = "| row | fitted - nominal [A B] (largest) | offset | box entries (Delta) | bound w | covered | LS residual rms |"
    lines = [f"{result.transitions:,} transitions", "", header, "|---|---|---|---|---|---|---|"]
    for i, name in enumerate(rows):
        gap = result.fitted[i] - result.nominal[i]
        j = int(np.argmax(np.abs(gap)))
        entries = ", ".join(f"{cols[j]} {result.delta[i, j]:.3g}" for j in np.flatnonzero(result.delta[i])) or "none"
        lines.append(
            f"| {name} | {gap[j]:+.3g} at {cols[j]} | {result.offset[i]:+.3g} | {entries} | {result.bound[i]:.3g} | "
            f"{result.coverage[i]:.4f} | {result.residual_rms[i]:.3g} |"
        )
    lines += [
        "",
        f"zone margin: recorded disturbances {result.recorded_margin:.4f} m (the worst within the bound at every step: "
        f"{result.worst_case_margin:.4f} m)",
    ]
    for margin, depth in result.calibration:
        lines.append(
            f"calibration: with zone_margin {margin:.4f} m the deepest intrusion into the grown zones was {depth:.4f} m"
        )
    lines.append(
        f"zone margin: {result.margin:.4f} m (the calibrated {result.calibrated_margin:.4f} m times the safety factor)"
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> Settings:
    parser = argparse.ArgumentParser(
        prog="python -m baselines.identify", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenario", nargs="+", default=["paper"], help="scenario names or TOML paths (cycled)")
    parser.add_argument("--episodes", type=int, default=60)
    parser.add_argument("--max-steps", type=int, default=200)
    parser.add_argument("--excitation", type=float, default=0.1, help="uniform action excitation, in [0, 1]")
    parser.add_argument("--level", type=float, default=1.0, help="fraction of each row's residuals covered, in (0, 1]")
    parser.add_argument("--max-relative", type=float, default=0.3, help="largest Delta_ij / |nominal_ij|, in [0, 1)")
    parser.add_argument("--rounds", type=int, default=3, help="calibration rounds of the margin (0: none)")
    parser.add_argument("--safety-factor", type=float, default=2.0, help="times the calibrated margin, >= 1")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("identified.toml"))
    add_plant_arguments(parser)
    args = parser.parse_args(argv)
    try:
        scenarios = [load_scenario(name, **plant_overrides(args)) for name in args.scenario]
        result = identify(
            scenarios, args.episodes, args.max_steps, args.excitation, args.level, args.max_relative, args.seed,
            args.rounds, args.safety_factor,
        )  # fmt: skip
    except ValueError as exc:
        parser.error(str(exc))
    command = "python -m baselines.identify " + shlex.join(sys.argv[1:] if argv is None else argv)
    how = {
        "command": command, "scenarios": args.scenario, "episodes": args.episodes, "max_steps": args.max_steps,
        "excitation": args.excitation, "level": args.level, "max_relative": args.max_relative, "seed": args.seed,
        "rounds": args.rounds, "safety_factor": args.safety_factor,
    }  # fmt: skip
    written = settings(result, scenarios[0], how)
    print(summary(result))
    written.write(args.out, header=f"Identified by: {command}\nSee baselines/identify.py and baselines/settings.py.")
    print(f"\nwrote {args.out}")
    return written


if __name__ == "__main__":
    main()
