"""`ahrskit tune --params FILE`: a file of `ahrskit noise` as the search's starting point."""

import json
import shutil

import numpy as np
import pytest

from ahrskit.cli.main import main
from ahrskit.cli.tune import starting_params
from ahrskit.filters.mekf import DEFAULT as MEKF
from ahrskit.sensors import device
from ahrskit.sim import ImuErrors, still_capture

RATE = 100.0
CHIP = device("MPU6050")
SEARCHED = "gyr_noise_rad_s_sqrt_hz"


@pytest.fixture(scope="module")
def noise_file(tmp_path_factory):
    """``ahrskit noise`` on 2 min of a simulated still chip twice as noisy as mekf's preset."""
    from ahrskit.io import open_writer

    folder = tmp_path_factory.mktemp("noise")
    errors = ImuErrors(
        gyr_noise_rad_s_sqrt_hz=2 * MEKF.gyr_noise_rad_s_sqrt_hz,
        acc_noise_m_s2_sqrt_hz=2 * MEKF.acc_noise_m_s2_sqrt_hz,
        gyr_bias_rw_rad_s_sqrt_s=2 * MEKF.gyr_bias_rw_rad_s2_sqrt_hz,
    )
    rec = still_capture(CHIP, errors, None, np.random.default_rng(7), n=int(120 * RATE),
                        rate_hz=RATE).to_recording()  # fmt: skip
    with open_writer(folder / "still.h5", device=CHIP, rate_hz=RATE) as w:
        w.append(rec.time_s, rec.gyr, rec.acc, None)
    out = folder / "params.json"
    assert main(["noise", str(folder / "still.h5"), "--out", str(out)]) == 0
    return out


@pytest.fixture
def trials(tmp_path, data_dir):
    folder = tmp_path / "trials"
    folder.mkdir()
    shutil.copy(data_dir / "broad_excerpt.hdf5", folder / "02_excerpt.hdf5")
    return folder


def _mean_total(argv, capsys):
    capsys.readouterr()
    assert main(["evaluate", *map(str, argv), "--json", "--jobs", "1"]) == 0
    return json.loads(capsys.readouterr().out)["mean"]["mekf"]["total_deg"]


def test_tune_starts_from_the_noise_file_and_keeps_its_other_values(
    noise_file, trials, tmp_path, capsys
):
    noise = json.loads(noise_file.read_text())["methods"]["mekf"]
    start = noise[SEARCHED]
    assert start != pytest.approx(MEKF.gyr_noise_rad_s_sqrt_hz, rel=0.2)  # a real change
    out = tmp_path / "best.json"
    argv = ["tune", str(trials), "--method", "mekf", "--params", str(noise_file),
            "--param", f"{SEARCHED}={start!r}:{start * 9!r}:log", "--iterations", "1",
            "--grid", "3", "--jobs", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    doc = json.loads(out.read_text())
    # the start was the file's value, the grid's first point: 3 points scored, not 4
    assert doc["evaluations"] == 3
    assert f"--params {noise_file}" in doc["command"]
    fixed = {k: v for k, v in noise.items() if k != SEARCHED}
    assert fixed and {k: doc["params"][k] for k in fixed} == fixed
    assert set(doc["params"]) == set(noise)
    # the file's values are what was scored: evaluate reproduces the score, and the file's
    # own point (a candidate) is no better than the result
    assert _mean_total([trials, "--params", out], capsys) == pytest.approx(
        doc["score_deg"], abs=1e-12
    )
    assert doc["score_deg"] <= _mean_total([trials, "--params", noise_file], capsys) + 1e-12


def test_starting_params_takes_the_method_or_its_name(noise_file, tmp_path):
    noise = json.loads(noise_file.read_text())["methods"]
    assert starting_params(noise_file, "mekf-6d") == noise["mekf-6d"]
    tuned = tmp_path / "tuned.json"
    tuned.write_text(json.dumps({"method": "mekf:default", "params": {SEARCHED: 0.002}}))
    assert starting_params(tuned, "mekf:default") == {SEARCHED: 0.002}
    assert starting_params(noise_file, "mekf:default") == noise["mekf"]
    with pytest.raises(ValueError, match="no parameters for method 'vqf'"):
        starting_params(noise_file, "vqf")


def test_tune_names_a_file_without_the_method(noise_file, trials, capsys):
    argv = ["tune", str(trials), "--method", "vqf", "--params", str(noise_file),
            "--param", "tau_acc_s=1:4", "--jobs", "1"]  # fmt: skip
    assert main(argv) == 2
    assert "no parameters for method 'vqf'" in capsys.readouterr().err
