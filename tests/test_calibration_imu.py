"""ImuCalibration: the model, apply/apply_counts, JSON round trips, export layouts."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ahrskit import sensors
from ahrskit.calibration import (
    GyroCalibration,
    ImuCalibration,
    MagCalibration,
    QualityReport,
    as_calibration,
)

finite = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)
#: Offsets within what a chip can have (see ahrskit.calibration.sanity).
gyro_offsets = arrays(np.float64, 3, elements=st.floats(-0.4, 0.4))
accel_offsets = arrays(np.float64, 3, elements=st.floats(-2.5, 2.5))


@st.composite
def spd_matrices(draw, spread=0.2):
    """Well-conditioned symmetric positive-definite 3×3 matrices (eigenvalues ≥ 1 − 3 spread)."""
    a = draw(arrays(np.float64, (3, 3), elements=st.floats(-spread, spread)))
    return np.eye(3) + 0.5 * (a + a.T)


@st.composite
def mag_calibrations(draw):
    s = draw(spd_matrices())
    field = draw(st.one_of(st.none(), st.floats(5.0, 100.0)))
    return MagCalibration(draw(vec3), s, field, draw(st.sampled_from(["ellipsoid", "minmax"])))


def example_calibration(rng) -> ImuCalibration:
    mag = MagCalibration(
        rng.normal(size=3) * 20,
        np.eye(3) + 0.05 * (lambda a: a + a.T)(rng.normal(size=(3, 3))),
        48.0,
        "ellipsoid",
        QualityReport("mag", "ellipsoid", True, "Good fit.", (), {"norm_std_percent": 0.6}),
    )
    return ImuCalibration(
        gyro_offset_rad_s=rng.normal(size=3) * 0.02,
        accel_offset_m_s2=rng.normal(size=3) * 0.1,
        accel_matrix=np.diag([1.01, 0.99, 1.002]),
        mag=mag,
        gyro_temp_coeff_rad_s_per_c=rng.normal(size=3) * 1e-4,
        gyro_temp_ref_c=31.5,
        device=sensors.device("MPU9250", gyro_range_dps=500),
        quality={"gyro": QualityReport("gyro", "mean", False, "Doubtful.", ("hold still",), {})},
        meta={"source": "test"},
    )


def test_apply_is_the_stated_model(rng):
    cal = example_calibration(rng)
    gyr, acc, mag = rng.normal(size=(3, 20, 3)) * np.array([0.5, 9.0, 40.0])[:, None, None]
    g, a, m = cal.apply(gyr, acc, mag)
    assert np.allclose(g, gyr - cal.gyro_offset_rad_s)
    assert np.allclose(a, (cal.accel_matrix @ (acc - cal.accel_offset_m_s2).T).T)
    assert np.allclose(m, (cal.mag.soft_iron @ (mag - cal.mag.hard_iron_ut).T).T)
    # one sample (3,) gives (3,); None stays None
    g1, a1, m1 = cal.apply(gyr=gyr[0])
    assert g1.shape == (3,) and np.allclose(g1, g[0]) and a1 is None and m1 is None
    # the temperature slope: b(T) = b + k (T - T0)
    g_t, _, _ = cal.apply(gyr, temperature_c=41.5)
    assert np.allclose(g_t, gyr - cal.gyro_offset_rad_s - 10.0 * cal.gyro_temp_coeff_rad_s_per_c)
    temps = np.linspace(20, 40, 20)
    g_n, _, _ = cal.apply(gyr, temperature_c=temps)
    expected = gyr - cal.gyro_offset_rad_s - np.outer(temps - 31.5, cal.gyro_temp_coeff_rad_s_per_c)
    assert np.allclose(g_n, expected)


def test_apply_without_a_magnetometer_calibration_passes_mag_through(rng):
    cal = ImuCalibration(gyro_offset_rad_s=[0.01, 0.0, 0.0])
    mag = rng.normal(size=(5, 3)) * 30
    assert np.array_equal(cal.apply(mag=mag)[2], mag)


def test_apply_rejects_bad_samples(rng):
    cal = example_calibration(rng)
    with pytest.raises(ValueError, match=r"gyr must have shape \(N, 3\)"):
        cal.apply(gyr=np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        cal.apply(acc=np.array([0.0, np.nan, 9.8]))


def test_apply_counts_converts_then_applies(rng):
    cal = example_calibration(rng)
    cfg = sensors.device("MPU9250", gyro_range_dps=500)
    g_counts = rng.integers(-3000, 3000, size=(10, 3))
    a_counts = rng.integers(-3000, 3000, size=(10, 3))
    m_counts = rng.integers(-300, 300, size=(10, 3))
    si = sensors.counts_to_si(cfg, g_counts, a_counts, m_counts)
    expected = cal.apply(si.gyr, si.acc, si.mag)
    got = cal.apply_counts(cfg, g_counts, a_counts, m_counts)
    for x, y in zip(got, expected, strict=True):
        assert np.allclose(x, y)


def test_json_round_trip_of_a_full_calibration(tmp_path, rng):
    cal = example_calibration(rng)
    path = cal.save(tmp_path / "calib.json")
    doc = json.loads(path.read_text())
    assert doc["format"] == "ahrskit-calibration" and doc["version"] == 1
    assert doc["device"]["gyro_range_dps"] == 500
    for key in ("gyro_offset_rad_s", "accel_offset_m_s2", "accel_matrix_unitless"):
        assert key in doc
    assert set(doc["mag"]) >= {"hard_iron_ut", "soft_iron_unitless", "field_ut"}
    back = ImuCalibration.load(path)
    assert np.array_equal(back.gyro_offset_rad_s, cal.gyro_offset_rad_s)
    assert np.array_equal(back.accel_matrix, cal.accel_matrix)
    assert back.mag.allclose(cal.mag, rtol=0, atol=0)
    assert back.mag.report == cal.mag.report
    assert back.quality == cal.quality
    assert back.device == cal.device and back.meta == cal.meta
    assert back.gyro_temp_ref_c == 31.5
    assert back.to_dict() == cal.to_dict()


@settings(max_examples=40, deadline=None)
@given(
    mag=st.one_of(st.none(), mag_calibrations()),
    b_g=gyro_offsets,
    b_a=accel_offsets,
    m_a=spd_matrices(0.1),
)
def test_json_round_trip_property(mag, b_g, b_a, m_a):
    cal = ImuCalibration(gyro_offset_rad_s=b_g, accel_offset_m_s2=b_a, accel_matrix=m_a, mag=mag)
    back = ImuCalibration.from_dict(json.loads(json.dumps(cal.to_dict())))
    assert np.array_equal(back.gyro_offset_rad_s, b_g)
    assert np.array_equal(back.accel_offset_m_s2, b_a)
    assert np.array_equal(back.accel_matrix, m_a)
    assert (back.mag is None) == (mag is None)
    if mag is not None:
        assert back.mag.allclose(mag, rtol=0, atol=0) and back.mag.field_ut == mag.field_ut


@settings(max_examples=40, deadline=None)
@given(mag=mag_calibrations(), data=arrays(np.float64, (7, 3), elements=finite))
def test_fusion_and_matlab_layouts(mag, data):
    # Fusion: c = S (u - h)
    fusion = mag.to_fusion()
    s, h = np.array(fusion["soft_iron_matrix"]), np.array(fusion["hard_iron_offset"])
    assert np.allclose((s @ (data - h).T).T, mag.apply(data))
    assert MagCalibration.from_fusion(**fusion).allclose(mag, rtol=0, atol=0)
    # MATLAB magcal: C = (D - b) * A with samples as rows
    a, b = mag.to_matlab()
    assert a.shape == (3, 3) and b.shape == (1, 3)
    assert np.allclose((data - b) @ a, mag.apply(data))
    assert MagCalibration.from_matlab(a, b).allclose(mag, rtol=0, atol=0)


@settings(max_examples=40, deadline=None)
@given(offset=vec3, scale=arrays(np.float64, 3, elements=st.floats(0.5, 2.0)))
def test_minmax_layout_round_trip(offset, scale):
    mag = MagCalibration.from_minmax(offset, scale, 40.0)
    back = mag.to_minmax()
    assert np.array_equal(back["offset_ut"], offset) and np.array_equal(back["scale"], scale)
    u = np.array([[1.0, 2.0, 3.0]])
    assert np.allclose(mag.apply(u), scale * (u - offset))


def test_minmax_layout_refuses_a_full_soft_iron():
    full = MagCalibration(np.zeros(3), [[1.0, 0.1, 0.0], [0.1, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="off-diagonal"):
        full.to_minmax()


def test_load_errors_name_the_problem(tmp_path, rng):
    cal = example_calibration(rng).to_dict()
    cases = {
        "version": ({**cal, "version": 99}, "unsupported calibration version 99"),
        "format": ({**cal, "format": "other"}, "not an ahrskit calibration"),
        "unknown": ({**cal, "gyro_ofset_rad_s": [0, 0, 0]}, "unknown calibration keys"),
        "shape": ({**cal, "gyro_offset_rad_s": [0, 0]}, r"gyro_offset_rad_s must have shape"),
        "device": ({**cal, "device": {"name": "MPU1234"}}, "MPU1234"),
    }
    for name, (doc, match) in cases.items():
        p = tmp_path / f"{name}.json"
        p.write_text(json.dumps(doc))
        with pytest.raises(ValueError, match=match):
            ImuCalibration.load(p)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        ImuCalibration.load(bad)
    with pytest.raises(ValueError, match="cannot read"):
        ImuCalibration.load(tmp_path / "missing.json")


def test_as_calibration_accepts_every_form(tmp_path, rng):
    cal = example_calibration(rng)
    path = cal.save(tmp_path / "c.json")
    for obj in (cal, str(path), path, cal.to_dict()):
        assert np.array_equal(as_calibration(obj).gyro_offset_rad_s, cal.gyro_offset_rad_s)
    only_mag = as_calibration(cal.mag)
    assert only_mag.mag is cal.mag and not only_mag.gyro_offset_rad_s.any()
    gyro = GyroCalibration(np.array([0.1, 0.2, 0.3]), np.full(3, 1e-4))
    assert np.array_equal(as_calibration(gyro).gyro_offset_rad_s, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="calibration must be"):
        as_calibration(42)


def test_constructor_validates(rng):
    with pytest.raises(ValueError, match="singular"):
        ImuCalibration(accel_matrix=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="both"):
        ImuCalibration(gyro_temp_ref_c=20.0)
    with pytest.raises(ValueError, match="MagCalibration"):
        ImuCalibration(mag={"hard_iron_ut": [0, 0, 0]})


def test_estimate_accepts_a_calibration_file(tmp_path, rng):
    """``ahrskit.estimate(..., calibration=path)`` applies it before fusion (api.py)."""
    pytest.importorskip("ahrskit.filters.paper_ekf")
    import ahrskit

    n = 200
    bias = np.array([0.02, -0.01, 0.015])
    gyr = bias + rng.normal(scale=1e-3, size=(n, 3))
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1)) + rng.normal(scale=0.02, size=(n, 3))
    path = ImuCalibration(gyro_offset_rad_s=bias).save(tmp_path / "c.json")
    raw = ahrskit.estimate(gyr, acc, rate_hz=100.0, method="paper-ekf-6d")
    cal = ahrskit.estimate(gyr, acc, rate_hz=100.0, method="paper-ekf-6d", calibration=path)
    drift_raw = abs(raw.euler[-1, 2])
    drift_cal = abs(cal.euler[-1, 2])
    assert drift_raw > 0.02  # 2 s × 0.015 rad/s of uncorrected yaw rate
    assert drift_cal < 0.2 * drift_raw


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("accel_matrix_unitless", np.diag([1e6, 1.0, 1.0]).tolist(), "accel_matrix_unitless"),
        ("accel_matrix_unitless", (9.80665 * np.eye(3)).tolist(), r"data in g\?"),
        ("accel_matrix_unitless", (0.1 * np.eye(3)).tolist(), "far from identity"),
        ("accel_offset_m_s2", [9.81, 0.0, 0.0], "accel_offset_m_s2"),
        ("gyro_offset_rad_s", [0.0, 2.0, 0.0], "gyro_offset_rad_s"),
    ],
)
def test_implausible_calibration_json_is_refused_on_load(tmp_path, field, value, match):
    """The probe: an accelerometer matrix diag(1e6, 1, 1) was applied silently."""
    doc = ImuCalibration().to_dict()
    doc[field] = value
    path = tmp_path / "c.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ValueError, match=match):
        ImuCalibration.load(path)


@pytest.mark.parametrize(
    ("hard", "soft", "match"),
    [
        ([5000.0, 0.0, 0.0], np.eye(3), "hard_iron_ut"),
        ([0.0, 0.0, 0.0], np.diag([100.0, 1.0, 1.0]), "soft_iron_unitless"),
        ([0.0, 0.0, 0.0], np.diag([0.01, 1.0, 1.0]), "soft_iron_unitless"),
    ],
)
def test_implausible_magnetometer_calibration_is_refused(hard, soft, match):
    with pytest.raises(ValueError, match=match):
        MagCalibration(hard, soft)
    doc = ImuCalibration().to_dict()
    doc["mag"] = {"hard_iron_ut": hard, "soft_iron_unitless": np.asarray(soft).tolist()}
    with pytest.raises(ValueError, match=match):
        ImuCalibration.from_dict(doc)
