"""Formats of the field, one call each and no mapping: samples in ahrskit's units and frame.

Fixtures: ``tests/data/make_field_fixtures.py`` writes one motion (``field/truth.npz``, FLU/ENU,
rad/s, m/s², µT) in each format's own frame and units; reading it back must give the truth.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ahrskit import io
from ahrskit import quaternion as Q

FIELD = Path(__file__).parent / "data" / "field"
TRUTH = dict(np.load(FIELD / "truth.npz"))


def _truth_at(rec):
    """Truth rows at the recording's times (fixtures start at their first sample, 100 Hz)."""
    k = np.round((rec.t_s - rec.t_s[0]) * 100).astype(int)
    return {name: v[k] for name, v in TRUTH.items()}


def _check_physics(rec):
    acc_norm = np.linalg.norm(rec.acc, axis=1)
    assert np.all(np.abs(acc_norm - 9.80665) < 0.05)  # |acc| ≈ 9.8 m/s² (slow motion)
    if rec.mag is not None:
        field = np.linalg.norm(rec.mag, axis=1)
        assert np.all((field > 20) & (field < 70))  # µT


def _check_reference(rec):
    # the reference turns the measured specific force into +g along ENU up
    up = Q.rotate(rec.quat_ref, rec.acc)
    assert np.allclose(up, [0, 0, 9.80665], atol=0.05)
    truth = _truth_at(rec)
    assert np.all(np.abs(np.sum(rec.quat_ref * truth["q"], axis=1)) > 1 - 1e-6)


def test_euroc_imu0(tmp_path):
    rec = io.load(FIELD / "euroc" / "mav0" / "imu0" / "data.csv")
    assert rec.meta["load_report"].format == "euroc" and len(rec) == 200
    assert np.allclose(np.diff(rec.t_s), 0.01, atol=1e-6)  # ns timestamps → s
    truth = _truth_at(rec)
    assert np.allclose(rec.gyr, truth["gyr"]) and np.allclose(rec.acc, truth["acc"])
    _check_physics(rec)


def test_phyphox_export_zip():
    rec = io.load(FIELD / "phyphox.zip")
    truth = _truth_at(rec)
    assert np.allclose(rec.gyr, truth["gyr"], atol=1e-7)  # phone axes → ahrskit's
    assert np.allclose(rec.acc, truth["acc"], atol=1e-6)
    assert np.allclose(rec.mag, truth["mag"], atol=1e-5)
    assert "device.csv" in rec.meta["load_report"].ignored
    _check_physics(rec)


def test_sensor_logger_folder_merged_onto_gyro_times():
    rec = io.load(FIELD / "sensorlogger")
    report = rec.meta["load_report"]
    # the accelerometer starts 3 ms after the gyro: the first gyro sample has no partner
    assert len(rec) == 198
    assert "interpolated linearly onto the gyroscope's 198 timestamps" in " ".join(report.assumed)
    assert {"Orientation.csv", "Metadata.csv"} <= set(report.ignored)
    k = np.round((rec.t_s - rec.t_s[0]) * 100).astype(int) + 1
    assert np.allclose(rec.gyr, TRUTH["gyr"][k], atol=1e-7)
    assert np.allclose(rec.acc, TRUTH["acc"][k], atol=0.05)  # linear interpolation error
    assert np.allclose(rec.mag, TRUTH["mag"][k], atol=0.5)  # 50 Hz magnetometer
    _check_physics(rec)


@pytest.mark.parametrize("name", ["ros2_bag", "ros2_mcap", "ros1.bag", "ros2_bag/ros2_bag.db3"])
def test_ros_bags(name):
    pytest.importorskip("rosbags")
    rec = io.load(FIELD / name)
    assert len(rec) == 100 and rec.meta["load_report"].format == "rosbag"
    truth = _truth_at(rec)
    assert np.allclose(rec.gyr, truth["gyr"]) and np.allclose(rec.mag, truth["mag"])  # T → µT
    _check_physics(rec)
    _check_reference(rec)


def test_px4_ulog_frd_ned_to_flu_enu():
    pytest.importorskip("pyulog")
    rec = io.load(FIELD / "px4.ulg")
    truth = _truth_at(rec)
    assert np.allclose(rec.gyr, truth["gyr"], atol=1e-6)
    assert np.allclose(rec.acc, truth["acc"], atol=1e-5)
    assert np.allclose(rec.mag, truth["mag"], atol=0.01)  # gauss → µT, 50 Hz interpolated
    _check_physics(rec)
    _check_reference(rec)


def test_ardupilot_dataflash_frd_ned_to_flu_enu():
    pytest.importorskip("pymavlink")
    rec = io.load(FIELD / "ardupilot.bin")
    truth = _truth_at(rec)
    assert np.allclose(rec.gyr, truth["gyr"], atol=1e-6)
    assert np.allclose(rec.mag, truth["mag"], atol=0.1)  # whole milligauss
    _check_physics(rec)
    # ATT is logged in centidegrees at 50 Hz: the reference agrees to ~0.05°
    up = Q.rotate(rec.quat_ref, rec.acc)
    assert np.allclose(up, [0, 0, 9.80665], atol=0.05)


def test_missing_extra_is_named(monkeypatch, tmp_path):
    from ahrskit.io import registry

    fmt = next(f for f in registry.FORMATS if f.extra == "ulog")
    monkeypatch.setattr(type(fmt), "available", lambda self: False)
    with pytest.raises(ValueError, match=r"x\.ulg: reading PX4 ULog needs the package 'pyulog'"
                       r".*pip install -e '\.\[ulog\]'"):
        io.load(tmp_path / "x.ulg")


def test_damaged_field_files_are_value_errors(tmp_path):
    for name in ("bad.ulg", "bad.bin", "bad.bag", "bad.zip"):
        path = tmp_path / name
        path.write_bytes(b"\x00garbage" * 10)
        with pytest.raises(ValueError, match=name.replace(".", r"\.")):
            io.load(path)


def test_fixtures_are_small():
    total = sum(f.stat().st_size for f in FIELD.rglob("*") if f.is_file())
    assert total < 400_000


def test_sensor_logger_zip_reads_like_its_folder(tmp_path):
    import zipfile

    archive = tmp_path / "2024-05-01_10-00-00.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for f in (FIELD / "sensorlogger").iterdir():
            zf.write(f, f.name)
    folder, zipped = io.load(FIELD / "sensorlogger"), io.load(archive)
    assert np.array_equal(folder.gyr, zipped.gyr) and np.array_equal(folder.acc, zipped.acc)


def test_a_loaded_field_recording_saves_and_reloads(tmp_path):
    pytest.importorskip("pyulog")
    rec = io.load(FIELD / "px4.ulg")
    back = io.load(io.save(tmp_path / "px4.h5", rec))
    assert np.array_equal(back.gyr, rec.gyr) and np.array_equal(back.quat_ref, rec.quat_ref)
    assert back.meta["load_report"].format == "ahrskit-hdf5"


def test_folders_of_recordings_include_bag_and_phone_folders(tmp_path):
    import shutil

    shutil.copytree(FIELD / "sensorlogger", tmp_path / "phone")
    shutil.copytree(FIELD / "ros2_bag", tmp_path / "bag")
    shutil.copy(FIELD / "px4.ulg", tmp_path / "flight.ulg")
    names = [p.name for p in io.expand_paths([tmp_path])]
    assert names == ["bag", "flight.ulg", "phone"]
    assert io.expand_paths([tmp_path / "bag"]) == [tmp_path / "bag"]
