"""Readers: BROAD .hdf5/.mat, CSV (SI, °/s & g, counts), errors that name file and line."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest

from ahrskit import io
from ahrskit.conventions import DEG, STANDARD_GRAVITY_M_S2
from ahrskit.io.broad import BROAD_FIELDS


@pytest.fixture
def excerpt(data_dir):
    return io.load(data_dir / "broad_excerpt.hdf5")


def test_mat_and_hdf5_of_one_trial_give_identical_arrays(data_dir):
    a = io.load(data_dir / "broad_excerpt.hdf5")
    b = io.load(data_dir / "broad_excerpt.mat")
    assert len(a) == len(b) == 2000
    assert a.rate_hz == b.rate_hz == pytest.approx(2000 / 7.0)
    for name in ("gyr", "acc", "mag", "quat_ref", "movement"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    assert np.array_equal(a.meta["opt_pos"], b.meta["opt_pos"], equal_nan=True)
    assert a.movement.dtype == b.movement.dtype == np.bool_
    assert a.name == b.name == "broad_excerpt"


def test_broad_excerpt_is_physical(excerpt):
    # at rest at the start: |acc| ≈ g, |gyr| small, |mag| an Earth field in µT
    rest = slice(0, 500)
    assert np.median(np.linalg.norm(excerpt.acc[rest], axis=1)) == pytest.approx(9.81, abs=0.2)
    assert np.max(np.abs(excerpt.gyr[rest])) < 0.1
    assert 20 < np.median(np.linalg.norm(excerpt.mag, axis=1)) < 70
    q = excerpt.quat_ref[np.isfinite(excerpt.quat_ref[:, 0])]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    assert excerpt.movement[:900].sum() == 0 and excerpt.movement[-500:].all()


@pytest.mark.broad
def test_broad_mat_and_hdf5_readers_on_the_full_data(broad_dir):
    rec = io.load(broad_dir / "26_disturbed_phone_vibration_A.mat")
    assert rec.gyr.shape == (57141, 3) and rec.movement.shape == (57141,)
    rec2 = io.load(broad_dir / "02_undisturbed_slow_rotation_B.hdf5")
    assert rec2.rate_hz == pytest.approx(285.714285, rel=1e-6)


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(ValueError, match=r"trial\.xyz.*unknown recording suffix '\.xyz'"):
        io.load(tmp_path / "trial.xyz")
    with pytest.raises(ValueError, match=r"nope\.hdf5: no such file"):
        io.load(tmp_path / "nope.hdf5")


def test_truncated_hdf5_is_reported(tmp_path, data_dir):
    src = (data_dir / "broad_excerpt.hdf5").read_bytes()
    bad = tmp_path / "cut.hdf5"
    bad.write_bytes(src[: len(src) // 2])
    with pytest.raises(ValueError, match=r"cut\.hdf5"):
        io.load(bad)


def _write_broad(path, n=50, **override):
    rng = np.random.default_rng(1)
    fields = {
        "imu_gyr": rng.normal(0, 0.1, (n, 3)),
        "imu_acc": rng.normal(0, 0.1, (n, 3)) + np.array([0, 0, 9.81]),
        "imu_mag": rng.normal(0, 1, (n, 3)) + np.array([20, 0, -40]),
        "opt_quat": np.tile([1.0, 0, 0, 0], (n, 1)),
        "opt_pos": np.zeros((n, 3)),
        "movement": np.ones(n, bool),
    }
    fields.update(override)
    with h5py.File(path, "w") as f:
        for k, v in fields.items():
            if v is not None:
                f[k] = v
        f.attrs["sampling_rate"] = 100.0
    return path


def test_broad_fields_of_different_length_are_a_truncated_file(tmp_path):
    path = _write_broad(tmp_path / "short.hdf5", imu_mag=np.ones((49, 3)) * 30)
    with pytest.raises(ValueError, match=r"short\.hdf5: fields differ in length.*imu_mag.: 49"):
        io.load(path)


def test_broad_missing_field_and_nan_imu_are_named(tmp_path):
    with pytest.raises(ValueError, match=r"missing field 'movement'"):
        io.load(_write_broad(tmp_path / "a.hdf5", movement=None))
    gyr = np.zeros((50, 3))
    gyr[7, 1] = np.nan
    with pytest.raises(ValueError, match=r"b\.hdf5: field 'imu_gyr' contains NaN.*sample 7"):
        io.load(_write_broad(tmp_path / "b.hdf5", imu_gyr=gyr))
    assert set(BROAD_FIELDS) >= {"imu_gyr", "opt_quat", "movement"}


def test_hdf5_that_is_neither_format(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = np.zeros(3)
    with pytest.raises(ValueError, match=r"neither an ahrskit recording.*\['x'\]"):
        io.load(path)


# ----------------------------------------------------------------------------- CSV


def _csv(tmp_path, text, name="rec.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


SI_HEADER = (
    "t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,"
    "mag_x_ut,mag_y_ut,mag_z_ut"
)


def test_csv_si_columns_read_exactly(tmp_path):
    path = _csv(
        tmp_path,
        "# device: MPU9250\n# note: bench test\n"
        f"{SI_HEADER}\n"
        "0.00,0.1,0.2,0.3,0.0,0.0,9.81,20,1,-40\n"
        "0.01,0.4,0.5,0.6,0.1,0.0,9.80,21,2,-41\n",
    )
    rec = io.load(path)
    assert np.array_equal(rec.t_s, [0.0, 0.01])
    assert np.array_equal(rec.gyr, [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]])
    assert np.array_equal(rec.acc[1], [0.1, 0.0, 9.80])
    assert np.array_equal(rec.mag[0], [20, 1, -40])
    assert rec.meta["device"] == {"name": "MPU9250"}
    assert rec.meta["note"] == "bench test"
    assert rec.rate_hz is None and rec.quat_ref is None


def test_csv_degrees_and_g_are_converted_at_the_edge(tmp_path):
    path = _csv(
        tmp_path,
        "# rate_hz: 50\n"
        "gyr_x_dps,gyr_y_dps,gyr_z_dps,acc_x_g,acc_y_g,acc_z_g,mag_x_gauss,mag_y_gauss,mag_z_gauss\n"
        "180,-90,0,0,0,1,0.2,0,-0.4\n",
    )
    rec = io.load(path)
    assert rec.rate_hz == 50.0 and rec.t_s is None
    assert np.allclose(rec.gyr, [[np.pi, -np.pi / 2, 0]])
    assert rec.gyr[0, 0] == 180 * DEG
    assert rec.acc[0, 2] == STANDARD_GRAVITY_M_S2
    assert np.allclose(rec.mag, [[20.0, 0, -40.0]])


def test_csv_raw_counts_use_the_device_lines(tmp_path):
    path = _csv(
        tmp_path,
        "# device: MPU9250\n# gyro_range_dps: 500\n# accel_range_g: 4\n"
        "t_ms,gyr_x_counts,gyr_y_counts,gyr_z_counts,acc_x_counts,acc_y_counts,acc_z_counts,"
        "mag_x_counts,mag_y_counts,mag_z_counts\n"
        "0,6554,0,0,0,0,8192,100,200,300\n"
        "10,0,0,0,0,0,8192,100,200,300\n",
    )
    rec = io.load(path)
    # ±500 °/s over 32768 counts: 65.536 LSB per °/s; ±4 g: 8192 LSB per g
    assert rec.gyr[0, 0] == pytest.approx(6554 / 65.536 * DEG)
    assert rec.acc[0, 2] == pytest.approx(STANDARD_GRAVITY_M_S2)
    assert np.allclose(rec.t_s, [0.0, 0.01])
    # AK8963 16-bit: 0.15 µT/LSB, axes remapped to (m_y, m_x, -m_z)
    assert np.allclose(rec.mag[0], [200 * 0.15, 100 * 0.15, -300 * 0.15])
    assert rec.meta["device"] == {"name": "MPU9250", "gyro_range_dps": 500, "accel_range_g": 4}


def test_csv_counts_need_a_device(tmp_path):
    path = _csv(
        tmp_path,
        "# rate_hz: 100\n"
        "gyr_x_counts,gyr_y_counts,gyr_z_counts,acc_x_counts,acc_y_counts,acc_z_counts\n"
        "0,0,0,0,0,16384\n",
    )
    with pytest.raises(ValueError, match="device"):
        io.load(path)


def test_csv_reference_movement_seq(tmp_path):
    path = _csv(
        tmp_path,
        "t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,"
        "quat_ref_w,quat_ref_x,quat_ref_y,quat_ref_z,movement,seq,status\n"
        "0.0,0,0,0,0,0,9.8,1,0,0,0,0,7,0\n"
        "0.1,0,0,0,0,0,9.8,0,1,0,0,1,8,3\n",
    )
    rec = io.load(path)
    assert np.array_equal(rec.quat_ref, [[1, 0, 0, 0], [0, 1, 0, 0]])
    assert rec.movement.tolist() == [False, True]
    assert rec.meta["seq"].tolist() == [7, 8] and rec.meta["status"].tolist() == [0, 3]
    assert rec.mag is None


BAD_CSV = [
    # (body, expected message pattern)
    (
        "t_s,gyr_x_rad_s,gyr_y_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2\n0,0,0,0,0,9.8\n",
        r"gyr has no column for axis z",
    ),
    ("t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s\n0,0,0,0\n", r"no acc columns found"),
    (
        "t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_dps,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2\n0,0,0,0,0,0,9\n",
        r"gyr columns mix units",
    ),
    (
        "gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2\n0,0,0,0,0,9.8\n",
        r"missing column t_s \(or a '# rate_hz: R' comment line\)",
    ),
    (f"{SI_HEADER}\n", r"no data rows"),
    (f"{SI_HEADER}\n0,0,0,0,0,x,9.8,20,0,-40\n", r"no data rows.*line 2: column 'acc_y_m_s2'"),
    ("# only comments\n", r"no header row"),
]


@pytest.mark.parametrize(("body", "pattern"), BAD_CSV)
def test_bad_csv_names_file_line_and_problem(tmp_path, body, pattern):
    path = _csv(tmp_path, body, name="bad.csv")
    with pytest.raises(ValueError, match=pattern) as info:
        io.load(path)
    assert "bad.csv" in str(info.value)


def test_expand_paths_sorts_folders_and_rejects_missing(tmp_path, data_dir):
    found = io.expand_paths([data_dir])
    assert [p.name for p in found] == ["broad_excerpt.hdf5", "broad_excerpt.mat"]
    shutil.copy(data_dir / "broad_excerpt.mat", tmp_path / "b.mat")
    shutil.copy(data_dir / "broad_excerpt.hdf5", tmp_path / "a.hdf5")
    (tmp_path / "notes.txt").write_text("x")
    assert [p.name for p in io.expand_paths([tmp_path])] == ["a.hdf5", "b.mat"]
    with pytest.raises(ValueError, match="no such file or folder"):
        io.expand_paths([tmp_path / "missing"])
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="holds no"):
        io.expand_paths([empty])
