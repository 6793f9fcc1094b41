"""`python -m twolink.sweep` on a dask.distributed LocalCluster against the local
`twolink sweep`: the example spec's 200 samples, one of the two workers killed with
SIGKILL while it runs a batch; the cluster's table must equal the local one byte for
byte (the lost batch rerun, every sample once)."""

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from distributed import Client, LocalCluster

from conftest import REPO, TWOLINK

PYTHON_SRC = REPO / "python"
SPEC = REPO / "examples" / "sweep_payload.toml"


@pytest.fixture(scope="module")
def sweep_module(packaged):
    """The checkout's `twolink` package running the checkout's build (the installed
    wheel's copy is tested in test_install.py); the workers inherit the same."""
    saved = {k: os.environ.get(k) for k in ("TWOLINK", "PYTHONPATH")}
    os.environ["TWOLINK"] = str(TWOLINK)
    os.environ["PYTHONPATH"] = os.pathsep.join(filter(None, [str(PYTHON_SRC), saved["PYTHONPATH"]]))
    sys.path.insert(0, str(PYTHON_SRC))
    import twolink.sweep

    yield twolink.sweep
    sys.path.remove(str(PYTHON_SRC))
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="module")
def local_table(packaged, tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "local.csv"
    subprocess.run([str(TWOLINK), "sweep", str(SPEC), "--out", str(out), "-q"], check=True,
                   stdout=subprocess.DEVNULL)
    return out.read_bytes()


def test_the_local_table_is_the_example_spec(local_table):
    lines = local_table.decode().splitlines()
    assert len(lines) == 201
    assert [line.split(",", 1)[0] for line in lines[1:]] == [str(i) for i in range(200)]
    assert lines[0].startswith("sample_id,status,plant.m1,plant.m2,plant.b1,plant.b2,plant.q2_0,")


def test_a_cluster_with_a_killed_worker_writes_the_local_table(sweep_module, local_table, tmp_path):
    out = tmp_path / "cluster.csv"
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = Client(cluster)
    killed = []

    def kill_a_busy_worker(done, total):
        if killed:
            return
        busy = [addr for addr, keys in client.processing().items() if keys]
        if not busy:
            return
        pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
        os.kill(pid, signal.SIGKILL)
        killed.append((done, total))

    try:
        sweep_module.run(SPEC, out, client, batch_size=5, on_batch=kill_a_busy_worker, quiet=True)
    finally:
        client.close()
        cluster.close()
    assert killed, "no worker was busy to kill"
    done, total = killed[0]
    assert total == 40 and done < total
    assert out.read_bytes() == local_table
    assert not Path(str(out) + ".journal").exists()


def test_a_rerun_on_the_cluster_resumes_the_journal(sweep_module, local_table, tmp_path):
    """Half the ids run locally into the journal; the cluster runs only the rest."""
    out = tmp_path / "resumed.csv"
    subprocess.run([str(TWOLINK), "sweep", str(SPEC), "--out", str(out), "--ids", "0-99", "-q"],
                   check=True, stdout=subprocess.DEVNULL)
    cluster = LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None)
    try:
        with Client(cluster) as client:
            plan = sweep_module.run(SPEC, out, client, quiet=True)
    finally:
        cluster.close()
    assert plan["pending"] == "100-199" and plan["done"] == 100
    assert out.read_bytes() == local_table
