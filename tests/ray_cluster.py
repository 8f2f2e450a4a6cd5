"""A local two-node Ray cluster for tests: a head and a worker node, each started with ``ray start --block``.

Both nodes run on this machine with their own ports and their own temporary folder, so they neither collide with
each other nor with another Ray instance here (``ray stop`` is never called: it would stop every Ray process of the
user).  ``ray start --block`` stays in the foreground and stops the processes it started when it is terminated, so
the cluster is torn down by terminating the two ``ray start`` commands, on success or failure alike.

    with LocalRayCluster(cpus_per_node=1) as cluster:
        ...  # ray.init(address=cluster.address), or pursuit-eval --ray --address <cluster.address>

The ``ray_cluster`` fixture in ``conftest.py`` gives one such cluster to every test of a session that asks for it.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: seconds to wait for a node to register (two cold starts on a loaded two-core machine take ~10 s each)
START_TIMEOUT = 90.0
#: seconds for ``ray start --block`` to stop its processes once terminated, before they are killed
STOP_TIMEOUT = 20.0


def free_ports(count: int) -> list[int]:
    """``count`` distinct TCP ports that are free now (held open together while chosen, so they differ)."""
    sockets = []
    try:
        for _ in range(count):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            sockets.append(s)
        return [s.getsockname()[1] for s in sockets]
    finally:
        for s in sockets:
            s.close()


def _ray_executable() -> str:
    """The ``ray`` command of this interpreter's environment."""
    beside = Path(sys.executable).with_name("ray")
    return str(beside) if beside.is_file() else "ray"


class LocalRayCluster:
    """A head node and ``workers`` worker nodes on this machine, ``cpus_per_node`` CPUs each.

    :ivar address: ``"IP:PORT"`` of the head's GCS, what ``ray.init(address=...)`` and ``--address`` take.
    :ivar temp_dir: the folder holding both nodes' sessions and logs (removed on exit).
    """

    def __init__(self, cpus_per_node: int = 1, workers: int = 1) -> None:
        self.cpus_per_node = cpus_per_node
        self.workers = workers
        self.temp_dir = Path(tempfile.mkdtemp(prefix="rayt"))  # short: Ray's socket paths must stay under 108 chars
        self.address = ""
        self._nodes: list[subprocess.Popen] = []
        self._logs: list[Path] = []

    def __enter__(self) -> LocalRayCluster:
        try:
            self.start()
        except BaseException:
            self.stop()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:
        # Ray's token authentication (on by default) needs a token on every node before `ray start --head`: the
        # user's ~/.ray/auth_token, which this makes if there is none (as `ray.init()` does for a local Ray)
        subprocess.run([_ray_executable(), "get-auth-token", "--generate"], capture_output=True, check=True, timeout=120)
        port = free_ports(1)[0]
        self.address = f"127.0.0.1:{port}"
        deadline = time.monotonic() + START_TIMEOUT
        self._start_node(["--head", "--port", str(port), "--node-ip-address", "127.0.0.1", "--include-dashboard=false"])
        self._wait_for_start(1, deadline)
        for _ in range(self.workers):
            self._start_node(["--address", self.address, "--node-ip-address", "127.0.0.1"])
        self._wait_for_start(1 + self.workers, deadline)
        self._wait_for_alive(1 + self.workers, deadline)

    def _start_node(self, role: list[str]) -> None:
        ports = free_ports(8)
        k = len(self._nodes)
        options = [
            *role,
            "--block",
            "--num-cpus",
            str(self.cpus_per_node),
            "--temp-dir",
            str(self.temp_dir / f"n{k}"),
            "--node-manager-port",
            str(ports[0]),
            "--object-manager-port",
            str(ports[1]),
            "--dashboard-agent-listen-port",
            str(ports[2]),
            "--dashboard-agent-grpc-port",
            str(ports[3]),
            "--runtime-env-agent-port",
            str(ports[4]),
            "--metrics-export-port",
            str(ports[5]),
            "--min-worker-port",
            "0",
            "--max-worker-port",
            "0",
            "--object-store-memory",
            str(100 * 1024 * 1024),
            "--disable-usage-stats",
        ]
        if "--head" in role:
            options += ["--ray-client-server-port", str(ports[6])]
        log = self.temp_dir / f"node{k}.log"
        self._logs.append(log)
        with open(log, "wb") as handle:
            self._nodes.append(
                subprocess.Popen(
                    [_ray_executable(), "start", *options],
                    stdout=handle,
                    stderr=subprocess.STDOUT,
                    start_new_session=True,  # its own process group: stopped as a group, never anything else
                )
            )

    def _wait_for_start(self, count: int, deadline: float) -> None:
        """Wait until the first ``count`` nodes say ``Ray runtime started``."""
        while not all("Ray runtime started" in log.read_text() for log in self._logs[:count]):
            self._check_running()
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"the local Ray cluster did not start {count} nodes in {START_TIMEOUT:.0f} s:\n{self._tails()}"
                )
            time.sleep(0.5)

    def _wait_for_alive(self, count: int, deadline: float) -> None:
        """Wait until the head counts ``count`` live nodes (asked by a driver in a subprocess, so that this process
        stays out of Ray; a node's ``Ray runtime started`` can come before the head lists it)."""
        script = (
            "import sys, time, ray\n"
            "ray.init(address=sys.argv[1], log_to_driver=False)\n"
            "deadline = time.monotonic() + float(sys.argv[3])\n"
            "while sum(n['Alive'] for n in ray.nodes()) < int(sys.argv[2]) and time.monotonic() < deadline:\n"
            "    time.sleep(0.5)\n"
            "print(sum(n['Alive'] for n in ray.nodes()))\n"
        )
        left = max(1.0, deadline - time.monotonic())
        done = subprocess.run(
            [sys.executable, "-c", script, self.address, str(count), str(left)],
            capture_output=True,
            text=True,
            timeout=left + 60,
        )
        alive = done.stdout.split()[-1:] == [str(count)]
        if done.returncode != 0 or not alive:
            raise RuntimeError(f"the head counts {done.stdout.strip()!r} live nodes, not {count}:\n{done.stderr[-2000:]}")

    def _check_running(self) -> None:
        for node, log in zip(self._nodes, self._logs, strict=True):
            if node.poll() is not None:
                raise RuntimeError(f"ray start exited with {node.returncode}:\n{log.read_text()[-3000:]}")

    def _tails(self) -> str:
        return "\n".join(log.read_text()[-2000:] for log in self._logs)

    def stop(self) -> None:
        """Terminate every node (worker nodes first), killing what does not stop in time; remove the temp folder."""
        for node in reversed(self._nodes):
            if node.poll() is None:
                node.terminate()  # ray start --block then stops the node's processes in order
            try:
                node.wait(STOP_TIMEOUT)
            except subprocess.TimeoutExpired:
                node.kill()
                node.wait(STOP_TIMEOUT)
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(node.pid, signal.SIGKILL)  # whatever of its group is left (its own session: nothing else)
        self._nodes.clear()
        shutil.rmtree(self.temp_dir, ignore_errors=True)
