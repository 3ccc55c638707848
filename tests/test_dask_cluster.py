"""A real Dask cluster: ``dask scheduler`` and two ``dask worker`` processes on loopback,
started as a user would, always torn down; results identical to serial, bit for bit."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import ahrskit
from ahrskit import io

distributed = pytest.importorskip("distributed")
pytestmark = pytest.mark.slow  # three processes start and load ahrskit (~30 s here)


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """Address of a scheduler with two single-threaded workers, each its own process."""
    from ahrskit.parallel.dask import loopback_cluster

    with loopback_cluster(2, log_dir=tmp_path_factory.mktemp("dask")) as address:
        yield address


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
    assert np.array_equal(est.quat, ahrskit.estimate(rec.gyr, rec.acc, rec.mag, method="paper-ekf",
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
