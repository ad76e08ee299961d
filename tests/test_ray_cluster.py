"""A grid on a real two-node Ray cluster (``ray start --head``, then a second node joining it).

Both nodes run on this machine with one CPU each, as a user's first cluster would, on loopback only: the
head's node address is 127.0.0.1 (Ray's single-machine switch on, as harness/grid/executors.py's local Ray
has it), and the second node, joining 127.0.0.1, takes that address too. The grid connects with
``--ray-address`` and ships this checkout as ``py_modules``. A SIGKILLed worker node costs only the cell
running on it; the next invocation reruns exactly that cell.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from tests.conftest import ROOT, run_cli
from tests.grid_store import children, parents, runs_of, write_grid
from tests.sockets import descendants, listening, needs_proc, not_loopback

pytest.importorskip("ray", reason="Ray is an optional extra: pip install '.[ray]'")
RAY = str(Path(sys.executable).with_name("ray"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _node(*args: str, temp_dir: str, env: dict[str, str] | None = None) -> subprocess.Popen:
    """``ray start ... --block`` in its own process group, so that one node can be killed alone."""
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0", **(env or {})}
    return subprocess.Popen([RAY, "start", *args, "--num-cpus", "1", "--block", "--disable-usage-stats"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=temp_dir,
                            start_new_session=True)


def _cluster_cpus(address: str) -> float:
    proc = subprocess.run([RAY, "status", "--address", address], capture_output=True, text=True, timeout=60)
    for line in proc.stdout.splitlines():
        if line.strip().endswith(" CPU") and "/" in line:
            return float(line.split("/")[1].split()[0])
    return 0.0


def _kill(node: subprocess.Popen, sig: int = signal.SIGKILL) -> None:
    try:
        os.killpg(node.pid, sig)
    except ProcessLookupError:
        pass


@pytest.fixture(scope="module")
def cluster():
    # Ray's unix sockets live under --temp-dir, and their paths must stay short: not under pytest's tmp_path.
    temp_dir = tempfile.mkdtemp(prefix="ray", dir="/tmp")
    port = _free_port()
    address = f"127.0.0.1:{port}"
    # Asked for 127.0.0.1, `ray start` takes the host's network address unless the single-machine switch is on;
    # the joining node finds 127.0.0.1 itself, from the head's address (the switch would refuse it a join).
    head = _node("--head", "--port", str(port), "--node-ip-address", "127.0.0.1", "--include-dashboard=false",
                 "--temp-dir", temp_dir, temp_dir=temp_dir, env={"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"})
    worker = None
    try:
        deadline = time.monotonic() + 180
        while _cluster_cpus(address) < 1:
            assert head.poll() is None and time.monotonic() < deadline, "the head node did not start"
            time.sleep(1)
        worker = _node("--address", address, temp_dir=temp_dir)
        while _cluster_cpus(address) < 2:
            assert worker.poll() is None and time.monotonic() < deadline, "the second node did not join"
            time.sleep(1)
        yield address, head, worker
    finally:
        for node in (worker, head):
            if node is not None:
                _kill(node, signal.SIGTERM)
        for node in (worker, head):
            if node is not None:
                try:
                    node.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    _kill(node)  # the whole node: its raylet, GCS and workers are in the group
                    node.wait(timeout=30)
        shutil.rmtree(temp_dir, ignore_errors=True)


def _running(client: MlflowClient, experiment: str) -> int:
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return 0
    return sum(1 for r in client.search_runs([exp.experiment_id], "attributes.status = 'RUNNING'")
               if "cell_key" in r.data.tags)


@needs_proc
def test_both_nodes_listen_on_loopback_only(cluster):
    _, head, worker = cluster
    addresses = listening(descendants(head.pid) | descendants(worker.pid))
    assert addresses, "found no listening socket of the nodes: the check would pass for nothing"
    assert not_loopback(addresses) == []


def test_two_node_cluster_runs_a_grid_and_a_killed_node_costs_only_its_cell(tmp_path, cluster, new_store):
    address, _, worker = cluster
    store = new_store(tmp_path / "mlflow.db")
    path = write_grid(tmp_path / "cluster.yaml", agents=["ddpg"], envs=["Pendulum-v1"], error_rates=[0.0],
                      seeds=[0, 1, 2, 3], episodes=8, eval_every=0, checkpoint=False,
                      overrides={"ddpg": {"hidden": [16, 16], "batch_size": 16}})
    command = [sys.executable, "-m", "ppmp.cli", "grid", str(path), "--executor", "ray", "--ray-address",
               address, "--experiment", "cluster", "--tracking-uri", store]
    grid = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    client = MlflowClient(store)
    deadline = time.monotonic() + 240
    while _running(client, "cluster") < 2:  # one cell on each node
        assert grid.poll() is None, grid.communicate()
        assert time.monotonic() < deadline, "two cells never ran at once"
        time.sleep(0.3)
    _kill(worker)
    out, err = grid.communicate(timeout=300)
    assert "4 to run on 2 workers" in out + err, out + err
    assert grid.returncode == 1, err  # some cells failed: 1, not the 2 of bad input
    runs = runs_of(store, "cluster")
    (parent,) = parents(runs)
    assert parent.data.tags["executor"] == "ray"
    failed = [r for r in children(runs) if r.info.status == "FAILED"]
    finished = {r.data.tags["cell_key"] for r in children(runs) if r.info.status == "FINISHED"}
    assert len(failed) == 1 and len(finished) == 3, [(r.data.tags["seed"], r.info.status) for r in children(runs)]
    assert "1 of 4 cells failed" in err
    assert parent.data.tags["cells_failed"] == "1"

    # The next invocation, on what is left of the cluster, reruns the killed cell and nothing else.
    again = run_cli("grid", str(path), "--executor", "ray", "--ray-address", address, "--experiment", "cluster",
                    "--tracking-uri", store, cwd=ROOT, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "1 to run" in again.stdout + again.stderr
    finished_runs = [r for r in children(runs_of(store, "cluster")) if r.info.status == "FINISHED"]
    keys = [r.data.tags["cell_key"] for r in finished_runs]
    assert len(keys) == len(set(keys)) == 4  # each cell finished exactly once
    assert set(keys) - finished == {failed[0].data.tags["cell_key"]}
