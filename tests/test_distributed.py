"""pursuit-eval --ray: episodes as Ray tasks give the serial report to the bit, here and on a two-node cluster.

The in-process tests share one Ray started by ``train.distributed.session`` with two CPUs (two workers); the cluster
tests run ``pursuit-eval --ray --address`` in a subprocess against the ``ray_cluster`` fixture (conftest.py), as a
user would.  Wall-clock fields (``controller_ms_*``) are the only ones compared out, as in test_evaluate.py.
"""

import csv
import importlib.util
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import ray

from train import distributed, evaluate
from train.distributed import RayOptions

ROOT = Path(__file__).resolve().parent.parent


def _without_timing(report):
    """The report as JSON text, the ``controller_ms_*`` wall times left out (everywhere else: every bit)."""
    drop = lambda d: {k: v for k, v in d.items() if not k.startswith("controller_ms")}  # noqa: E731
    kept = {**report, "aggregate": drop(report["aggregate"]), "episodes": [drop(e) for e in report["episodes"]]}
    return json.dumps(kept, indent=1)


def _rows_without_timing(path):
    with open(path, newline="") as handle:
        return [{k: v for k, v in row.items() if not k.startswith("controller_ms")} for row in csv.DictReader(handle)]


@pytest.fixture(scope="module")
def ray_here():
    """Ray in this process with two CPUs, for the module's in-process tests."""
    with distributed.session(workers=2) as workers:
        assert workers == 2 and ray.cluster_resources()["CPU"] == 2
        yield workers


def test_cli_with_ray_writes_the_serial_json_and_csv(ray_here, tmp_path):
    """The reference pursuers: three episodes in three tasks (one per chunk) on two workers."""
    common = ["--pursuers", "reference", "--evader", "hide", "--episodes", "3", "--max-steps", "20", "--seed", "5"]
    common += ["--plot", "", "--no-progress"]
    serial = evaluate.cli([*common, "--json", str(tmp_path / "s.json"), "--csv", str(tmp_path / "s.csv")])
    spread = evaluate.cli(
        [*common, "--json", str(tmp_path / "r.json"), "--csv", str(tmp_path / "r.csv"), "--ray", "--ray-workers", "2"]
    )
    assert [e["seed"] for e in spread["episodes"]] == [5, 6, 7]
    assert _without_timing(json.loads((tmp_path / "r.json").read_text())) == _without_timing(
        json.loads((tmp_path / "s.json").read_text())
    )
    assert _without_timing(spread) == _without_timing(serial)
    assert _rows_without_timing(tmp_path / "r.csv") == _rows_without_timing(tmp_path / "s.csv")
    assert len({e["min_clearance"] for e in spread["episodes"]}) == 3  # three different worlds, not one thrice


@pytest.mark.parametrize("chunk", [1, 2, 5])
def test_a_scripted_pursuer_gives_the_serial_report_and_traces_whatever_the_chunks(ray_here, chunk):
    args = {"pursuers": "greedy", "evader": "hide", "scenario": "two_zones", "seed": 11, "episodes": 5, "max_steps": 60}
    serial, serial_traces = evaluate.evaluate(**args)
    spread, traces = evaluate.evaluate(**args, distributed=RayOptions(workers=ray_here, chunk=chunk))
    assert _without_timing(spread) == _without_timing(serial)
    assert [t.time for t in traces] == [t.time for t in serial_traces]
    assert all(
        (a == b).all() for t, u in zip(traces, serial_traces, strict=True) for a, b in zip(t.pursuers, u.pursuers, strict=True)
    )


def test_the_nonlinear_plant_with_identified_settings_on_ray_gives_the_serial_report(ray_here):
    """The plant options and the settings' box and controller keywords reach the tasks as they reach a serial run."""
    args = {"pursuers": "reference", "evader": "flee", "seed": 3, "episodes": 2, "max_steps": 15}
    args |= {"plant": {"wind_gust": 0.5}, "settings": ROOT / "benchmarks" / "results" / "identified_nonlinear.toml"}
    serial, _ = evaluate.evaluate(**args)
    spread, _ = evaluate.evaluate(**args, distributed=RayOptions(workers=ray_here))
    assert serial["config"]["dynamics"] == "nonlinear"
    assert _without_timing(spread) == _without_timing(serial)


def test_the_video_of_a_ray_run_is_the_serial_one(ray_here, tmp_path):
    """The featured episode is found among the tasks' results, then rendered here: the same frames, the same GIF."""
    common = ["--pursuers", "greedy", "--evader", "hide", "--episodes", "2", "--max-steps", "8", "--plot", "", "--no-progress"]
    serial = evaluate.cli([*common, "--video", str(tmp_path / "s.gif")])
    spread = evaluate.cli([*common, "--video", str(tmp_path / "r.gif"), "--ray"])
    assert spread["featured"] == serial["featured"]
    assert (tmp_path / "r.gif").read_bytes() == (tmp_path / "s.gif").read_bytes()


def _slow_pid(items):
    """Sleep longer for earlier items (so chunks finish out of order), return ``(item, worker pid)``."""
    time.sleep(0.2 * (5 - items[0]))
    return [(item, os.getpid()) for item in items]


def test_chunks_come_back_in_item_order_from_two_workers(ray_here):
    finished = []
    results = distributed.map_chunks(_slow_pid, range(5), workers=ray_here, chunk=1, on_result=lambda k, r: finished.append(k))
    assert [item for item, _ in results] == [0, 1, 2, 3, 4]
    assert len({pid for _, pid in results}) == 2
    assert finished != sorted(finished) and sorted(finished) == [0, 1, 2, 3, 4]


def test_a_worker_on_other_code_stops_the_run(ray_here, monkeypatch):
    """The driver's fingerprint made to differ: the workers' (of the real files) no longer matches."""
    monkeypatch.setattr(distributed, "code_fingerprint", lambda: "not the workers' code")
    with pytest.raises(RuntimeError, match="runs other code than this driver"):
        distributed.map_chunks(_slow_pid, [4], workers=ray_here)


def test_a_function_that_drops_results_is_refused(ray_here):
    with pytest.raises(RuntimeError, match="returned 1 results for a chunk of 2"):
        distributed.map_chunks(lambda items: items[:1], range(4), workers=ray_here, chunk=2)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--ray", "--address", "not an address"], "address must be 'auto', 'HOST:PORT'"),
        (["--ray", "--address", "127.0.0.1:99999"], "port in 1..65535"),
        (["--address", "127.0.0.1:6379"], "--address needs --ray"),
        (["--ray-workers", "2"], "--ray-workers needs --ray"),
        (["--ray", "--ray-workers", "0"], "--ray-workers"),
    ],
)
def test_bad_ray_options_exit_with_a_message(argv, message, capsys):
    with pytest.raises(SystemExit):
        evaluate.cli([*argv, "--episodes", "1", "--max-steps", "5", "--plot", "", "--no-progress"])
    assert message in capsys.readouterr().err


def test_an_address_where_no_cluster_listens_fails_at_once(capsys):
    from ray_cluster import free_ports

    address = f"127.0.0.1:{free_ports(1)[0]}"
    start = time.monotonic()
    with pytest.raises(SystemExit):
        evaluate.cli(["--ray", "--address", address, "--episodes", "1", "--plot", "", "--no-progress"])
    err = capsys.readouterr().err
    assert f"address {address!r}: no Ray cluster answers there" in err and "ray start --head" in err
    assert time.monotonic() - start < distributed.CONNECT_TIMEOUT + 5  # not Ray's minutes of retries


def test_without_ray_the_error_says_how_to_install_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` meets where Ray is not installed
    with pytest.raises(SystemExit):
        evaluate.cli(["--ray", "--episodes", "1", "--plot", "", "--no-progress"])
    assert 'pip install "pursuit-env[rllib]" -c constraints.txt' in capsys.readouterr().err


def _load_benchmark(name):
    spec = importlib.util.spec_from_file_location(f"benchmarks_{name}", ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_the_safety_campaign_on_ray_gives_the_serial_totals(ray_here, capsys):
    """The benchmark's own episode function, from a module loaded by path, sent to the workers by value."""
    safety = _load_benchmark("safety")
    serial = safety.main(["--episodes", "3", "--max-steps", "20", "--workers", "1"])
    serial_text = capsys.readouterr().out
    spread = safety.main(["--episodes", "3", "--max-steps", "20", "--ray"])
    spread_text = capsys.readouterr().out
    assert spread == serial and "Ray (in this process, every CPU at once)" in spread_text
    tables = lambda text: [line for line in text.splitlines() if line.startswith("| ")]  # noqa: E731
    assert tables(spread_text) == tables(serial_text) and len(tables(serial_text)) >= 3


def test_the_coverage_comparison_on_ray_gives_the_serial_table_and_fills_its_cache(ray_here, tmp_path, capsys):
    comparison = _load_benchmark("coverage_comparison")
    args = ["--episodes", "2", "--max-steps", "20", "--chunk", "1", "--policies", "reference", "greedy"]
    serial = comparison.main([*args, "--workers", "1", "--evaders", "hide"])
    spread = comparison.main([*args, "--evaders", "hide", "--ray", "--workers", "2", "--cache", str(tmp_path)])
    strip = lambda table: {k: {m: v for m, v in a.items() if not m.startswith("controller_ms")} for k, a in table.items()}  # noqa: E731
    assert strip(spread) == strip(serial) and len(list(tmp_path.glob("*.json"))) == 4  # 2 policies x 2 one-episode jobs
    with pytest.raises(ValueError, match="--address needs --ray"):
        comparison.main([*args, "--address", "127.0.0.1:1"])


def _run(args, timeout=240):
    """``python ARGS`` from the repository root with this checkout first on the path; stdout on success."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    done = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{args} failed:\n{done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    return done.stdout


def test_pursuit_eval_through_the_address_of_a_two_node_cluster_equals_serial(ray_cluster, tmp_path):
    common = ["--pursuers", "reference", "--evader", "waypoints", "--episodes", "4", "--max-steps", "15"]
    common += ["--plot", "", "--no-progress"]
    _run(["-m", "train.evaluate", *common, "--json", str(tmp_path / "r.json"), "--ray", "--address", ray_cluster.address])
    serial = evaluate.cli([*common, "--json", str(tmp_path / "s.json")])
    assert _without_timing(json.loads((tmp_path / "r.json").read_text())) == _without_timing(serial)


def test_both_nodes_of_the_cluster_run_tasks(ray_cluster):
    """Two one-CPU tasks at once on two one-CPU nodes: one runs on each (the head alone could not hold both)."""
    script = (
        "import sys, time, ray\n"
        "from train import distributed\n"
        "def node(items):\n"
        "    time.sleep(1.0)\n"
        "    return [ray.get_runtime_context().get_node_id() for _ in items]\n"
        "with distributed.session(address=sys.argv[1]) as workers:\n"
        "    print(workers, len(ray.nodes()), len(set(distributed.map_chunks(node, range(4), workers=workers, chunk=1))))\n"
    )
    assert _run(["-c", script, ray_cluster.address]).split()[-3:] == ["2", "2", "2"]


def test_a_tiny_rllib_training_runs_through_the_address_of_the_cluster(ray_cluster, tmp_path):
    """pursuit-train rllib joins the two-node cluster (one env runner, so sampling leaves the driver) and writes a
    checkpoint that pursuit-eval then plays."""
    out = tmp_path / "selfplay"
    tiny = ["--train-batch-size", "64", "--minibatch-size", "32", "--epochs", "1", "--max-steps", "20", "--hidden", "8,8"]
    train = ["-m", "train.cli", "rllib", "--mode", "selfplay", "--iterations", "1", "--num-env-runners", "1"]
    _run([*train, *tiny, "--eval-episodes", "0", "--out", str(out), "--address", ray_cluster.address])
    report = json.loads((out / "report.json").read_text())
    assert len(report["iterations"]) == 1 and report["iterations"][0]["env_steps"] >= 64
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["iter_000001"]
    common = ["--evader", str(out), "--episodes", "1", "--max-steps", "10", "--plot", "", "--no-progress"]
    evaluate.cli([*common, "--json", str(tmp_path / "e.json")])
    assert json.loads((tmp_path / "e.json").read_text())["config"]["episodes"] == 1
