"""Estimate files: CSV, HDF5 and MATLAB hold time, quaternion, Euler and heading in degrees,
diagnostics named with their unit; load_estimate gives back an Estimate with the same keys."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io

from ahrskit import quaternion
from ahrskit.api import Estimate
from ahrskit.io import load_estimate, save_estimate
from ahrskit.io.estimate_file import heading_from_yaw_deg


@pytest.fixture
def est():
    n = 20
    roll = np.linspace(-0.5, 0.5, n)
    pitch = np.linspace(0.2, -0.3, n)
    yaw = np.linspace(-3.0, 3.0, n)
    q = quaternion.from_euler(roll, pitch, yaw)
    diag = {
        "gyr_bias": np.full((n, 3), 0.01),
        "rest": np.arange(n) % 2 == 0,
        "mag_ref": np.column_stack([np.full(n, 48.0), np.full(n, 1.1)]),
        "scalar": 3.0,
    }
    return Estimate(quat=q, method="vqf", params={"tau_acc_s": 3.0}, diagnostics=diag,
                    t_s=np.arange(n) * 0.01)


@pytest.mark.parametrize("suffix", [".csv", ".h5", ".mat"])
@pytest.mark.parametrize("order", ["wxyz", "xyzw"])
def test_estimate_round_trip(tmp_path, est, suffix, order):
    path = tmp_path / f"est{suffix}"
    save_estimate(path, est, quat_order=order)
    back = load_estimate(path)
    assert isinstance(back, Estimate)
    assert np.allclose(back.t_s, est.t_s, rtol=1e-14)
    assert np.allclose(back.quat, est.quat, rtol=1e-8, atol=1e-9)  # 9 significant digits
    assert back.method == "vqf" and back.frame == "ENU"
    assert back.params == {"tau_acc_s": 3.0}
    assert set(back.diagnostics) == {"gyr_bias", "rest", "mag_ref"}  # same keys everywhere
    assert back.diagnostics["rest"].dtype == bool
    assert np.array_equal(back.diagnostics["rest"], est.diagnostics["rest"])
    assert np.allclose(back.diagnostics["gyr_bias"], 0.01)
    assert back.diagnostics["mag_ref"].shape == (20, 2)


def test_csv_columns_are_named_with_units(tmp_path, est):
    path = tmp_path / "est.csv"
    save_estimate(path, est)
    header = next(line for line in path.read_text().splitlines() if not line.startswith("#"))
    assert header.split(",") == [
        "t_s", "q_w", "q_x", "q_y", "q_z", "roll_deg", "pitch_deg", "yaw_deg", "heading_deg",
        "gyr_bias_x_rad_s", "gyr_bias_y_rad_s", "gyr_bias_z_rad_s", "rest",
        "mag_ref_norm_ut", "mag_ref_dip_rad",
    ]  # fmt: skip
    first = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")][1].split(",")
    assert first[1] == f"{est.quat[0, 0]:.9g}"  # 9 significant digits


def test_xyzw_order_puts_w_last(tmp_path, est):
    path = tmp_path / "est.csv"
    save_estimate(path, est, quat_order="xyzw")
    lines = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
    assert lines[0].split(",")[1:5] == ["q_x", "q_y", "q_z", "q_w"]
    assert float(lines[1].split(",")[4]) == pytest.approx(est.quat[0, 0], rel=1e-8)


def test_heading_is_compass_heading():
    # ENU yaw 90° (x to the north) is heading 0; yaw 0 (x east) is heading 90
    assert np.allclose(heading_from_yaw_deg([90.0, 0.0, -90.0, 180.0], "ENU"),
                       [0.0, 90.0, 180.0, 270.0])
    # NED yaw is clockwise from north already
    assert np.allclose(heading_from_yaw_deg([0.0, 90.0, -90.0], "NED"), [0.0, 90.0, 270.0])


def test_heading_column_follows_yaw(tmp_path, est):
    path = tmp_path / "est.csv"
    save_estimate(path, est)
    lines = [ln.split(",") for ln in path.read_text().splitlines() if not ln.startswith("#")]
    yaw, heading = float(lines[1][7]), float(lines[1][8])
    assert heading == pytest.approx((90.0 - yaw) % 360.0, abs=1e-6)


def test_mat_file_reads_in_scipy_as_matlab_would(tmp_path, est):
    path = tmp_path / "est.mat"
    save_estimate(path, est)
    mat = scipy.io.loadmat(path)
    assert mat["quat"].shape == (20, 4) and mat["t_s"].shape == (20, 1)
    assert str(mat["method"][0]) == "vqf"


def test_never_overwrites_unless_asked(tmp_path, est):
    path = tmp_path / "est.csv"
    save_estimate(path, est)
    with pytest.raises(ValueError, match=r"est\.csv: exists.*--force.*overwrite=True"):
        save_estimate(path, est)
    save_estimate(path, est, overwrite=True)


def test_bad_time_and_suffix(tmp_path, est):
    with pytest.raises(ValueError, match=r"t_s must have shape \(20,\)"):
        save_estimate(tmp_path / "e.csv", est, np.arange(3))
    with pytest.raises(ValueError, match="unknown estimate suffix"):
        save_estimate(tmp_path / "e.json", est)
    with pytest.raises(ValueError, match="quat_order"):
        save_estimate(tmp_path / "e.csv", est, quat_order="wzyx")
