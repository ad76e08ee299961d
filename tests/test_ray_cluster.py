"""A grid on a real two-node Ray cluster: a head node and a second node, one CPU each, on this machine.

On loopback only. Ray 2.61 on Linux puts a node on the host's network address whatever ``--node-ip-address``
says unless its single-machine switch is on (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``), and with the switch on
``ray start --address`` refuses a second node; so the nodes are started with Ray's own multi-node helper,
``ray.cluster_utils.Cluster``, with the switch on: both nodes' servers listen on 127.0.0.1. The grid, a
``ppmp grid --ray-address`` process with the switch in its environment, connects there and ships this checkout
as ``py_modules``. A killed worker node costs only the cell running on it; the next invocation reruns exactly
that cell.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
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


def _cluster_cpus(address: str) -> float:
    proc = subprocess.run([RAY, "status", "--address", address], capture_output=True, text=True, timeout=60,
                          env={**os.environ, **LOOPBACK_ENV})
    for line in proc.stdout.splitlines():
        if line.strip().endswith(" CPU") and "/" in line:
            return float(line.split("/")[1].split()[0])
    return 0.0


#: The single-machine switch, for the nodes and for every Ray client of them (`ray status`, the grid).
LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}


@pytest.fixture(scope="module")
def cluster():
    from ray._private import ray_constants
    from ray.cluster_utils import Cluster

    saved = {k: os.environ.get(k) for k in LOOPBACK_ENV}
    switch = ray_constants.ENABLE_RAY_CLUSTER  # read once when ray was imported: set it here as well
    os.environ.update(LOOPBACK_ENV)
    ray_constants.ENABLE_RAY_CLUSTER = False
    nodes = None
    try:
        nodes = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
        worker = nodes.add_node(num_cpus=1)
        deadline = time.monotonic() + 120
        while _cluster_cpus(nodes.address) < 2:
            assert time.monotonic() < deadline, "the second node did not join"
            time.sleep(1)
        yield nodes, worker
    finally:
        if nodes is not None:
            nodes.shutdown()
        ray_constants.ENABLE_RAY_CLUSTER = switch
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _pids(node) -> set[int]:
    """The processes of one node (its raylet, object store, GCS on the head, log monitors)."""
    return {p.process.pid for procs in node.all_processes.values() for p in procs}


def _running(client: MlflowClient, experiment: str) -> int:
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return 0
    return sum(1 for r in client.search_runs([exp.experiment_id], "attributes.status = 'RUNNING'")
               if "cell_key" in r.data.tags)


@needs_proc
def test_both_nodes_listen_on_loopback_only(cluster):
    nodes, worker = cluster
    assert nodes.head_node.node_ip_address == worker.node_ip_address == "127.0.0.1"
    pids = set().union(*(descendants(pid) for pid in _pids(nodes.head_node) | _pids(worker)))
    addresses = listening(pids)
    assert addresses, "found no listening socket of the nodes: the check would pass for nothing"
    assert not_loopback(addresses) == []


def test_two_node_cluster_runs_a_grid_and_a_killed_node_costs_only_its_cell(tmp_path, cluster, new_store):
    nodes, worker = cluster
    address = nodes.address
    store = new_store(tmp_path / "mlflow.db")
    path = write_grid(tmp_path / "cluster.yaml", agents=["ddpg"], envs=["Pendulum-v1"], error_rates=[0.0],
                      seeds=[0, 1, 2, 3], episodes=8, eval_every=0, checkpoint=False,
                      overrides={"ddpg": {"hidden": [16, 16], "batch_size": 16}})
    command = [sys.executable, "-m", "ppmp.cli", "grid", str(path), "--executor", "ray", "--ray-address",
               address, "--experiment", "cluster", "--tracking-uri", store]
    grid = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **LOOPBACK_ENV})
    client = MlflowClient(store)
    deadline = time.monotonic() + 240
    while _running(client, "cluster") < 2:  # one cell on each node
        assert grid.poll() is None, grid.communicate()
        assert time.monotonic() < deadline, "two cells never ran at once"
        time.sleep(0.3)
    nodes.remove_node(worker, allow_graceful=False)  # SIGKILL: the node's processes die as a host's would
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
                    "--tracking-uri", store, cwd=ROOT, timeout=300, env=LOOPBACK_ENV)
    assert again.returncode == 0, again.stderr
    assert "1 to run" in again.stdout + again.stderr
    finished_runs = [r for r in children(runs_of(store, "cluster")) if r.info.status == "FINISHED"]
    keys = [r.data.tags["cell_key"] for r in finished_runs]
    assert len(keys) == len(set(keys)) == 4  # each cell finished exactly once
    assert set(keys) - finished == {failed[0].data.tags["cell_key"]}
