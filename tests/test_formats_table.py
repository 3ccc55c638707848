"""Any delimited text: headers with units, sniffed delimiters, inferred units, broken rows,
the load report, and the user's column mapping."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from ahrskit import io
from ahrskit.conventions import DEG, STANDARD_GRAVITY_M_S2
from ahrskit.io import Recording

N = 50


def _samples(rng, n=N):
    """t (s), gyr (rad/s), acc (m/s²), mag (µT) of a board near rest."""
    t = np.arange(n) * 0.01
    gyr = rng.normal(0, 0.05, (n, 3))
    acc = np.array([0.1, -0.2, 9.79]) + rng.normal(0, 0.02, (n, 3))
    mag = np.array([20.0, 5.0, -42.0]) + rng.normal(0, 0.3, (n, 3))
    return t, gyr, acc, mag


def _write(path, header, rows, fmt="%.10g", delim=",", newline="\n", bom=False, pre=""):
    text = pre + delim.join(header) + newline
    text += newline.join(delim.join(fmt % v for v in row) for row in rows) + newline
    path.write_bytes(("\ufeff" if bom else "").encode() + text.encode())
    return path


XIO = ["Time (s)", *(f"Gyroscope {a} (deg/s)" for a in "XYZ"),
       *(f"Accelerometer {a} (g)" for a in "XYZ"), *(f"Magnetometer {a} (uT)" for a in "XYZ")]


def test_xio_headers_with_units(tmp_path, rng):
    t, gyr, acc, mag = _samples(rng)
    rows = np.column_stack([t, gyr / DEG, acc / STANDARD_GRAVITY_M_S2, mag])
    rec = io.load(_write(tmp_path / "fusion.csv", ['"' + h + '"' for h in XIO], rows))
    assert np.allclose(rec.gyr, gyr) and np.allclose(rec.acc, acc) and np.allclose(rec.mag, mag)
    assert np.allclose(rec.t_s, t)
    assert np.median(np.linalg.norm(rec.acc, axis=1)) == pytest.approx(9.8, abs=0.05)
    report = rec.meta["load_report"]
    assert report.read["gyr"] == "Gyroscope X (deg/s)/Gyroscope Y (deg/s)/Gyroscope Z (deg/s)"
    assert report.samples == N
    assert report.skipped == [] and report.assumed == []


def test_semicolon_bom_crlf_and_bracketed_units(tmp_path, rng):
    t, gyr, acc, mag = _samples(rng)
    header = ["time [ms]", "gyro_x [rad/s]", "gyro_y [rad/s]", "gyro_z [rad/s]",
              "acc_x [m/s^2]", "acc_y [m/s^2]", "acc_z [m/s^2]", "mag_x [mG]", "mag_y [mG]",
              "mag_z [mG]", "temperature [°C]"]
    rows = np.column_stack([t * 1000, gyr, acc, mag * 10, np.full(N, 25.0)])
    path = _write(tmp_path / "semi.csv", header, rows, delim=";", newline="\r\n", bom=True,
                  pre="# logger v2\r\n")
    rec = io.load(path)
    assert np.allclose(rec.t_s, t) and np.allclose(rec.gyr, gyr)
    assert 20 < np.median(np.linalg.norm(rec.mag, axis=1)) < 70
    assert rec.meta["load_report"].ignored == ["temperature [°C]"]


def test_decimal_comma_with_semicolons(tmp_path):
    path = tmp_path / "eu.csv"
    path.write_text("t_s;gyr_x_rad_s;gyr_y_rad_s;gyr_z_rad_s;acc_x_g;acc_y_g;acc_z_g\n"
                    "0,00;0,1;0;0;0;0;1,0\n0,01;0,2;0;0;0;0;1,0\n")
    rec = io.load(path)
    assert np.allclose(rec.gyr[:, 0], [0.1, 0.2]) and np.allclose(rec.t_s, [0, 0.01])
    assert any("decimal comma" in a for a in rec.meta["load_report"].assumed)


def test_free_text_preamble_before_the_header(tmp_path):
    path = tmp_path / "pre.csv"
    path.write_text("MPU9250 logger v3\nDevice: board-7\n\n"
                    "t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_g,acc_y_g,acc_z_g\n"
                    "0,0,0,0,0,0,1\n0.01,0,0,0,0,0,1\n")
    rec = io.load(path)
    assert len(rec) == 2 and rec.meta["Device"] == "board-7"
    assert "lines 1-3 before the header read as a preamble" in rec.meta["load_report"].assumed[0]


def test_whitespace_and_tab_delimited(tmp_path, rng):
    t, gyr, acc, _ = _samples(rng)
    rows = np.column_stack([t, gyr, acc])
    header = ["t_s", "gx_rad_s", "gy_rad_s", "gz_rad_s", "ax_m_s2", "ay_m_s2", "az_m_s2"]
    for delim, name in (("   ", "ws.txt"), ("\t", "tab.tsv")):
        rec = io.load(_write(tmp_path / name, header, rows, delim=delim))
        assert np.allclose(rec.acc, acc) and np.allclose(rec.gyr, gyr)


ARDUINO = ["Computer time", "AccX", "AccY", "AccZ", "GyroX", "GyroY", "GyroZ",
           "MagX", "MagY", "MagZ"]
MAPPING = {"t_ms": "Computer time", **{f"acc_{a}_g": f"Acc{a.upper()}" for a in "xyz"},
           **{f"gyr_{a}_dps": f"Gyro{a.upper()}" for a in "xyz"},
           **{f"mag_{a}_mg": f"Mag{a.upper()}" for a in "xyz"}}


def _arduino(tmp_path, rng):
    t, gyr, acc, mag = _samples(rng)
    rows = np.column_stack([t * 1000, acc / STANDARD_GRAVITY_M_S2, gyr / DEG, mag * 10])
    return _write(tmp_path / "arduino.csv", ARDUINO, rows, fmt="%.12g"), (t, gyr, acc, mag)


def test_mapping_gives_the_same_recording_as_ahrskit_csv(tmp_path, rng):
    path, (t, gyr, acc, mag) = _arduino(tmp_path, rng)
    mapped = io.load(path, columns=MAPPING)
    own = tmp_path / "own.csv"
    io.save(own, Recording(gyr=gyr, acc=acc, mag=mag, t_s=t))
    native = io.load(own)
    for name in ("t_s", "gyr", "acc", "mag"):
        assert np.allclose(getattr(mapped, name), getattr(native, name), rtol=1e-10, atol=1e-12)


def test_inference_of_acc_and_mag_and_time_with_gyro_named(tmp_path, rng):
    path, (t, gyr, acc, mag) = _arduino(tmp_path, rng)
    gyro_only = {f"gyr_{a}_dps": f"Gyro{a.upper()}" for a in "xyz"}
    rec = io.load(path, columns={**gyro_only, "t_ms": "Computer time"})
    assert np.allclose(rec.acc, acc, rtol=1e-9) and np.allclose(rec.mag, mag, rtol=1e-9)
    assert np.allclose(rec.gyr, gyr, rtol=1e-9) and np.allclose(rec.t_s, t)
    assumed = " ".join(rec.meta["load_report"].assumed)
    assert "acc in g" in assumed and "mag in mg" in assumed


def test_gyro_without_unit_is_an_error_naming_the_fix(tmp_path, rng):
    path, _ = _arduino(tmp_path, rng)
    with pytest.raises(ValueError, match=r"arduino\.csv: gyro columns GyroX/GyroY/GyroZ carry "
                       r"no unit.*--map gyr_x_dps=GyroX"):
        io.load(path, columns={"t_ms": "Computer time"})


def test_unitless_time_inferred_from_its_step(tmp_path, rng):
    t, gyr, acc, _ = _samples(rng)
    header = ["millis_since", "gx_dps", "gy_dps", "gz_dps", "ax", "ay", "az", "time"]
    rows = np.column_stack([t, gyr / DEG, acc, t * 1e6])
    rec = io.load(_write(tmp_path / "us.csv", header, rows))
    assert np.allclose(rec.t_s, t)
    assert "time column 'time' in us" in " ".join(rec.meta["load_report"].assumed)


def test_mapping_is_refused_for_typed_formats(tmp_path, rng):
    t, gyr, acc, mag = _samples(rng, 5)
    path = io.save(tmp_path / "r.h5", Recording(gyr=gyr, acc=acc, mag=mag, t_s=t))
    with pytest.raises(ValueError, match=r"r\.h5: columns= \(--map\) applies to delimited text"):
        io.load(path, columns={"acc_x_g": "AccX"})


def test_time_written_as_dates(tmp_path):
    path = tmp_path / "dates.csv"
    path.write_text("Computer time,AccX_g,AccY_g,AccZ_g,GyroX_dps,GyroY_dps,GyroZ_dps\n"
                    "2024-05-01 10:00:00.000,0,0,1,1,0,0\n2024-05-01 10:00:00.010,0,0,1,2,0,0\n"
                    "garbled,0,0,1,3,0,0\n2024-05-01T10:00:00.030,0,0,1,4,0,0\n")
    rec = io.load(path, columns={"t_s": "Computer time"})
    assert np.allclose(rec.t_s - rec.t_s[0], [0.0, 0.01, 0.03])
    assert rec.t_s[0] == pytest.approx(1714557600.0)  # 2024-05-01T10:00:00 UTC
    assert np.allclose(np.degrees(rec.gyr[:, 0]), [1, 2, 4])
    [skip] = rec.meta["load_report"].skipped
    assert skip.line == 4 and "not a date" in skip.reason


def test_bad_mapping_is_named(tmp_path, rng):
    path, _ = _arduino(tmp_path, rng)
    with pytest.raises(ValueError, match=r"'acc_x_furlong' is not an ahrskit column name"):
        io.load(path, columns={"acc_x_furlong": "AccX"})
    with pytest.raises(ValueError, match=r"acc_x_g='Nope': no such column"):
        io.load(path, columns={"acc_x_g": "Nope"})


BROKEN = """t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2
0.00,0.1,0,0,0,0,9.8
0.01,0.1,0,0,0,0,9.8
0.02,0.1,0,0,0,0,9.80.03,0.1,0,0,0,0,9.8
0.04,0.1,0,0,0,0,9.8
0.05,0.1,0,
*** RESET *** MPU9250 ready
#0.06,0.1,0,0,0,0,9.8
0.07,0.1,0,0,0,0,9.8
0.07,0.1,0,0,0,0,9.8
0.09,0.1,0,0,0,0,9.8
"""


def test_broken_rows_are_reported_and_the_rest_kept(tmp_path):
    path = tmp_path / "serial.csv"
    path.write_text(BROKEN)
    rec = io.load(path)
    assert np.allclose(rec.t_s, [0.0, 0.01, 0.04, 0.07, 0.09])
    skipped = {s.line: s.reason for s in rec.meta["load_report"].skipped}
    assert set(skipped) == {4, 6, 7, 8, 10}
    assert "glued" in skipped[4] and "cut short" in skipped[6]
    assert "fields" in skipped[7] or "not a number" in skipped[7]
    assert "'#'" in skipped[8]  # a data row starting with '#' is not dropped silently
    assert "repeats" in skipped[10]
    json.dumps(rec.meta["load_report"].to_dict())  # plain JSON
    with pytest.raises(ValueError, match=r"serial\.csv: line 4: .*glued.*strict"):
        io.load(path, strict=True)


def test_text_cell_and_nan_are_skipped_with_their_column(tmp_path):
    path = tmp_path / "text.csv"
    path.write_text("t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_g,acc_y_g,acc_z_g,note\n"
                    "0,0,0,0,0,0,1,ok\n0.01,0,x1,0,0,0,1,ok\n0.02,0,nan,0,0,0,1,\n"
                    "0.03,0,0,0,0,0,1,fine\n")
    rec = io.load(path)
    assert len(rec) == 2
    reasons = [s.reason for s in rec.meta["load_report"].skipped]
    assert "column 'gyr_y_rad_s': not a number ('x1')" in reasons[0]
    assert "gyr_y_rad_s' is NaN" in reasons[1]
    assert rec.meta["load_report"].ignored == ["note"]


def test_time_out_of_order_keeps_the_longest_increasing_run(tmp_path):
    rows = "\n".join(f"{t},0,0,0,0,0,9.8" for t in (0, 1, 2, 100, 3, 4, 5))
    path = tmp_path / "jump.csv"
    path.write_text("t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2\n"
                    + rows + "\n")
    rec = io.load(path)
    assert rec.t_s.tolist() == [0, 1, 2, 3, 4, 5]
    [skip] = rec.meta["load_report"].skipped
    assert skip.line == 5 and "out of order" in skip.reason


def test_zero_magnetometer_rows_are_counted_not_changed(tmp_path, rng):
    t, gyr, acc, mag = _samples(rng)
    mag[:2] = 0.0
    rec = io.load(_write(tmp_path / "z.csv", XIO, np.column_stack([t, gyr / DEG, acc / 9.80665,
                                                                   mag])))
    assert rec.meta["load_report"].mag_zero_rows == 2
    assert np.all(rec.mag[:2] == 0)
    assert any("(0, 0, 0)" in line for line in rec.meta["load_report"].summary())


def test_status_overflow_bit_gives_mag_valid(tmp_path, rng):
    t, gyr, acc, mag = _samples(rng, 4)
    path = tmp_path / "s.csv"
    with io.open_writer(path, device=None, rate_hz=100.0) as w:
        w.append(t, gyr, acc, mag, seq=np.arange(4), status=np.array([1, 3, 0, 2]))
    rec = io.load(path)
    assert rec.mag_valid.tolist() == [True, False, True, False]
    assert rec.meta["load_report"].mag_invalid_rows == 2


def test_latin1_and_binary_files(tmp_path):
    latin = tmp_path / "latin.csv"
    latin.write_bytes(b"t_s,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,acc_x_g,acc_y_g,acc_z_g,T \xb0C\n"
                      b"0,0,0,0,0,0,1,21\n")
    rec = io.load(latin)
    assert "Latin-1" in rec.meta["load_report"].assumed[0]
    assert rec.meta["load_report"].ignored == ["T °C"]
    binary = tmp_path / "bin.csv"
    binary.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ValueError, match=r"bin\.csv: a binary file"):
        io.load(binary)


def test_hdf5_and_mat_damage_is_a_value_error_naming_the_file(tmp_path):
    empty = tmp_path / "empty.mat"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match=r"empty\.mat"):
        io.load(empty)
    text = tmp_path / "text.hdf5"
    with h5py.File(text, "w") as f:
        f["imu_gyr"] = np.array([b"a", b"b"])
        f.attrs["sampling_rate"] = 100.0
    with pytest.raises(ValueError, match=r"text\.hdf5: dataset 'imu_gyr' holds"):
        io.load(text)
    group = tmp_path / "group.hdf5"
    with h5py.File(group, "w") as f:
        f.create_group("imu_gyr")
        f.attrs["sampling_rate"] = 100.0
    with pytest.raises(ValueError, match=r"group\.hdf5: 'imu_gyr' is a group"):
        io.load(group)


@pytest.mark.parametrize("suffix", [".h5", ".csv"])
def test_save_keeps_reference_movement_and_mag_valid(tmp_path, rng, suffix):
    t, gyr, acc, mag = _samples(rng, 6)
    quat = np.tile([1.0, 0, 0, 0], (6, 1))
    quat[2] = np.nan  # reference lost
    rec = Recording(gyr=gyr, acc=acc, mag=mag, t_s=t, quat_ref=quat,
                    movement=np.arange(6) > 2, mag_valid=np.arange(6) != 1,
                    meta={"device": {"name": "MPU9250"}, "note": "bench"})
    path = io.save(tmp_path / f"rec{suffix}", rec)
    back = io.load(path)
    assert np.array_equal(back.gyr, gyr) and np.array_equal(back.t_s, t)
    assert np.array_equal(back.quat_ref, quat, equal_nan=True)
    assert back.movement.tolist() == rec.movement.tolist()
    assert back.mag_valid.tolist() == rec.mag_valid.tolist()
    assert back.meta["note"] == "bench" and back.meta["device"] == {"name": "MPU9250"}
    with pytest.raises(ValueError, match="overwrite"):
        io.save(path, rec)


def test_folders_pick_up_every_readable_format(tmp_path, rng):
    t, gyr, acc, mag = _samples(rng, 5)
    rec = Recording(gyr=gyr, acc=acc, mag=mag, t_s=t)
    for name in ("a.h5", "b.csv", "c.hdf5"):
        io.save(tmp_path / name, rec)
    (tmp_path / "notes.txt").write_text("not a recording")
    assert [p.name for p in io.expand_paths([tmp_path])] == ["a.h5", "b.csv", "c.hdf5"]
