"""``ahrskit calibrate FILE --kind ...`` and calibrate_recording."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ahrskit.calibration import (
    CaptureWarning,
    ImuCalibration,
    UnfitCaptureError,
    as_calibration,
    calibrate_recording,
)
from ahrskit.cli.main import main
from ahrskit.conventions import STANDARD_GRAVITY_M_S2 as G
from ahrskit.io import Recording

RATE = 50.0
HARD_IRON = np.array([10.0, -30.0, 5.0])
SOFT = np.array([[1.05, 0.1, 0.0], [0.1, 0.95, -0.12], [0.0, -0.12, 1.0]])
EARTH = 40.0 * np.array([0.0, np.cos(0.9), -np.sin(0.9)])
DEVICE = {
    "name": "MPU9250",
    "gyro_range_dps": 250,
    "accel_range_g": 2,
    "mag_bits": 16,
    "mag_asa": [128, 128, 128],
}


def tumble_recording(rng, n=800, planar=False):
    if planar:
        rot = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi, (n, 1)))
    else:
        rot = Rotation.random(n, random_state=rng)
    u = rot.inv().apply(EARTH)
    mag = u @ SOFT.T + HARD_IRON + rng.normal(scale=0.2, size=(n, 3))
    acc = rot.inv().apply([0.0, 0.0, G])
    gyr = rng.normal(scale=0.5, size=(n, 3))
    return Recording(
        gyr=gyr, acc=acc, mag=mag, rate_hz=RATE, name="tumble", meta={"device": DEVICE}
    )


def write(path, rec):
    from ahrskit.io import open_writer

    with open_writer(path, device=DEVICE, rate_hz=rec.rate_hz) as w:
        w.append(rec.time_s, rec.gyr, rec.acc, rec.mag)
    return path


def still_recording(rng, seconds=6.0):
    n = int(seconds * RATE)
    gyr = np.array([0.01, -0.02, 0.005]) + rng.normal(scale=0.002, size=(n, 3))
    acc = np.array([0.1, -0.1, G + 0.05]) + rng.normal(scale=0.02, size=(n, 3))
    return Recording(gyr=gyr, acc=acc, rate_hz=RATE, name="still")


def test_calibrate_recording_each_kind(rng):
    cal = calibrate_recording(tumble_recording(rng), "mag")
    assert cal.mag.method == "ellipsoid" and cal.quality["mag"].fit_ok
    assert np.linalg.norm(cal.mag.hard_iron_ut - HARD_IRON) < 0.5
    assert cal.device == DEVICE
    assert not cal.gyro_offset_rad_s.any()  # only the sensor asked for
    gyro = calibrate_recording(still_recording(rng), "gyro")
    assert np.allclose(gyro.gyro_offset_rad_s, [0.01, -0.02, 0.005], atol=1e-3)
    flat = calibrate_recording(still_recording(rng), "accel", "mean")
    assert np.allclose(flat.accel_offset_m_s2, [0.1, -0.1, 0.05], atol=0.01)
    with pytest.raises(ValueError, match="does not apply to kind 'gyro'"):
        calibrate_recording(still_recording(rng), "gyro", "ellipsoid")
    with pytest.raises(ValueError, match="unknown calibration kind"):
        calibrate_recording(still_recording(rng), "baro")
    with pytest.raises(ValueError, match="no magnetometer"):
        calibrate_recording(still_recording(rng), "mag")


@pytest.mark.parametrize("suffix", [".csv", ".h5"])
def test_cli_mag_writes_a_calibration_estimate_accepts(tmp_path, rng, capsys, suffix):
    rec_path = write(tmp_path / f"tumble{suffix}", tumble_recording(rng))
    out = tmp_path / "calib.json"
    status = main(["calibrate", str(rec_path), "--kind", "mag", "--out", str(out), "--json"])
    assert status == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["quality"]["fit_ok"] is True
    assert doc["quality"]["metrics"]["norm_std_percent"] < 1.0
    cal = as_calibration(out)
    assert isinstance(cal, ImuCalibration)
    assert np.linalg.norm(cal.mag.hard_iron_ut - HARD_IRON) < 0.5
    assert cal.device["name"] == "MPU9250"


def test_cli_plots_and_text_report(tmp_path, rng, capsys):
    rec_path = write(tmp_path / "tumble.csv", tumble_recording(rng, n=300))
    plots = tmp_path / "plots"
    status = main(
        [
            "calibrate",
            str(rec_path),
            "--kind",
            "mag",
            "--method",
            "minmax",
            "--out",
            str(tmp_path / "c.json"),
            "--plot",
            str(plots),
        ]
    )
    assert status == 1  # written, but min/max cannot undo the full soft iron: doubtful
    text = capsys.readouterr()
    assert "verdict:" in text.out and "norm_std_percent" in text.out
    assert "warning:" in text.err  # min/max leaves the full soft iron's error: said so
    assert (plots / "magnetometer.png").stat().st_size > 1000
    assert (plots / "coverage.png").is_file()


def test_cli_unfit_capture_exits_2_and_writes_nothing(tmp_path, rng, capsys):
    rec_path = write(tmp_path / "flat.csv", tumble_recording(rng, planar=True))
    out = tmp_path / "c.json"
    status = main(["calibrate", str(rec_path), "--kind", "mag", "--out", str(out), "--json"])
    assert status == 2
    doc = json.loads(capsys.readouterr().out)
    assert doc["quality"]["fit_ok"] is False and doc["out"] is None
    assert any("rotate" in a for a in doc["quality"]["advice"])
    assert not out.exists()
    with pytest.raises(UnfitCaptureError):
        calibrate_recording(tumble_recording(rng, planar=True), "mag")


def test_cli_bad_usage_is_exit_2(tmp_path, rng, capsys):
    rec_path = write(tmp_path / "tumble.csv", tumble_recording(rng, n=100))
    assert main(["calibrate", str(rec_path)]) == 2
    assert "--kind" in capsys.readouterr().err
    assert main(["calibrate", "--kind", "mag"]) == 2
    assert main(["calibrate", str(tmp_path / "none.csv"), "--kind", "mag"]) == 2
    assert main(["calibrate", str(rec_path), "--kind", "gyro", "--method", "diagonal"]) == 2


def test_cli_gyro_on_a_short_still_warns_in_the_report(tmp_path, rng, capsys):
    rec = still_recording(rng, seconds=1.5)
    rec_path = tmp_path / "still.csv"
    from ahrskit.io import open_writer

    with open_writer(rec_path, device=None, rate_hz=RATE) as w:
        w.append(rec.time_s, rec.gyr, rec.acc)
    status = main(
        ["calibrate", str(rec_path), "--kind", "gyro", "--out", str(tmp_path / "g.json"), "--json"]
    )
    assert status == 1  # written, doubtful: the same rule as for every kind
    doc = json.loads(capsys.readouterr().out)
    assert doc["quality"]["fit_ok"] is False and (tmp_path / "g.json").is_file()
    assert any("still" in w for w in doc["warnings"])
    with pytest.warns(CaptureWarning):
        calibrate_recording(rec, "gyro")


def test_device_options_dispatch_to_the_guided_procedure(monkeypatch):
    import ahrskit.cli.calibrate_device as device

    seen = {}

    def fake_run(args):
        seen["args"] = args
        return 7

    monkeypatch.setattr(device, "run", fake_run)
    assert main(["calibrate", "--simulate", "--out", "x.json"]) == 7
    assert seen["args"].simulate and seen["args"].out == "x.json" and seen["args"].file is None
    assert main(["calibrate", "--i2c-bus", "1"]) == 7
    assert seen["args"].i2c_bus == 1


def test_cli_accel_six_positions(tmp_path, rng, capsys):
    faces = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], float)
    bias = np.array([0.2, -0.1, 0.15])
    acc, gyr = [], []
    for k, face in enumerate(faces):
        acc.append(G * face * 1.01 + bias + rng.normal(scale=0.02, size=(100, 3)))
        gyr.append(rng.normal(scale=0.002, size=(100, 3)))
        if k < 5:  # a turn between poses
            acc.append(G * face + rng.normal(scale=2.0, size=(40, 3)))
            gyr.append(np.full((40, 3), 1.0))
    rec = Recording(gyr=np.vstack(gyr), acc=np.vstack(acc), rate_hz=RATE)
    path = tmp_path / "six.csv"
    from ahrskit.io import open_writer

    with open_writer(path, device=None, rate_hz=RATE) as w:
        w.append(rec.time_s, rec.gyr, rec.acc)
    out = tmp_path / "a.json"
    assert main(["calibrate", str(path), "--kind", "accel", "--out", str(out), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["quality"]["metrics"]["n_poses"] == 6
    cal = as_calibration(out)
    assert np.allclose(cal.accel_offset_m_s2, bias, atol=0.01)
    assert np.allclose(np.diag(cal.accel_matrix), 1 / 1.01, atol=1e-3)


def _calibrate(*argv):
    return main(["calibrate", *map(str, argv)])


def test_cli_mag_diagonal_is_accepted_as_documented(tmp_path, rng, capsys):
    rec_path = write(tmp_path / "tumble.csv", tumble_recording(rng))
    out = tmp_path / "d.json"
    status = _calibrate(rec_path, "--kind", "mag", "--method", "diagonal", "--out", out, "--json")
    doc = json.loads(capsys.readouterr().out)
    assert doc["quality"]["method"] == "diagonal" and status in (0, 1)
    assert as_calibration(out).mag.method == "diagonal"


def test_one_plane_capture_with_diagonal_is_refused_quoting_no_false_precision(tmp_path, rng):
    """The probe: one plane with "diagonal" was fitted, its warning quoting ±8.6 µT of
    hard-iron uncertainty for an actual error of 109 µT."""
    from ahrskit.calibration import fit_magnetometer

    flat = tumble_recording(rng, planar=True)
    with pytest.raises(UnfitCaptureError) as err:
        calibrate_recording(flat, "mag", "diagonal")
    advice = " ".join(err.value.report.advice)
    assert "one plane" in advice and "not determined" in advice and "±" not in advice
    with pytest.warns(CaptureWarning, match="as much as the field itself"):
        cal = fit_magnetometer(flat.mag, "diagonal", strict=False)
    assert not cal.report.fit_ok
    assert cal.report.metrics["hard_iron_std_ut"] == np.inf
    rec_path = write(tmp_path / "flat.csv", flat)
    assert (
        _calibrate(rec_path, "--kind", "mag", "--method", "diagonal", "--out", tmp_path / "x.json")
        == 2
    )
    assert not (tmp_path / "x.json").exists()


def test_cli_prints_the_fitted_values(tmp_path, rng, capsys):
    rec_path = write(tmp_path / "tumble.csv", tumble_recording(rng))
    assert _calibrate(rec_path, "--kind", "mag", "--out", tmp_path / "a.json") == 0
    text = capsys.readouterr().out
    line = next(x for x in text.splitlines() if x.strip().startswith("hard_iron_ut"))
    printed = np.array(line.split("[")[1].rstrip("]").split(), dtype=float)
    assert np.allclose(printed, as_calibration(tmp_path / "a.json").mag.hard_iron_ut, atol=1e-5)
    assert "soft_iron_unitless" in text and "field_ut" in text
    assert _calibrate(rec_path, "--kind", "mag", "--out", tmp_path / "b.json", "--json") == 0
    fitted = json.loads(capsys.readouterr().out)["fitted"]
    assert np.linalg.norm(np.array(fitted["hard_iron_ut"]) - HARD_IRON) < 0.5
    rec = still_recording(rng)
    path = tmp_path / "still.csv"
    from ahrskit.io import open_writer

    with open_writer(path, device=None, rate_hz=RATE) as w:
        w.append(rec.time_s, rec.gyr, rec.acc)
    assert _calibrate(path, "--kind", "gyro", "--out", tmp_path / "g.json", "--json") == 0
    fitted = json.loads(capsys.readouterr().out)["fitted"]
    assert np.allclose(fitted["gyro_offset_rad_s"], [0.01, -0.02, 0.005], atol=1e-3)


def test_cli_one_exit_rule_for_a_doubtful_capture(tmp_path, rng, capsys):
    """The probe: an "unfit" flat-still accel calibration exited 0, an unfit mag one 2.
    Now: written and doubtful → 1, for every kind; undetermined → 2, nothing written."""
    rec = still_recording(rng)
    shaken = rec.gyr + rng.normal(scale=0.05, size=rec.gyr.shape)  # the device moved
    path = tmp_path / "shaken.csv"
    from ahrskit.io import open_writer

    with open_writer(path, device=None, rate_hz=RATE) as w:
        w.append(rec.time_s, shaken, rec.acc)
    out = tmp_path / "a.json"
    assert _calibrate(path, "--kind", "accel", "--method", "mean", "--out", out, "--json") == 1
    doc = json.loads(capsys.readouterr().out)
    assert doc["quality"]["fit_ok"] is False and out.is_file()


def test_cli_json_with_plot_prints_only_json(tmp_path, rng, capsys):
    rec = still_recording(rng)
    path = tmp_path / "still.csv"
    from ahrskit.io import open_writer

    with open_writer(path, device=None, rate_hz=RATE) as w:
        w.append(rec.time_s, rec.gyr, rec.acc)
    argv = (path, "--kind", "gyro", "--out", tmp_path / "g.json", "--plot", tmp_path / "p")
    assert _calibrate(*argv, "--json") == 0
    doc = json.loads(capsys.readouterr().out)  # nothing before or after the JSON
    assert any("magnetometer only" in w for w in doc["warnings"])


def test_cli_out_checked_before_work_and_never_overwritten(tmp_path, rng, capsys, monkeypatch):
    rec_path = write(tmp_path / "tumble.csv", tumble_recording(rng, n=300))
    import ahrskit.io

    def no_load(path):
        raise AssertionError("the recording was read before --out was checked")

    monkeypatch.setattr(ahrskit.io, "load", no_load)
    missing = tmp_path / "no" / "such" / "c.json"
    assert _calibrate(rec_path, "--kind", "mag", "--out", missing) == 2
    assert "does not exist" in capsys.readouterr().err
    assert _calibrate(rec_path, "--kind", "mag", "--out", tmp_path) == 2
    assert "is a folder" in capsys.readouterr().err
    existing = tmp_path / "mine.json"
    existing.write_text("yesterday's calibration", encoding="utf-8")
    assert _calibrate(rec_path, "--kind", "mag", "--out", existing) == 2
    assert "--force" in capsys.readouterr().err
    assert existing.read_text(encoding="utf-8") == "yesterday's calibration"
    monkeypatch.undo()
    status = _calibrate(rec_path, "--kind", "mag", "--out", existing, "--force", "--json")
    assert status in (0, 1)
    assert as_calibration(existing).mag is not None
