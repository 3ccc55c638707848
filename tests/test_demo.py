"""``ahrskit demo``: the paper's procedure end to end, and its acceptance numbers."""

import json

import pytest

from ahrskit.cli import demo
from ahrskit.paper import PAPER_TABLE_6, run_paper_procedure, summary


@pytest.fixture(scope="module")
def result():
    return summary(run_paper_procedure(2017))


def test_json_shape(result):
    for chip, axes in (("MPU6050", ("roll", "pitch")), ("MPU9250", ("roll", "pitch", "yaw"))):
        assert set(result["nrmse"][chip]) == set(axes)
        for axis in axes:
            raw = "mag" if axis == "yaw" else "accel"
            assert {raw, "ekf"} <= set(result["nrmse"][chip][axis])
            assert {raw, "ekf"} <= set(result["rmse_deg"][chip][axis])


def test_ekf_beats_the_paper_and_the_raw_angle(result):
    for chip, table in PAPER_TABLE_6.items():
        for axis, paper_value in table.items():
            raw = "mag" if axis == "yaw" else "accel"
            n, r = result["nrmse"][chip][axis], result["rmse_deg"][chip][axis]
            assert n["ekf"] < paper_value, (chip, axis)
            assert n["ekf"] < n[raw], (chip, axis)
            assert r["ekf"] < r[raw], (chip, axis)
            assert r["ekf"] < (2.0 if axis == "yaw" else 1.0), (chip, axis)


def test_deterministic_per_seed():
    a = summary(run_paper_procedure(5, hold_s=1.0))
    b = summary(run_paper_procedure(5, hold_s=1.0))
    assert a == b


def test_cli_writes_report_and_prints_json(tmp_path, capsys):
    import argparse

    import matplotlib

    backend = matplotlib.get_backend()
    matplotlib.use("svg")  # a caller's backend (a notebook's, say) must survive the figures
    parser = argparse.ArgumentParser()
    demo.add_parser(parser.add_subparsers())
    args = parser.parse_args(["demo", "--out", str(tmp_path), "--json", "--hold-s", "1"])
    assert args.func(args) == 0
    printed = json.loads(capsys.readouterr().out)
    assert set(printed) >= {"nrmse", "rmse_deg"}
    for name in ("table6.json", "table6.csv", "fig7_magnetometer.png", "fig9_mpu6050.png",
                 "fig10_mpu9250.png", "calibration_MPU9250.json"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert json.loads((tmp_path / "table6.json").read_text())["nrmse"] == printed["nrmse"]
    assert matplotlib.get_backend() == "svg"
    matplotlib.use(backend)
