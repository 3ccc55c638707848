"""Noise figures -> filter parameters: `ahrskit noise` end to end, and mekf gaining from them."""

import json

import numpy as np
import pytest

import ahrskit
from ahrskit.calibration.noise_params import (
    NOISE_METHODS,
    analyse_still,
    filter_params,
    read_params_file,
)
from ahrskit.cli.main import main
from ahrskit.filters import get_method, make_params
from ahrskit.filters.mekf import DEFAULT as MEKF
from ahrskit.metrics import broad_errors
from ahrskit.sensors import device
from ahrskit.sim import ImuErrors, random_motion, simulate_imu, still_capture

RATE = 100.0
CHIP = device("MPU6050")
#: A chip whose noises are 3× those the mekf preset assumes.
NOISY = ImuErrors(
    gyr_noise_rad_s_sqrt_hz=3 * MEKF.gyr_noise_rad_s_sqrt_hz,
    acc_noise_m_s2_sqrt_hz=3 * MEKF.acc_noise_m_s2_sqrt_hz,
    gyr_bias_rw_rad_s_sqrt_s=3 * MEKF.gyr_bias_rw_rad_s2_sqrt_hz,
    gyr_bias_rad_s=(0.01, -0.02, 0.005),
)


def _still(seconds=600.0, seed=100):
    return still_capture(CHIP, NOISY, None, np.random.default_rng(seed), n=int(seconds * RATE),
                         rate_hz=RATE)


def _write(path, rec):
    from ahrskit.io import open_writer

    with open_writer(path, device=CHIP, rate_hz=RATE) as w:
        w.append(rec.time_s, rec.gyr, rec.acc, None)
    return path


def test_every_noise_method_accepts_its_parameters():
    si = _still(120.0).si()
    params = filter_params(analyse_still(si.gyr, si.acc, RATE))
    assert set(params) == set(NOISE_METHODS)
    for method, values in params.items():
        make_params(get_method(method), None, **values)  # raises on an unknown name
        assert all(v > 0 for v in values.values())


def test_cli_writes_a_parameter_file_that_evaluate_reads(tmp_path, capsys):
    from ahrskit.cli.evaluate import read_params_file as evaluate_reader

    rec = _write(tmp_path / "still.h5", _still(300.0).to_recording())
    out = tmp_path / "params.json"
    assert main(["noise", str(rec), "--out", str(out), "--plot", str(tmp_path / "plots")]) == 0
    text = capsys.readouterr().out
    assert "arw_rad_s_sqrt_hz" in text and "MPU6050 datasheet" in text
    doc = json.loads(out.read_text())
    method, params = evaluate_reader(out)
    assert method == "mekf" and params == doc["methods"]["mekf"]
    assert read_params_file(out) == doc["methods"]
    gyr = doc["noise"]["gyro"]["arw_rad_s_sqrt_hz"]
    assert gyr["value"] == pytest.approx(NOISY.gyr_noise_rad_s_sqrt_hz, rel=0.03)
    assert (tmp_path / "plots" / "allan_gyro.png").stat().st_size > 10_000
    assert main(["noise", str(rec), "--out", str(out)]) == 2  # exists: needs --force
    assert "--force" in capsys.readouterr().err


def test_cli_still_span_and_bad_span(tmp_path, capsys):
    rec = _write(tmp_path / "still.h5", _still(200.0).to_recording())
    assert main(["noise", str(rec), "--still", "10:190", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["source"]["still_s"] == [10.0, 190.0]
    assert main(["noise", str(rec), "--still", "50:20"]) == 2
    assert "START < END" in capsys.readouterr().err


def test_read_params_file_names_a_bad_file(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text('{"nothing": 1}')
    with pytest.raises(ValueError, match="not a parameter file"):
        read_params_file(bad)


def test_mekf_with_the_written_parameters_beats_the_preset_on_a_noisier_chip():
    si = _still().si()
    params = filter_params(analyse_still(si.gyr, si.acc, RATE))["mekf"]
    gains = []
    for seed in range(3):
        traj = random_motion(60.0, RATE, np.random.default_rng(seed), max_rate_rad_s=2.0)
        cap = simulate_imu(traj, CHIP, NOISY, None, np.random.default_rng(seed + 10)).si()
        errors = [
            broad_errors(
                ahrskit.estimate(cap.gyr, cap.acc, None, rate_hz=RATE, method="mekf", **p).quat,
                traj.quat,
            )["inclination_deg"]
            for p in ({}, params)
        ]
        gains.append(errors[0] - errors[1])
    assert all(g > 0 for g in gains), gains


def test_params_for_picks_the_method_and_names_the_others(tmp_path):
    from ahrskit.calibration.noise_params import params_for

    tuned = tmp_path / "tuned.json"
    tuned.write_text(json.dumps({"method": "paper-ekf", "params": {"p0_rad2": 2.0}}))
    assert params_for(tuned, "paper-ekf") == {"p0_rad2": 2.0}
    with pytest.raises(ValueError, match="no parameters for method 'mekf'; it has paper-ekf"):
        params_for(tuned, "mekf")


def test_live_runs_with_a_noise_parameter_file(tmp_path, capsys):
    from ahrskit.calibration.noise_params import params_document

    si = _still(120.0).si()
    path = tmp_path / "p.json"
    path.write_text(json.dumps(params_document(analyse_still(si.gyr, si.acc, RATE))))
    argv = ["live", "--simulate", "--seconds", "1", "--sim-speed", "10", "--json",
            "--device", "MPU6050", "--method", "mekf-6d", "--params", str(path)]
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out)["method"] == "mekf-6d"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"method": "mekf-6d", "params": {"no_such_parameter": 1.0}}))
    assert main([*argv[:-1], str(bad)]) == 2  # the file's parameters do reach the estimator
    assert "no_such_parameter" in capsys.readouterr().err
