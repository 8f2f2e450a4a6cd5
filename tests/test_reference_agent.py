"""The reference agent end to end on short episodes: safe, finite, in limits, blind to the ground truth."""

import numpy as np
import pytest
import shapely

import baselines
import pursuit_env
from baselines import ReferencePursuers
from baselines.coverage_rules import (
    COVERAGE_RULES,
    AreaCoverage,
    BoundaryLloydCoverage,
    CoverageRule,
    EntryHover,
    GoalCoverage,
    Hiding,
    MinimaxCoverage,
    UniformPerimeter,
    WaitingRings,
)
from baselines.nominal_mpc import NominalMPCTracker
from baselines.reference import LITERAL
from pursuit_env.team import TeamSpec


def _episode(env, controller, seed, steps):
    obs, _ = env.reset(seed=seed)
    controller.reset()
    violations, actions_seen = 0, []
    for _ in range(steps):
        if not env.agents:
            break
        actions = controller({a: obs[a] for a in env.unwrapped.pursuers})
        actions_seen.append(np.stack(list(actions.values())))
        obs, _, _, _, info = env.step(actions)
        violations += info["pursuer_0"]["pursuers_in_zones"]
    return violations, np.array(actions_seen)


@pytest.mark.parametrize(
    "name", ["reference", "reference_minimax", "reference_lloyd", "reference_goal", "entry_hover", "uniform_perimeter"]
)
def test_coverage_variants_stay_out_of_zones_while_the_evader_hides(name):
    env = pursuit_env.parallel_env("paper", evader_policy="hide", uncertainty="worst")
    controller = baselines.make_pursuer_policy(name, TeamSpec.from_scenario(env.unwrapped.scenario))  # no env inside
    obs, _ = env.reset(seed=1)
    controller.reset()
    hidden = 0
    for _ in range(150):
        actions = controller(obs)
        for a in actions.values():
            assert a.shape == (3,) and a.dtype == np.float32 and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1)
        obs, _, _, _, info = env.step(actions)
        assert info["pursuer_0"]["pursuers_in_zones"] == 0
        hidden += not info["pursuer_0"]["evader_visible"]
        if not env.agents:
            break
    assert hidden > 20  # the coverage stage really ran
    d = controller.diagnostics
    assert d["dummy_evaders"].shape == (3, 2) and len(d["ellipses"]) == 3
    assert not shapely.intersects_xy(env.unwrapped.scenario.polygons[0], *d["dummy_evaders"].T).any()


@pytest.mark.parametrize("coverage", ["minimax", "boundary", "area"])
def test_hiding_phase_targets_lie_on_the_admissible_boundary_and_cover_the_reachable_set(coverage):
    env = pursuit_env.parallel_env("paper", evader_policy="hide")
    controller = ReferencePursuers(env, coverage=coverage)
    obs, _ = env.reset(seed=1)
    controller.reset()
    checked = 0
    for _ in range(150):
        actions = controller(obs)
        d = controller.diagnostics
        if d.get("region") is not None:
            zone = env.unwrapped.scenario.polygons[d["zone_index"]]
            boundary = controller.coverage.waiting.admissible[d["zone_index"]].exterior
            for t in d["targets"]:
                point = shapely.Point(t)
                assert boundary.distance(point) < 1e-9  # Proposition 1 on the clearance-dilated zone
                assert zone.distance(point) >= controller.planner.clearance
            if coverage == "area":
                assert sum(c.area for c in d["cells"]) == pytest.approx(d["region"].area, rel=1e-6)
            elif coverage == "boundary":  # the density: the ring's points next to the reachable part of the boundary
                team = baselines.common.read_team(env.unwrapped.team_spec, obs)
                margin = controller.coverage.waiting.margin
                radius = env.unwrapped.scenario.evader_speed * (team.time_since_seen + controller.lead) + margin
                assert len(d["samples"]) and np.all(np.linalg.norm(d["samples"] - team.evader, axis=1) <= radius + 1e-9)
                assert np.allclose(shapely.distance(shapely.points(d["samples"]), boundary), 0.0, atol=1e-9)
            else:  # the exits covered: the reachable points of the zone's own boundary
                team = baselines.common.read_team(env.unwrapped.team_spec, obs)
                # (with none that near yet, the boundary point nearest the entry)
                radius = max(
                    env.unwrapped.scenario.evader_speed * (team.time_since_seen + controller.lead),
                    zone.exterior.distance(shapely.Point(team.evader)),
                )
                assert len(d["samples"]) and np.all(np.linalg.norm(d["samples"] - team.evader, axis=1) <= radius + 1e-9)
                assert np.allclose(shapely.distance(shapely.points(d["samples"]), zone.exterior), 0.0, atol=1e-9)
            checked += 1
        obs, *_ = env.step(actions)
        if not env.agents:
            break
    assert checked > 10


def test_minimax_spots_depend_on_the_entry_and_elapsed_time_only():
    """The minimax rule starts every step from the zone's whole-boundary placement: the same entry and elapsed time
    give the same spots whatever came before (other pursuer positions change only who goes where), and once the
    whole boundary is reachable the spots are that placement."""
    env = pursuit_env.parallel_env("paper", evader_policy="hide")
    controller = baselines.make_pursuer_policy("reference_minimax", env)
    rule = controller.coverage
    assert isinstance(rule, MinimaxCoverage)
    zone = env.unwrapped.scenario.polygons[0]
    speed = env.unwrapped.scenario.evader_speed
    entry = np.array(zone.exterior.interpolate(0.3 * zone.exterior.length).coords[0])
    placement = rule.placements[0]
    assert placement.tobytes() == rule.covers[0].placement(3).tobytes()
    rng = np.random.default_rng(0)
    for elapsed in (0.0, 0.5, 2.0, 5.0, 30.0):
        answers = []
        for _ in range(3):  # shuffled pursuer positions and a previous call from elsewhere
            positions = rng.uniform(-2.0, 2.0, size=(3, 2))
            rule.targets(positions, Hiding(0, entry + 0.3, speed * (1.0 + controller.lead), zone))
            spots, _ = rule.targets(positions, Hiding(0, entry, speed * (elapsed + controller.lead), zone))
            answers.append(np.sort(spots, axis=0))
        assert all(a.tobytes() == answers[0].tobytes() for a in answers)
    assert answers[0].tobytes() == np.sort(placement, axis=0).tobytes()  # 30 s: the whole boundary is reachable


def test_failed_solves_fall_back_safely_and_are_counted(monkeypatch):
    env = pursuit_env.parallel_env("paper", evader_policy="waypoints", uncertainty="time_varying")
    controller = ReferencePursuers(env, resolve="every_step")
    calls = {"n": 0}
    real = controller.rmpc._solve_problem

    def flaky(problem):  # every third solve fails like a crashed solver
        calls["n"] += 1
        if calls["n"] % 3 == 0:
            return "solver_error_injected"
        return real(problem)

    monkeypatch.setattr(controller.rmpc, "_solve_problem", flaky)
    violations, actions = _episode(env, controller, seed=2, steps=80)
    assert violations == 0
    assert np.all(np.isfinite(actions)) and np.all(np.abs(actions) <= 1)
    assert controller.fallback_count > 0
    assert sum(controller.fallbacks[k] for k in ("previous_gain", "backoff", "hover")) > 0


@pytest.mark.parametrize("library", [None, "default"])
def test_solver_that_always_fails_ends_in_hover_not_nan(monkeypatch, library):
    """Without the solution library every step ends in the braking fallback; with it, the stored (certified)
    gains carry the pursuers as long as one fits, and the rest still brake."""
    env = pursuit_env.parallel_env("paper", evader_policy="random")
    controller = ReferencePursuers(env, library=library)
    monkeypatch.setattr(controller.rmpc, "_solve_problem", lambda problem: "infeasible")
    violations, actions = _episode(env, controller, seed=0, steps=30)
    assert violations == 0 and np.all(np.isfinite(actions))
    hits = controller.tracker.library_hits
    if library is None:
        assert controller.fallbacks["hover"] == 30 * 3 and hits == 0
    else:
        assert hits > 0 and controller.fallbacks["hover"] < 30 * 3


def test_certified_reuse_solves_less_with_the_same_safety():
    env = pursuit_env.parallel_env("paper", evader_policy="waypoints")
    counts = {}
    for mode in ("every_step", "certified"):
        controller = ReferencePursuers(env, resolve=mode)
        violations, _ = _episode(env, controller, seed=3, steps=60)
        assert violations == 0
        counts[mode] = controller.solves
    assert counts["every_step"] >= 3 * 60 - 3
    assert counts["certified"] < counts["every_step"]


@pytest.mark.parametrize("library", [None, "default"])
def test_pooled_solutions_are_certified_for_the_state_they_are_used_at(library):
    """The shared pool (and the solution library) of the certified mode: every gain a pursuer flies with -- its
    own, a teammate's, a stored or a fresh one -- holds its certificate for that step's deviation and safety
    ellipse."""
    env = pursuit_env.parallel_env("paper", evader_policy="hide", uncertainty="worst")
    controller = ReferencePursuers(env, library=library)
    tracker = controller.tracker
    obs, _ = env.reset(seed=2)
    controller.reset()
    checked = 0
    for _ in range(200):
        states = baselines.common.read_team(env.unwrapped.team_spec, obs).states
        actions = controller(obs)
        d = controller.diagnostics
        for i in range(3):
            result, Q = tracker.solution_in_use(i), d["ellipses"][i]
            if result is None or Q is None or np.isnan(d["gamma"][i]):
                continue  # braking: no gain in use
            x = tracker._deviation(i, states[i], d["dummy_evaders"][i])
            # reused gains are checked to 1e-7 before use; a fresh solve holds to the solver's accuracy (Clarabel's
            # 1e-8 on the normalised problem, seen up to ~1.4e-6 relative here once scaled back)
            assert controller.rmpc.certificate_holds(x, Q, result, tol=1e-5)
            checked += 1
        obs, _, _, _, info = env.step(actions)
        assert info["pursuer_0"]["pursuers_in_zones"] == 0
        if not env.agents:
            break
    assert checked > 300
    assert tracker.reused > 0 if library is None else tracker.library_hits > 0  # teammates' / stored solutions were taken
    assert tracker.pool_count <= tracker.pool_size
    controller.reset()
    assert tracker.pool_count == 0 and tracker.reused == 0 and tracker.library_hits == 0  # nothing carries over


def test_bad_arguments():
    env = pursuit_env.parallel_env("paper")
    with pytest.raises(ValueError, match="resolve must be one of"):
        ReferencePursuers(env, resolve="sometimes")
    with pytest.raises(ValueError, match="max_backoffs"):
        ReferencePursuers(env, max_backoffs=-1)
    with pytest.raises(ValueError, match="pursuer policy must be one of"):
        baselines.make_pursuer_policy("telepathic", env)
    rules = r"\['minimax', 'boundary', 'goal', 'area', 'entry_hover', 'uniform_perimeter'\]"
    with pytest.raises(ValueError, match=rf"coverage must be one of {rules}, got 'volume'"):
        ReferencePursuers(env, coverage="volume")
    with pytest.raises(ValueError, match="lead must be"):
        ReferencePursuers(env, lead=-1.0)
    with pytest.raises(ValueError, match="lead must be"):
        ReferencePursuers(env, lead=True)
    with pytest.raises(ValueError, match="pool_size must be"):
        baselines.tracking.SafeTracker(env.unwrapped.scenario, env.unwrapped.pursuer_uncertainty, pool_size=-1)
    with pytest.raises(ValueError, match="lloyd_iterations must be"):
        ReferencePursuers(env, lloyd_iterations=0)


# ------------------------------------------------------------------ coverage rules are strategy objects

VARIANTS = {  # registered name -> (rule class, lead)
    "reference": (AreaCoverage, 0.0),
    "reference_literal": (AreaCoverage, 0.0),
    "reference_minimax": (MinimaxCoverage, 2.0),
    "reference_lloyd": (BoundaryLloydCoverage, 2.0),
    "reference_goal": (GoalCoverage, 2.0),
    "entry_hover": (EntryHover, 2.0),
    "uniform_perimeter": (UniformPerimeter, 2.0),
    "nominal_mpc": (AreaCoverage, 0.0),
}


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_registered_variants_are_the_reference_with_another_rule(name):
    controller = baselines.make_pursuer_policy(name, "paper")
    rule, lead = VARIANTS[name]
    assert isinstance(controller, ReferencePursuers) and type(controller.coverage) is rule
    assert controller.lead == lead and controller.coverage.name in COVERAGE_RULES


class _Spy(CoverageRule):
    """Every pursuer to its own position; counts the calls."""

    name = "spy"

    def __init__(self):
        self.resets = self.calls = 0

    def reset(self):
        self.resets += 1

    def targets(self, positions, hiding):
        self.calls += 1
        assert hiding.region.area > 0 and hiding.radius > 0
        return positions.copy(), {"cells": [], "centroids": None}


def test_a_rule_object_is_used_as_given_and_reset_with_the_controller():
    spy = _Spy()
    with pytest.raises(ValueError, match="shape a rule built by name; a rule object has its own"):
        ReferencePursuers("paper", coverage=spy, lloyd_iterations=3)  # would be ignored: refused
    controller = ReferencePursuers("paper", coverage=spy)
    assert controller.coverage is spy and spy.resets == 1
    env = pursuit_env.parallel_env("paper", evader_policy="hide")
    obs, _ = env.reset(seed=5)
    controller.reset()
    assert spy.resets == 2
    hidden = steps = 0
    while steps < 80 and env.agents:
        hidden += not baselines.common.read_team(controller.spec, obs).visible
        obs, *_ = env.step(controller(obs))
        steps += 1
    assert hidden > 0 and spy.calls == hidden  # called at every hiding step, and only then
    assert spy.resets == 2 + steps - hidden  # and reset at every step the evader was in sight


def _hiding(zone, fraction, radius):
    """The evader hiding in zone 0 after entering at ``fraction`` of its exterior, ``radius`` metres ahead."""
    entry = np.array(zone.exterior.interpolate(fraction * zone.exterior.length).coords[0])
    return Hiding(0, entry, radius, zone.intersection(shapely.Point(entry).buffer(radius)))


def test_warm_started_rules_forget_the_last_hiding_phase_in_reset():
    spec = pursuit_env.TeamSpec.from_scenario("paper")
    zone = spec.zones[0]
    waiting = WaitingRings.around(spec.zones, 0.17)
    positions = np.array([[-2.0, 1.5], [2.0, 1.5], [0.0, -1.8]])
    for rule in (AreaCoverage(waiting), BoundaryLloydCoverage(waiting, lloyd_iterations=3)):
        first, _ = rule.targets(positions, _hiding(zone, 0.1, 0.6))
        warm, _ = rule.targets(positions, _hiding(zone, 0.1, 0.6))  # warm-started from the first answer
        assert rule.generators is not None
        rule.targets(positions[::-1] * 0.5, _hiding(zone, 0.6, 1.5))  # another hiding phase
        rule.reset()
        assert rule.generators is None
        again, _ = rule.targets(positions, _hiding(zone, 0.1, 0.6))
        assert first.tobytes() == again.tobytes()
        assert np.allclose(shapely.distance(shapely.points(again), waiting.rings[0]), 0.0, atol=1e-9)


# ------------------------------------------------------------------ no controller carries anything across episodes

HISTORY_STEPS = 80  # seed 5's evader hides from step 70 on, so the coverage rules run too


def _episode_actions(controller, seed):
    env = pursuit_env.parallel_env("paper", evader_policy="hide")
    obs, _ = env.reset(seed=seed)
    controller.reset()
    actions, hidden = [], 0
    for _ in range(HISTORY_STEPS):
        if not env.agents:
            break
        step = controller(obs)
        actions.append(np.stack([step[a] for a in env.unwrapped.pursuers]))
        obs, _, _, _, info = env.step(step)
        hidden += not info["pursuer_0"]["evader_visible"]
    return np.array(actions), hidden


@pytest.mark.parametrize("name", sorted(baselines.PURSUER_POLICIES))
def test_every_controller_is_history_free(name):
    """Seed 5 after seed 3 in one controller acts as seed 5 alone in a fresh one, bit for bit.  (With OSQP's warm
    start kept across calls, nominal_mpc's actions differed from the first step of seed 5 on, by about 1e-14.)"""
    alone, hidden = _episode_actions(baselines.make_pursuer_policy(name, "paper"), 5)
    controller = baselines.make_pursuer_policy(name, "paper")
    _episode_actions(controller, 3)
    after, _ = _episode_actions(controller, 5)
    assert hidden >= 5  # the hiding phase was reached
    assert alone.shape == (HISTORY_STEPS, 3, 3) and alone.tobytes() == after.tobytes()


def test_nominal_mpc_solves_depend_on_their_data_only():
    """OSQP adapts its step size during a solve and keeps it for the next: after solves that moved it, the tracker
    gives a state the inputs a fresh tracker gives, bit for bit."""
    spec = pursuit_env.TeamSpec.from_scenario("paper")
    used, fresh = (NominalMPCTracker(spec.scenario, spec.uncertainty) for _ in range(2))
    corners = np.array([[-2.2, 1.7], [2.2, -1.7], [-2.2, -1.7]])  # far from the zone, far from the targets
    targets = np.array([[2.2, 1.7], [-2.2, 1.7], [2.2, -1.7]])
    rng = np.random.default_rng(0)
    for _ in range(10):  # fast pursuers: saturated inputs, solves long enough for OSQP to adapt its step size
        used.track(np.column_stack([corners, spec.altitudes, rng.normal(0, 2.0, (3, 3))]), targets)
    probe = np.column_stack([corners, spec.altitudes, rng.normal(0, 2.0, (3, 3))])
    assert used.track(probe, targets).tobytes() == fresh.track(probe, targets).tobytes()


@pytest.mark.parametrize("name", ["reference", "reference_minimax"])
def test_the_overlay_draws_the_hiding_phase(name):
    """``draw(ax)`` on a rendered frame while the evader hides: the rule's cells or covered points, its targets."""
    env = pursuit_env.parallel_env("paper", render_mode="rgb_array", evader_policy="hide")
    controller = baselines.make_pursuer_policy(name, env)
    env.unwrapped.set_overlay(controller.draw)
    obs, _ = env.reset(seed=5)
    controller.reset()
    for _ in range(100):  # seed 5's evader hides from step 70 on
        obs, *_ = env.step(controller(obs))
        if controller.diagnostics.get("region") is not None:
            break
    d = controller.diagnostics
    assert d.get("region") is not None
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3
    assert (len(d["cells"]) == 3) if name == "reference" else (len(d["samples"]) > 0)


# ------------------------------------------------------------------ the paper's controller and its deviations


def test_reference_literal_sets_every_switch_to_the_papers_choice():
    literal = baselines.make_pursuer_policy("reference_literal", "paper")
    assert set(LITERAL) == {"coverage", "lead", "resolve", "library", "keep_ellipse", "detour", "waiting_ring", "limit_inputs"}
    assert type(literal.coverage) is AreaCoverage and literal.lead == 0.0  # Algorithm 2 on R_j(t)
    assert literal.coverage.waiting.margin == 0.0 and literal.coverage.waiting.admissible == tuple(literal.zones)  # (5)
    assert not literal.waiting_ring
    tracker = literal.tracker
    assert tracker.resolve == "every_step" and tracker.library is None and not tracker.keep_ellipse
    assert not literal.planner.detour  # the literal Procedure 1
    assert literal.rmpc.input_limits is None and not tracker.limit_inputs  # Theorem 1 + Proposition 2 alone


def test_the_reference_is_the_papers_strategy_with_the_engineering_choices_on():
    reference = baselines.make_pursuer_policy("reference", "paper")
    assert type(reference.coverage) is AreaCoverage and reference.lead == 0.0
    assert reference.coverage.waiting.margin > 0 and reference.waiting_ring
    tracker = reference.tracker
    assert tracker.resolve == "certified" and tracker.library is not None and tracker.keep_ellipse
    assert reference.planner.detour and reference.rmpc.input_limits is not None
    minimax = baselines.make_pursuer_policy("reference_minimax", "paper")
    assert type(minimax.coverage) is MinimaxCoverage and minimax.lead == 2.0


def test_reference_literal_solves_every_step_and_stays_out_of_zones():
    env = pursuit_env.parallel_env("paper", evader_policy="hide", uncertainty="worst", max_steps=40)
    literal = baselines.make_pursuer_policy("reference_literal", env)
    obs, _ = env.reset(seed=2)
    literal.reset()
    steps = 0
    while env.agents:
        obs, _, _, _, info = env.step(literal(obs))
        steps += 1
        assert info["pursuer_0"]["pursuers_in_zones"] == 0
    assert literal.solves >= 3 * steps  # a solve per pursuer and step (back-offs add more)
    assert literal.tracker.reused == literal.tracker.library_hits == 0 and literal.tracker.pool_count == 0
