"""Every script in ``benchmarks/`` runs at its ``--smoke`` size and writes its stamped results file, so none can rot.

The scripts are found by a glob, so a new one is covered without being listed here.  Each runs in a subprocess of
this interpreter from the repository root, with the root first on ``PYTHONPATH`` (so that it imports this checkout,
not another install of the packages), and writes to a temporary folder: the committed ``benchmarks/results/`` is
never touched.  ``anchors.py`` needs the ``bench`` extra (MPE2, VMAS), which the test command installs.
"""

import argparse
import importlib.util
import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BENCHMARKS = ROOT / "benchmarks"
# the scripts (a module a script imports, such as report.py, has no __main__ block)
SCRIPTS = sorted(path for path in BENCHMARKS.glob("*.py") if 'if __name__ == "__main__":' in path.read_text())
STAMP = {
    "date (UTC)": r"\d{4}-\d\d-\d\d \d\d:\d\d",
    "commit": r"[0-9a-f]{7,40}(\+dirty)?|unknown",
    "cores": r"\d+ \(os\.cpu_count\(\)\)(, \d+ usable \(os\.sched_getaffinity\))?",
    "versions": r"Python \d+\.\d+\.\d+\S*, numpy \d+\.\d+\S*",
    "platform": r".+",
    "cpu check": r"\d+\.\d\d s for a fixed loop in one process; \d+ at once: \d+\.\dx one process's throughput",
    "command": r"`.+`",
    "wall time": r"\d+ s",
}


def _load(name):
    spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", BENCHMARKS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def _stamp(text):
    """The ``- key: value`` lines of a results file, as a dict."""
    return dict(re.findall(r"^- ([^:\n]+): (.*)$", text, flags=re.MULTILINE))


def test_the_glob_finds_the_scripts():
    assert {"anchors", "env_step", "rmpc", "training"} <= {path.stem for path in SCRIPTS}


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda path: path.stem)
def test_script_runs_at_smoke_size_and_writes_its_stamped_results(script, tmp_path):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    env["MPLBACKEND"] = "Agg"
    relative = script.relative_to(ROOT).as_posix()
    done = subprocess.run(
        [sys.executable, relative, "--smoke", "--results-dir", str(tmp_path)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, f"{relative} --smoke failed:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    written = sorted(path.name for path in tmp_path.iterdir())
    figures = [name for name in written if name != f"{script.stem}.md"]
    assert f"{script.stem}.md" in written and all(re.fullmatch(rf"{script.stem}_\w+\.png", name) for name in figures)
    text = (tmp_path / f"{script.stem}.md").read_text()
    assert text.startswith(f"# {script.stem}\n")
    stamp = _stamp(text)
    for key, pattern in STAMP.items():
        assert re.fullmatch(pattern, stamp.get(key, "")), f"{key}: {stamp.get(key)!r}"
    assert stamp["command"].endswith(f" {relative} --smoke --results-dir {tmp_path}`")
    table = [line for line in done.stdout.splitlines() if line.startswith("|")]
    assert any(set(line) <= set("|-") for line in table), "no markdown table printed"
    assert all(line in text.splitlines() for line in table), "the results file lacks lines that the script printed"
    CHECKS.get(script.stem, lambda text, figures: None)(text, figures)


def _check_adversary(text, figures):
    """The adversary's smoke run: the learning curves, the escape table with its intervals, the pursuers' table, the
    two verdicts and the three figures it links."""
    rate = r"\d\.\d{3} \[\d\.\d\d, \d\.\d\d\]"
    assert "| 0 | clone (before PPO) |" in text
    assert re.search(r"^\| [\d,]+ \| vs reference \| \d\.\d{3} \| \d\.\d{3} \|", text, flags=re.MULTILINE)
    assert re.search(rf"^\| learned evader \| {rate} \| {rate} \| {rate} \|$", text, flags=re.MULTILINE)
    assert re.search(rf"^\| hide_dash \| {rate} \| {rate} \| {rate} \|$", text, flags=re.MULTILINE)
    assert re.search(r"the learned evader escapes \d\.\d{3}, the best scripted evader \(`hide_dash`\) \d\.\d{3}", text)
    assert re.search(r"Paired on the same seeds: .* difference [+-]\d\.\d{3} ± \d\.\d{3} \(95 %\)", text)
    header = "| evader | untrained | learned vs hide_dash | after the round | `greedy` | `reference` |"
    assert header in text and re.search(rf"^\| learned evader( \| {rate}; \d+){{5}} \|$", text, flags=re.MULTILINE)
    assert re.search(r"escapes than `greedy` and the untrained policy; pursuer-steps in zones .*: 0\.", text)
    linked = re.findall(r"!\[[^]]*\]\((adversary_\w+\.png)\)", text)
    names = ["adversary_escapes.png", "adversary_evader_curve.png", "adversary_pursuer_curve.png"]
    assert sorted(linked) == sorted(figures) == names


def test_the_adversary_pairs_two_evaders_seed_by_seed():
    adversary = _load("adversary")
    outcomes = lambda kinds: [{"seed": k, "outcome": o} for k, o in enumerate(kinds)]  # noqa: E731
    a = outcomes(["escaped", "escaped", "captured", "escaped", "held"])
    b = outcomes(["escaped", "captured", "escaped", "captured", "held"])
    only_a, only_b, difference, half = adversary.paired_difference(a, b)
    assert (only_a, only_b) == (2, 1) and difference == pytest.approx(0.2)
    assert half == pytest.approx(1.96 * math.sqrt(3 - 5 * 0.2**2) / 5)
    assert adversary.paired_difference(a, a)[2:] == (0.0, 0.0)  # the same episodes: no difference, no doubt
    with pytest.raises(ValueError, match="same seeds"):
        adversary.paired_difference(a, b[::-1])


def test_a_trained_side_is_read_back_only_with_the_same_sizes_and_models(tmp_path):
    from train.curriculum import Probe

    training = _load("adversary_training")
    folder = tmp_path / "evader"
    (folder / "probes").mkdir(parents=True)
    for name in ("untrained.zip", "model.zip", "best_0.zip", "probes/0.zip", "probes/1.zip"):
        (folder / name).write_bytes(b"model")
    probes = [
        Probe(0, -1, 0.25, 0.5, 0.0, str(folder / "probes/0.zip")),
        Probe(64, 0, 0.5, 0.25, 1.5, str(folder / "probes/1.zip")),
    ]
    result = {"untrained": str(folder / "untrained.zip"), "model": str(folder / "model.zip"), "probes": probes,
              "best": [Probe(64, 0, 0.5, 0.25, 1.5, str(folder / "best_0.zip"))], "seconds": 1.5,
              "imitation": {"actions": 0.01}}  # fmt: skip
    sizes = {"evader_steps": 64, "shaping": 1.0}
    written = training.write_run(folder, sizes, result)
    saved = json.loads((folder / "run.json").read_text())
    assert written["commit"] == saved["commit"] and saved["sizes"] == sizes
    assert [p["path"] for p in saved["result"]["probes"]] == ["probes/0.zip", "probes/1.zip"]  # movable: relative
    back = training.read_run(folder, sizes)
    assert back == {**result, "commit": written["commit"]}  # the same probes, paths and numbers
    assert training.read_run(folder, {**sizes, "evader_steps": 128}) is None  # other sizes: trained again
    assert training.read_run(tmp_path / "pursuers", sizes) is None  # nothing there
    (folder / "best_0.zip").unlink()
    assert training.read_run(folder, sizes) is None  # a model gone: trained again


#: further checks of a script's smoke output, by script: ``check(text of the results file, figure names written)``
CHECKS = {"adversary": _check_adversary}


def test_a_call_from_python_writes_only_where_told(tmp_path, monkeypatch, capsys):
    report = _load("report")
    monkeypatch.setattr(report, "RESULTS_DIR", tmp_path / "default")
    script = str(tmp_path / "probe.py")

    def run(size):
        print(f"| size | {size} |")
        return size

    def main(argv, smoke=None):
        parser = argparse.ArgumentParser()
        parser.add_argument("--size", type=int, default=100)
        return report.main(script, parser, run, argv, smoke={"size": 1} if smoke is None else smoke)

    assert main(["--size", "3"]) == 3 and not (tmp_path / "default").exists()
    folders = []

    def run_with_figures(size, results_dir):
        folders.append(results_dir)
        print(f"| size | {size} |")

    parser = argparse.ArgumentParser()
    parser.add_argument("--size", type=int, default=100)
    report.main(script, parser, run_with_figures, ["--smoke", "--results-dir", str(tmp_path / "figures")], smoke={"size": 1})
    report.main(script, argparse.ArgumentParser(), lambda results_dir: folders.append(results_dir), [], smoke={})
    assert folders == [tmp_path / "figures", None]  # a run that asks gets the results folder; None when none is written
    assert main(["--smoke", "--results-dir", str(tmp_path / "given")]) == 1
    assert "| size | 1 |" in (tmp_path / "given" / "probe.md").read_text()
    assert main(["--smoke", "--size", "2"]) == 2  # explicit options win over the smoke sizes
    monkeypatch.setattr(sys, "argv", ["probe.py", "--smoke"])
    assert main(None) == 1 and not (tmp_path / "default").exists()  # a smoke run from the command line: no file
    monkeypatch.setattr(sys, "argv", ["probe.py"])
    assert main(None) == 100 and _stamp((tmp_path / "default" / "probe.md").read_text())["command"].endswith(" probe.py`")
    with pytest.raises(ValueError, match="smoke names options that the parser does not have: \\['steps'\\]"):
        main([], smoke={"steps": 1})
    capsys.readouterr()


def test_bad_sizes_raise_value_errors_naming_the_argument():
    with pytest.raises(ValueError, match="steps must be an integer >= 1, got 0"):
        _load("env_step").run(steps=0)
    with pytest.raises(ValueError, match="speedup_n_delta must be one of"):
        _load("rmpc").run(speedup_n_delta=3)


def test_commit_stamp_ignores_the_results_folders_and_is_unknown_outside_git(tmp_path):
    report = _load("report")
    outside = tmp_path / "outside"
    outside.mkdir()
    assert report.git_commit(outside) == "unknown"
    repo = tmp_path / "repo"
    (repo / "results").mkdir(parents=True)
    (repo / "code.py").write_text("x = 1\n")
    (repo / "results" / "a.md").write_text("old\n")

    def git(*args):
        command = ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args]
        return subprocess.run(command, cwd=repo, check=True, capture_output=True, text=True).stdout.strip()

    git("init", "-q")
    git("add", ".")
    git("commit", "-qm", "first")
    head = git("rev-parse", "--short", "HEAD")
    (repo / "results" / "a.md").write_text("new\n")
    (repo / "scratch.txt").write_text("untracked\n")
    assert report.git_commit(repo, repo / "results") == head
    (repo / "code.py").write_text("x = 2\n")
    assert report.git_commit(repo, repo / "results") == head + "+dirty"
