"""Identification (``baselines.identify``), the settings file (``baselines.settings``) and the zone margin of the
controller: the nominal model comes back from the linear plant, the box and bound hold what they claim, and the
command lines take the settings."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import pursuit_env
from baselines import ReferencePursuers, identify
from baselines.settings import Settings
from pursuit_env.dynamics import UncertaintySet, quadrotor_model
from pursuit_env.team import TeamSpec
from train import evaluate

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def test_identification_recovers_the_nominal_model_on_the_linear_plant():
    scenario = pursuit_env.load_scenario("paper", uncertainty="nominal")
    result = identify.identify([scenario], episodes=1, max_steps=20)
    A, B = quadrotor_model(scenario.dt, scenario.g, scenario.hover_thrust)
    np.testing.assert_allclose(result.fitted, np.hstack([A, B]), rtol=0, atol=1e-9)
    np.testing.assert_allclose(result.offset, 0.0, atol=1e-9)
    assert not result.delta.any() and result.bound.max() < 1e-9 and result.margin < 1e-9
    assert result.transitions == 20 * 3  # three pursuers, 20 steps (the hiding evader is not caught so soon)


def _synthetic(rng, delta, bound, n=3000):
    """Transitions of a time-varying model drawn inside the box ``delta`` around eq. (6), plus a uniform
    disturbance within ``bound``: what the box and bound must hold."""
    A, B = quadrotor_model(0.1)
    nominal = np.hstack([A, B])
    z = rng.uniform(-1, 1, (n, 9)) * np.r_[1, 1, 0.2, 0.5, 0.5, 0.2, 0.3, 0.3, 0.3]
    models = nominal + rng.uniform(-1, 1, (n, 6, 9)) * delta
    x_next = np.einsum("kij,kj->ki", models, z) + rng.uniform(-1, 1, (n, 6)) * bound
    return identify.Transitions(z, x_next, np.repeat(np.arange(3), n // 3)), nominal


def test_the_box_and_bound_hold_every_residual_and_no_more_than_the_truth_needs():
    rng = np.random.default_rng(0)
    true_delta = np.zeros((6, 9))
    true_delta[3, 8], true_delta[4, 7], true_delta[5, 6] = 0.1, 0.1, 0.05  # 10 % of B's entries, 5 % of thrust
    true_bound = np.r_[0, 0, 0, 0.01, 0.01, 0.005]
    data, nominal = _synthetic(rng, true_delta, true_bound)
    delta, bound = identify.cover(data, nominal)
    assert np.all(identify.coverage(data, nominal, delta, bound) == 1.0)
    # the band it found is, on average, no wider than the true one (which also holds every residual)
    true_width = np.abs(data.z) @ true_delta.T + true_bound
    assert np.all((np.abs(data.z) @ delta.T + bound).mean(axis=0) <= true_width.mean(axis=0) + 1e-12)
    assert not delta[:3].any() and not delta[:, :3].any()  # no uncertainty where there is none, nor on positions
    # a lower level leaves out the largest residuals: the stated fraction of each row is held
    delta, bound = identify.cover(data, nominal, level=0.9)
    assert np.all(identify.coverage(data, nominal, delta, bound)[3:] >= 0.9)
    with pytest.raises(ValueError, match="level"):
        identify.cover(data, nominal, level=0.0)
    with pytest.raises(ValueError, match="max_relative"):
        identify.cover(data, nominal, max_relative=1.0)


def test_the_margins_grow_with_the_disturbance_and_vanish_without_it():
    A, B = quadrotor_model(0.1)
    box = UncertaintySet(A, B, np.zeros((6, 9)))
    small, large = (identify.zone_margin(box, np.r_[0, 0, 0, w, w, 0]) for w in (0.01, 0.02))
    assert identify.zone_margin(box, np.zeros(6)) == 0.0 and 0 < small and large == pytest.approx(2 * small)
    rng = np.random.default_rng(1)
    data, nominal = _synthetic(rng, np.zeros((6, 9)), np.r_[0, 0, 0, 0.01, 0.01, 0.0], n=600)
    recorded = identify.recorded_margin(data, box, np.zeros((6, 9)))
    assert 0 < recorded <= small  # what the recorded disturbances did is within what the worst one could do


def test_settings_round_trip_and_reject_what_they_may_not_set(tmp_path):
    delta = np.zeros((6, 9))
    delta[3, 8] = 0.2
    settings = Settings({"dynamics": "nonlinear", "wind_mean": [1.0, 0.0, 0.0], "uncertainty_delta": delta.tolist()},
                        {"zone_margin": 0.05}, {"note": "a test", "fitted": [[1.0, 2.0]]})  # fmt: skip
    path = settings.write(tmp_path / "s.toml", header="written by a test")
    loaded = Settings.load(path)
    assert loaded == settings and loaded.plant == {"dynamics": "nonlinear", "wind_mean": [1.0, 0.0, 0.0]}
    scenario = loaded.apply("two_zones")
    assert scenario.dynamics == "nonlinear" and scenario.zones == pursuit_env.load_scenario("two_zones").zones
    with pytest.raises(ValueError, match="may set only"):
        Settings({"zones": []})
    with pytest.raises(ValueError, match="may set only"):
        Settings({}, {"r_min": 0.2})
    with pytest.raises(ValueError, match="zone_margin must be >= 0"):
        Settings({}, {"zone_margin": -0.1})
    with pytest.raises(ValueError, match="attitude_lag"):
        Settings({"dynamics": "nonlinear", "attitude_lag": -1.0})
    (tmp_path / "bad.toml").write_text("[scenario]\ndynamics = \n")
    with pytest.raises(ValueError, match="not valid TOML"):
        Settings.load(tmp_path / "bad.toml")
    (tmp_path / "extra.toml").write_text("[plant]\n")
    with pytest.raises(ValueError, match="unknown table"):
        Settings.load(tmp_path / "extra.toml")
    with pytest.raises(ValueError, match="does not exist"):
        Settings.load(tmp_path / "missing.toml")


def test_the_zone_margin_grows_the_zones_the_controller_plans_with():
    spec = TeamSpec.from_scenario("two_zones")
    controller = ReferencePursuers(spec, zone_margin=0.1)
    for true, grown in zip(spec.zones, controller.zones, strict=True):
        assert grown.contains(true) and grown.buffer(1e-9).contains(true.buffer(0.1, quad_segs=32))
        assert grown.area < true.buffer(0.1 * 2**0.5 + 1e-9, join_style="mitre").area + 1e-9
    assert [z.area for z in controller.planner.space.zones] == [z.area for z in controller.zones]
    assert ReferencePursuers(spec).zones == list(spec.zones)
    with pytest.raises(ValueError, match="zone_margin must be >= 0"):
        ReferencePursuers(spec, zone_margin=-0.1)


def test_a_pursuer_found_inside_the_grown_zones_brakes_back_out_of_them():
    """A plant outside the model can push a pursuer past the margin, where Algorithm 1 has no plan: the brake then
    flies it to the nearest point RETREAT_CLEARANCE outside the grown zones (braking in place, the wind would carry
    it on into the true zone); outside them it brakes where it is, as before."""
    from shapely.geometry import Point

    from baselines.tracking import RETREAT_CLEARANCE

    spec = TeamSpec.from_scenario("two_zones")
    controller = ReferencePursuers(spec, zone_margin=0.1)
    tracker, true, grown = controller.tracker, spec.zones[0], controller.zones[0]
    edge = np.asarray(true.exterior.interpolate(0.3).coords[0])
    outward = edge - np.asarray(true.centroid.coords[0])
    band = edge + 0.04 * outward / np.linalg.norm(outward)  # past the true edge, within the margin
    assert not true.contains(Point(band)) and grown.contains(Point(band))
    anchor = tracker.hover_point(band)
    assert not grown.contains(Point(anchor)) and grown.exterior.distance(Point(anchor)) == pytest.approx(RETREAT_CLEARANCE)
    far = band + 3.0 * outward / np.linalg.norm(outward)
    assert controller.tracker.zones.nearest_boundary(far)[1] > 0 and np.array_equal(tracker.hover_point(far), far)
    state = np.r_[band, spec.altitudes[0], 0.0, 0.0, 0.0]
    u = tracker._hover(0, state)
    push = (spec.uncertainty.B @ u)[3:5]  # the velocity change the nominal model gives the brake's inputs
    assert push @ (anchor - band) > 0.5 * np.linalg.norm(push) * np.linalg.norm(anchor - band)  # out of the zone
    assert np.array_equal(tracker._hover(0, np.r_[far, spec.altitudes[0], 0.0, 0.0, 0.0]), np.zeros(3))  # at rest


@pytest.fixture(scope="module")
def settings_file(tmp_path_factory):
    delta = np.zeros((6, 9))
    delta[3, 3], delta[3, 8], delta[4, 4], delta[4, 7] = 0.02, 0.2, 0.02, 0.2
    settings = Settings({"dynamics": "nonlinear", "wind_mean": [0.5, 0.0, 0.0], "uncertainty_delta": delta.tolist()},
                        {"zone_margin": 0.05})  # fmt: skip
    return settings.write(tmp_path_factory.mktemp("settings") / "identified.toml")


def test_pursuit_eval_flies_the_nonlinear_plant_with_the_settings(settings_file, capsys):
    report = evaluate.cli(["--episodes", "1", "--max-steps", "30", "--plot", "", "--no-progress", "--evader", "hide",
                           "--settings", str(settings_file)])  # fmt: skip
    assert report["config"]["dynamics"] == "nonlinear" and "nonlinear plant, settings" in capsys.readouterr().out
    plain = evaluate.cli(["--episodes", "1", "--max-steps", "30", "--plot", "", "--no-progress", "--dynamics", "nonlinear",
                          "--wind-gust", "0.3"])  # fmt: skip
    assert plain["config"]["dynamics"] == "nonlinear" and plain["config"]["settings"] is None
    for argv, message in (
        (["--settings", str(settings_file), "--wind-mean", "1", "0", "0"], "identified on another plant"),
        (["--settings", str(settings_file), "--pursuers", "greedy"], "apply to the reference and its variants"),
        (["--dynamics", "rigid"], "invalid choice"),
        (["--wind-gust", "0.3"], "nonlinear plant only"),
    ):
        with pytest.raises(SystemExit):
            evaluate.cli([*argv, "--episodes", "1", "--plot", "", "--no-progress"])
        assert message in capsys.readouterr().err


def test_the_safety_campaign_runs_the_default_and_the_identified_box_on_the_nonlinear_plant(settings_file, capsys):
    spec = importlib.util.spec_from_file_location("benchmarks_safety", BENCHMARKS / "safety.py")
    safety = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(safety)
    totals = safety.main(["--episodes", "2", "--max-steps", "20", "--workers", "1", "--settings", str(settings_file)])
    out = capsys.readouterr().out
    assert "### default box" in out and "### identified: identified.toml (zone_margin 0.050 m)" in out
    assert "| nonlinear | hide | 2 |" in out and totals["episodes"] == 2
    assert safety._stem({"settings": [settings_file]}) == "safety_nonlinear" and safety._stem({}) == "safety"
    with pytest.raises(ValueError, match="identified on another plant"):
        safety.run(1, 5, 1, settings=[settings_file], dynamics="linear")


def test_the_command_line_writes_settings_that_load_and_rejects_bad_arguments(tmp_path, capsys):
    out = tmp_path / "linear.toml"
    written = identify.main(["--scenario", "paper", "--episodes", "1", "--max-steps", "20", "--out", str(out)])
    assert Settings.load(out) == written and written.scenario["dynamics"] == "linear"
    assert "zone margin:" in capsys.readouterr().out and written.controller["zone_margin"] >= 0
    bad = ((["--level", "0"], "level"), (["--episodes", "0"], "episodes"), (["--safety-factor", "0.5"], "safety_factor"))
    for argv, message in (*bad, (["--scenario", "nowhere"], "")):
        with pytest.raises(SystemExit):
            identify.main([*argv, "--out", str(tmp_path / "x.toml")])
        assert message in capsys.readouterr().err


def test_calibration_grows_the_margin_by_the_deepest_intrusion_until_a_round_keeps_out(monkeypatch):
    depths = iter([0.05, 0.02, 0.0])
    flown = []

    def fake(scenarios, delta, margin, episodes, max_steps, seed):
        flown.append(margin)
        return next(depths)

    monkeypatch.setattr(identify, "intrusion", fake)
    margin, history = identify.calibrate([], np.zeros((6, 9)), 0.1, 1, 1, 0, rounds=5)
    assert margin == pytest.approx(0.17) and flown == pytest.approx([0.1, 0.15, 0.17])
    assert [d for _, d in history] == [0.05, 0.02, 0.0]
    depths = iter([0.05, 0.05])
    margin, history = identify.calibrate([], np.zeros((6, 9)), 0.1, 1, 1, 0, rounds=2)
    assert margin == pytest.approx(0.2) and len(history) == 2  # the last growth is not flown
    with pytest.raises(ValueError, match="rounds"):
        identify.calibrate([], np.zeros((6, 9)), 0.1, 1, 1, 0, rounds=0)


def test_flights_that_keep_out_of_the_zones_have_no_intrusion():
    scenario = pursuit_env.load_scenario("paper", uncertainty="nominal")
    assert identify.intrusion([scenario], np.zeros((6, 9)), 0.0, 1, 5, 0) == 0.0
