"""Public API: shapes, conventions, and clear errors for bad input."""

import numpy as np
import pytest

import ahrskit


def _still(n=50):
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    return np.zeros((n, 3)), acc, np.tile([0.0, 20.0, -40.0], (n, 1))


def test_estimate_shapes_and_fields():
    gyr, acc, mag = _still()
    est = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0)
    assert est.quat.shape == (50, 4) and est.euler.shape == (50, 3)
    assert est.method == "mekf" and est.frame == "ENU"  # the default method
    assert np.allclose(est.quat[-1], [1, 0, 0, 0], atol=1e-6)
    assert set(est.diagnostics) >= {"gyr_bias", "rest", "mag_disturbed", "sigma_att"}
    assert np.allclose(est.t_s, np.arange(50) / 100.0)
    paper = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method="paper-ekf")
    assert set(paper.diagnostics) >= {"acc_roll", "acc_pitch", "mag_yaw", "sigma_att"}


def test_ned_output():
    gyr, acc, mag = _still()
    enu = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0)
    ned = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, frame="NED")
    # flat, face up, x east: in NED (body x-forward, y-right, z-down) yaw 90°, roll 0
    assert np.allclose(ned.euler_deg[-1], [0.0, 0.0, 90.0], atol=1e-4)
    assert np.allclose(enu.euler_deg[-1], [0.0, 0.0, 0.0], atol=1e-4)
    assert np.allclose(ned.heading_deg, enu.heading_deg, atol=1e-9)
    assert not np.allclose(enu.quat, ned.quat)
    stream = ahrskit.Estimator(rate_hz=100.0, frame="NED")
    assert np.allclose(stream.update(gyr[0], acc[0], mag[0]), ned.quat[0])


def test_timestamps_equal_rate():
    gyr, acc, mag = _still()
    a = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0)
    b = ahrskit.estimate(gyr, acc, mag, t_s=np.arange(50) / 100.0)
    assert np.allclose(a.quat, b.quat)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"gyr": np.zeros((5, 2))}, r"gyr must have shape \(N, 3\)"),
        ({"acc": np.zeros((4, 3))}, "lengths must match"),
        ({"gyr": np.full((50, 3), np.nan)}, "NaN"),
        ({"gyr": np.full((50, 3), 90.0)}, "°/s"),
        ({"acc": np.tile([0, 0, 1.0], (50, 1))}, "g"),
        ({"mag": np.tile([0, 0.2, -0.4], (50, 1))}, "µT"),
        ({"method": "kalman"}, "unknown method 'kalman'"),
        ({"preset": "fast"}, "no preset 'fast'"),
        ({"gyro_noise": 1.0}, "unknown parameter"),
        ({"rate_hz": -5.0}, "positive"),
        ({"rate_hz": None}, "exactly one of rate_hz"),
        ({"rate_hz": None, "t_s": np.r_[0.0, 0.02, 0.01, np.arange(3, 50) / 100]},
         "increase strictly"),
        ({"frame": "NWU"}, "unknown earth frame"),
    ],
)
def test_bad_input_raises_clear_value_error(kwargs, message):
    gyr, acc, mag = _still()
    args = {"gyr": gyr, "acc": acc, "mag": mag, "rate_hz": 100.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        ahrskit.estimate(args.pop("gyr"), args.pop("acc"), args.pop("mag"), **args)


def test_streaming_bad_input():
    est = ahrskit.Estimator(rate_hz=100.0)
    with pytest.raises(ValueError, match="shape"):
        est.update([0.0, 0.0], [0.0, 0.0, 9.8])
    with pytest.raises(ValueError, match="dt"):
        est.update([0.0, 0.0, 0.0], [0.0, 0.0, 9.8], dt=0.0)
    with pytest.raises(ValueError, match="rate_hz"):
        ahrskit.Estimator(rate_hz=0.0)


def test_without_magnetometer_yaw_is_gyro_only():
    n = 200
    gyr = np.tile([0.0, 0.0, 0.1], (n, 1))
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    est = ahrskit.estimate(gyr, acc, rate_hz=100.0, method="paper-ekf")
    assert est.euler[-1, 2] == pytest.approx(0.1 * n / 100.0, rel=1e-9)
    assert np.all(np.isnan(est.diagnostics["mag_yaw"]))


@pytest.mark.parametrize(("scale", "fix"), [(1e3, r"milliseconds\? divide by 1000"),
                                            (1e6, r"microseconds\? divide by 1e6"),
                                            (1e9, r"nanoseconds\? divide by 1e9")])
def test_timestamps_in_another_unit_name_the_fix(scale, fix):
    gyr, acc, mag = _still()
    with pytest.raises(ValueError, match=fix):
        ahrskit.estimate(gyr, acc, mag, t_s=np.arange(50) / 100.0 * scale)
    if scale == 1e3:
        with pytest.raises(ValueError, match=r"median step 10\.0: milliseconds\? divide by 1000"):
            ahrskit.estimate(gyr, acc, mag, t_s=np.arange(50) * 10.0)


def test_datetime64_timestamps_are_seconds_since_the_first():
    gyr, acc, mag = _still()
    stamps = np.datetime64("2026-12-16T17:00:00") + np.arange(50) * np.timedelta64(10, "ms")
    est = ahrskit.estimate(gyr, acc, mag, t_s=stamps)
    assert np.allclose(est.t_s, np.arange(50) / 100.0, atol=1e-12)
    assert np.allclose(est.quat, ahrskit.estimate(gyr, acc, mag, rate_hz=100.0).quat)
    with pytest.raises(ValueError, match="NaT"):
        ahrskit.estimate(gyr, acc, mag, t_s=np.r_[stamps[:-1], np.datetime64("NaT")])
