"""A real Dask cluster: ``dask scheduler`` and two ``dask worker`` processes on loopback,
started as a user would, always torn down; results identical to serial, bit for bit."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ahrskit
from ahrskit import io

distributed = pytest.importorskip("distributed")
pytestmark = pytest.mark.slow  # three processes start and load ahrskit (~30 s here)

START_TIMEOUT_S = 180.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(procs: list[subprocess.Popen]) -> None:
    for proc in reversed(procs):
        if proc.poll() is None:
            proc.terminate()
    for proc in reversed(procs):
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=20)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """Address of a scheduler with two single-threaded workers, each its own process."""
    dask_cli = Path(sys.executable).with_name("dask")
    if not dask_cli.exists():
        pytest.skip("the dask command line (distributed) is not installed")
    logs = tmp_path_factory.mktemp("dask")
    address = f"tcp://127.0.0.1:{_free_port()}"
    common = ["--no-dashboard"]
    commands = [
        [dask_cli, "scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
         *common],
        *[[dask_cli, "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
           "--no-nanny", "--name", f"w{k}", "--local-directory", logs / f"w{k}", *common]
          for k in range(2)],
    ]  # fmt: skip
    procs: list[subprocess.Popen] = []
    outs = []
    try:
        for k, cmd in enumerate(commands):
            outs.append(open(logs / f"proc{k}.log", "w"))  # closed below
            procs.append(subprocess.Popen([str(c) for c in cmd], stdout=outs[-1],
                                          stderr=subprocess.STDOUT, cwd=logs))  # fmt: skip
        with distributed.Client(address, timeout=START_TIMEOUT_S) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield address
    finally:
        _stop(procs)
        for out in outs:
            out.close()


@pytest.fixture(scope="module")
def trial_files(tmp_path_factory):
    from tests.conftest import DATA

    folder = tmp_path_factory.mktemp("trials")
    paths = []
    for k in range(3):
        paths.append(folder / f"0{k}_excerpt.hdf5")
        shutil.copy(DATA / "broad_excerpt.hdf5", paths[-1])
    return paths


def test_estimate_many_on_a_separate_process_cluster_equals_serial(scheduler, trial_files):
    recs = [io.load(p) for p in trial_files]
    recs[2].gyr[:50] *= 1.01  # changed after loading: must not be replaced by the file
    items = [str(trial_files[0]), recs[1], recs[2]]
    got = ahrskit.estimate_many(items, method="mekf", dask=scheduler)
    for est, rec in zip(got, [io.load(trial_files[0]), recs[1], recs[2]], strict=True):
        ref = ahrskit.estimate(rec.gyr, rec.acc, rec.mag, **rec.timing(), method="mekf")
        assert np.array_equal(est.quat, ref.quat)
        assert all(np.array_equal(est.diagnostics[k], ref.diagnostics[k])
                   for k in ref.diagnostics)  # fmt: skip


def test_a_worker_loads_the_file_itself(scheduler, trial_files):
    from ahrskit.parallel.tasks import STALE, as_item, estimate_task

    rec = io.load(trial_files[1])
    ref = as_item(rec, by_path=True)
    assert ref.path == str(trial_files[1].resolve()) and ref.crc is not None
    with distributed.Client(scheduler, timeout=60) as client:
        est = client.submit(estimate_task, ref, "paper-ekf", {}, pure=False).result()
        host_pid = client.submit(lambda: __import__("os").getpid(), pure=False).result()
    assert est is not STALE and host_pid != __import__("os").getpid()
    assert np.array_equal(est.quat, ahrskit.estimate(rec.gyr, rec.acc, rec.mag,
                                                     **rec.timing()).quat)  # fmt: skip


def test_evaluate_dask_address_equals_serial(scheduler, trial_files, capsys):
    from ahrskit.cli.main import main

    base = ["evaluate", *map(str, trial_files), "--method", "mekf", "--method", "paper-ekf",
            "--json"]  # fmt: skip
    outputs = []
    for extra in (["--dask", scheduler], ["--jobs", "1"]):
        assert main([*base, *extra]) == 0
        outputs.append(json.loads(capsys.readouterr().out))
    assert outputs[0] == outputs[1]
