"""Small slices of the benchmark campaigns, so CI runs the same code the README's tables come from."""

import importlib.util
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def _load(name):
    spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_safety_campaign_slice_has_no_zone_violations(capsys):
    totals = _load("safety").main(["--episodes", "6", "--max-steps", "60", "--workers", "1"])
    assert totals["episodes"] == 6 and totals["inside"] == 0 and totals["min_clearance"] > 0
    assert "| all | all | 6 | 0 |" in capsys.readouterr().out


def test_coverage_comparison_slice_runs_every_policy_safely(capsys):
    table = _load("coverage_comparison").main(["--episodes", "1", "--max-steps", "80", "--workers", "1", "--chunk", "1"])
    assert len(table) == 2 * len(_load("coverage_comparison").POLICIES)  # both evaders x every policy
    assert all(row["zone_violations"] == 0 for row in table.values())
    assert "| paper | hide | reference |" in capsys.readouterr().out
