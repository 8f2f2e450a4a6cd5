"""Tests for the goal-aware coverage rule (``coverage="goal"``, ``reference_goal``): its times and weights, where its
targets go with goals, that it is the boundary rule without them, and the controller on a map with goals."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

import baselines
import pursuit_env
from baselines.boundary_coverage import boundary_lloyd
from baselines.coverage_rules import (
    BoundaryLloydCoverage,
    GoalCoverage,
    Hiding,
    WaitingRings,
    exit_weights,
    goal_times,
    make_coverage_rule,
)
from train.evaluate import evaluate

ESCAPE = pursuit_env.load_scenario("paper_escape")
LEFT, RIGHT = (ESCAPE.replace(evader_goals=(goal,)) for goal in ESCAPE.evader_goals)  # one exit each
POSITIONS = np.array([[-2.0, 1.5], [2.0, 1.5], [0.0, -1.8]])


def _waiting(scenario=ESCAPE):
    return WaitingRings.around(scenario.polygons, 0.17)


def _whole_zone(scenario=ESCAPE, entry=(0.0, -0.7)):
    """A hiding evader that entered at ``entry`` long enough ago to have reached the whole zone."""
    return Hiding(0, np.array(entry), 10.0, scenario.polygons[0])


# ------------------------------------------------------------------ times and weights


def test_goal_times_are_straight_line_distances_over_the_evader_speed():
    scenario = ESCAPE.replace(evader_goals=((2.0, 1.5, 0.3), *ESCAPE.evader_goals))
    points = np.array([[2.0, 1.0], [0.0, 0.0], [-2.4, 0.0], [1.0, -1.5]])
    regions = [shapely.Point(2.0, 1.5).buffer(0.3, quad_segs=256), *ESCAPE.goal_regions]
    expected = np.min([shapely.distance(r, shapely.points(points)) for r in regions], axis=0) / scenario.evader_speed
    times = goal_times(points, scenario)
    np.testing.assert_allclose(times, expected, atol=1e-4 / scenario.evader_speed)
    assert times[0] == pytest.approx(0.2 / scenario.evader_speed)  # the disc, exactly
    assert times[2] == 0.0  # inside the left exit
    assert np.all(np.isinf(goal_times(points, pursuit_env.load_scenario("paper"))))


def test_exit_weights_fall_with_the_time_to_a_goal_and_stay_finite():
    w = exit_weights(np.array([0.0, 0.05, 0.1, 1.0, 2.0]), dt=0.1)
    assert w[0] == w[1] == w[2] == pytest.approx(100.0)  # floored at one step
    assert w[3] == pytest.approx(1.0) and w[4] == pytest.approx(0.25)  # 1 / t^2
    for call, match in [
        (lambda: exit_weights(np.array([1.0]), dt=0.0), "dt must be > 0"),
        (lambda: exit_weights(np.array([-1.0]), dt=0.1), "times must have shape"),
        (lambda: exit_weights(np.ones((2, 2)), dt=0.1), "times must have shape"),
        (lambda: GoalCoverage(_waiting(), "paper_escape"), "scenario must be a Scenario or None, got str"),
        (lambda: GoalCoverage(_waiting(), ESCAPE, spacing=0.0), "spacing must be > 0"),
    ]:
        with pytest.raises(ValueError, match=match):
            call()


def test_the_weights_prefer_the_exits_near_a_goal():
    waiting = _waiting(RIGHT)
    rule = GoalCoverage(waiting, RIGHT)
    ring = waiting.rings[0]
    arcs = np.linspace(0.0, ring.length, 200, endpoint=False)
    points = shapely.get_coordinates(shapely.line_interpolate_point(ring, arcs))
    weights = rule.weights(0, arcs)
    assert np.all(weights > 0)
    east, west = points[:, 0] > 0.8, points[:, 0] < -0.8  # the sides facing the right exit and facing away
    assert weights[east].min() > 2 * weights[west].max()
    # the sooner the goal, the heavier: ranked against the ring points' own times, nearly reversed
    ranks = [np.argsort(np.argsort(values)) for values in (goal_times(points, RIGHT), weights)]
    assert np.corrcoef(*ranks)[0, 1] < -0.95


def test_weighted_lloyd_moves_a_generator_to_the_weighted_mean():
    ring = shapely.LinearRing([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)])  # arc 0..1 along the bottom edge
    arcs = np.array([0.2, 0.4])
    start = np.array([[0.3, 0.0]])
    plain, _ = boundary_lloyd(ring, arcs, start)
    weighted, _ = boundary_lloyd(ring, arcs, start, weights=np.array([1.0, 3.0]))
    np.testing.assert_allclose(plain, [[0.3, 0.0]], atol=1e-12)
    np.testing.assert_allclose(weighted, [[0.35, 0.0]], atol=1e-12)
    for bad in (np.array([1.0, 0.0]), np.array([1.0, np.nan]), np.ones(3)):
        with pytest.raises(ValueError, match="weights must be finite and > 0 with the shape of arcs"):
            boundary_lloyd(ring, arcs, start, weights=bad)


# ------------------------------------------------------------------ targets


@pytest.mark.parametrize("scenario", [LEFT, RIGHT], ids=["left", "right"])
def test_with_a_goal_on_one_side_the_targets_move_towards_it(scenario):
    waiting, hiding = _waiting(scenario), _whole_zone(scenario)
    uniform, _ = BoundaryLloydCoverage(waiting).targets(POSITIONS, hiding)
    goal, diagnostics = GoalCoverage(waiting, scenario).targets(POSITIONS, hiding)
    side = np.sign(scenario.evader_goals[0][0][0])  # -1: the left exit, +1: the right
    assert side * (goal[:, 0].mean() - uniform[:, 0].mean()) > 0.1
    assert np.allclose(shapely.distance(shapely.points(goal), waiting.rings[0]), 0.0, atol=1e-9)  # on the ring
    assert diagnostics["samples"].shape[1] == 2


def test_with_both_exits_the_targets_leave_the_far_sides():
    """``paper_escape``'s exits face the zone's west and east sides; the bottom and the inner corner are far."""
    waiting, hiding = _waiting(), _whole_zone()
    goal, _ = GoalCoverage(waiting, ESCAPE).targets(POSITIONS, hiding)
    uniform, _ = BoundaryLloydCoverage(waiting).targets(POSITIONS, hiding)
    assert np.abs(goal[:, 0]).mean() > np.abs(uniform[:, 0]).mean() + 0.1


@pytest.mark.parametrize("scenario", [pursuit_env.load_scenario("paper"), None], ids=["no goals", "no scenario"])
def test_without_goals_it_is_the_boundary_rule_bit_for_bit(scenario):
    waiting = _waiting(ESCAPE)
    goal, uniform = make_coverage_rule("goal", waiting, 3, scenario=scenario), make_coverage_rule("boundary", waiting, 3)
    assert isinstance(goal, GoalCoverage) and goal.weights(0, np.zeros(3)) is None
    entry = np.array(ESCAPE.polygons[0].exterior.interpolate(0.4).coords[0])
    for radius in (0.1, 0.3, 0.8, 3.0):  # a growing reachable set: the warm start is exercised too
        hiding = Hiding(0, entry, radius, ESCAPE.polygons[0].intersection(shapely.Point(entry).buffer(radius)))
        a, _ = goal.targets(POSITIONS, hiding)
        b, _ = uniform.targets(POSITIONS, hiding)
        assert a.tobytes() == b.tobytes()


# ------------------------------------------------------------------ the controller


def test_reference_goal_is_reference_lloyd_on_a_map_without_goals():
    env = pursuit_env.parallel_env("paper", evader_policy="hide", uncertainty="worst")
    runs = []
    for name in ("reference_goal", "reference_lloyd"):
        controller = baselines.make_pursuer_policy(name, pursuit_env.TeamSpec.from_scenario(env.unwrapped.scenario))
        obs, _ = env.reset(seed=2)
        controller.reset()
        actions, hidden = [], 0
        while env.agents and len(actions) < 90:
            step = controller(obs)
            actions.append(np.stack([step[a] for a in env.unwrapped.pursuers]))
            obs, _, _, _, info = env.step(step)
            hidden += not info["pursuer_0"]["evader_visible"]
        runs.append(np.array(actions))
    assert hidden > 10 and runs[0].tobytes() == runs[1].tobytes()


def test_reference_goal_keeps_out_of_the_zones_on_paper_escape():
    report, _ = evaluate("reference_goal", "hide_dash", "paper_escape", uncertainty="worst", seed=0, episodes=2, max_steps=150)
    assert report["aggregate"]["zone_violations"] == 0
    assert sum(e["hidden_steps"] for e in report["episodes"]) > 20  # the goal rule ran
    controller = baselines.make_pursuer_policy("reference_goal", "paper_escape")
    assert isinstance(controller.coverage, GoalCoverage) and controller.coverage.scenario is not None
    assert controller.lead == 2.0
