"""Small slices of the benchmark campaigns, so CI runs the same code the README's tables come from."""

import importlib.util
import json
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


def test_coverage_comparison_runs_in_pieces_through_its_cache(tmp_path):
    """Each job's episodes are kept in the cache; a second run reads them and runs only the missing ones."""
    module = _load("coverage_comparison")
    args = ["--episodes", "2", "--max-steps", "20", "--workers", "1", "--chunk", "1", "--evaders", "hide"]
    args += ["--policies", "reference", "uniform_perimeter", "--scenarios", "paper", "two_zones:1", "--cache", str(tmp_path)]
    first = module.main(args)
    files = sorted(tmp_path.glob("*.json"))
    assert len(files) == 2 * 2 + 2 * 1  # paper: 2 episodes per policy, two_zones: 1
    assert all(json.loads(f.read_text())["commit"] for f in files)
    files[0].unlink()
    second = module.main(args)
    untimed = lambda table: {k: {m: v for m, v in row.items() if "ms" not in m} for k, row in table.items()}  # noqa: E731
    assert untimed(second) == untimed(first) and len(list(tmp_path.glob("*.json"))) == len(files)
