"""The reference agent end to end on short episodes: safe, finite, in limits, blind to the ground truth."""

import dataclasses

import numpy as np
import pytest
import shapely

import baselines
import pursuit_env
from baselines import ReferencePursuers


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


class _Blindfold:
    """Make ground_truth() fail while the controller runs (it may only use observations)."""

    def __init__(self, env):
        self.env = env

    def __enter__(self):
        self.saved = self.env.unwrapped.ground_truth
        self.env.unwrapped.ground_truth = lambda: pytest.fail("controller read the ground truth")

    def __exit__(self, *exc):
        self.env.unwrapped.ground_truth = self.saved


@pytest.mark.parametrize("name", ["reference", "reference_lloyd", "reference_paper", "entry_hover", "uniform_perimeter"])
def test_coverage_variants_stay_out_of_zones_while_the_evader_hides(name):
    env = pursuit_env.parallel_env("paper", evader_policy="hide", uncertainty="worst")
    controller = baselines.make_pursuer_policy(name, env)
    obs, _ = env.reset(seed=1)
    controller.reset()
    hidden = 0
    for _ in range(150):
        with _Blindfold(env):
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
    assert not env.unwrapped.sim.zones.inside(d["dummy_evaders"]).any()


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
            boundary = controller.admissible[d["zone_index"]].exterior
            for t in d["targets"]:
                point = shapely.Point(t)
                assert boundary.distance(point) < 1e-9  # Proposition 1 on the clearance-dilated zone
                assert zone.distance(point) >= controller.planner.clearance
            if coverage == "area":
                assert sum(c.area for c in d["cells"]) == pytest.approx(d["region"].area, rel=1e-6)
            elif coverage == "boundary":  # the density: the ring's points next to the reachable part of the boundary
                team = baselines.common.read_team(env.unwrapped.team_spec, obs)
                radius = env.unwrapped.scenario.evader_speed * (team.time_since_seen + controller.lead) + controller.margin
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
    """The default rule starts every step from the zone's whole-boundary placement: the same entry and elapsed time
    give the same spots whatever came before (other pursuer positions change only who goes where), and once the
    whole boundary is reachable the spots are that placement."""
    env = pursuit_env.parallel_env("paper", evader_policy="hide")
    controller = ReferencePursuers(env)
    obs, _ = env.reset(seed=3)
    controller.reset()
    team = baselines.common.read_team(env.unwrapped.team_spec, obs)
    zone = env.unwrapped.scenario.polygons[0]
    entry = np.array(zone.exterior.interpolate(0.3 * zone.exterior.length).coords[0])
    placement = controller.placements[0]
    assert placement.tobytes() == controller.exit_covers[0].placement(3).tobytes()
    rng = np.random.default_rng(0)
    for elapsed in (0.0, 0.5, 2.0, 5.0, 30.0):
        answers = []
        for _ in range(3):  # shuffled pursuer positions and a previous call from elsewhere
            states = team.states.copy()
            states[:, :2] = rng.uniform(-2.0, 2.0, size=(3, 2))
            other = dataclasses.replace(team, states=states, evader=entry + 0.3, visible=False, time_since_seen=1.0)
            controller.hiding_targets(other, 0, zone)
            here = dataclasses.replace(team, states=states, evader=entry, visible=False, time_since_seen=elapsed)
            spots, _ = controller.hiding_targets(here, 0, zone)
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
            result, Q = tracker.previous[i], d["ellipses"][i]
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
    assert len(tracker.pool) <= tracker.pool_size
    controller.reset()
    assert len(tracker.pool) == 0 and tracker.reused == 0 and tracker.library_hits == 0  # nothing carries over


def test_bad_arguments():
    env = pursuit_env.parallel_env("paper")
    with pytest.raises(ValueError, match="resolve must be one of"):
        ReferencePursuers(env, resolve="sometimes")
    with pytest.raises(ValueError, match="max_backoffs"):
        ReferencePursuers(env, max_backoffs=-1)
    with pytest.raises(ValueError, match="pursuer policy must be one of"):
        baselines.make_pursuer_policy("telepathic", env)
    with pytest.raises(ValueError, match=r"coverage must be one of \['minimax', 'boundary', 'area'\], got 'volume'"):
        ReferencePursuers(env, coverage="volume")
    with pytest.raises(ValueError, match="lead must be"):
        ReferencePursuers(env, lead=-1.0)
    with pytest.raises(ValueError, match="lead must be"):
        ReferencePursuers(env, lead=True)
    with pytest.raises(ValueError, match="pool_size must be"):
        baselines.tracking.SafeTracker(env.unwrapped.scenario, env.unwrapped.pursuer_uncertainty, pool_size=-1)
    with pytest.raises(ValueError, match="lloyd_iterations must be"):
        ReferencePursuers(env, lloyd_iterations=0)
