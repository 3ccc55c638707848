"""A clipped gyro (a fast turn beyond the full scale) is flagged and trusted less."""

from __future__ import annotations

import math

import numpy as np

import ahrskit
from ahrskit.io import Recording

from ._motion import ideal_imu, integrate_body_rates

FULL_SCALE_RAD_S = math.radians(2000.0)


def _fast_turn(seed: int = 3):
    """10 s at 100 Hz: a 0.5-s yaw turn peaking at 40 rad/s (10 rad in all), read by a
    ±2000 °/s gyro (34.9 rad/s): 11 samples clipped, 0.56 rad of turn lost."""
    rng = np.random.default_rng(seed)
    dt, n = 0.01, 1000
    t = np.arange(n) * dt
    rates = np.zeros((n, 3))
    turn = (t >= 3.0) & (t < 3.5)
    rates[turn, 2] = 40.0 * np.sin(np.pi * (t[turn] - 3.0) / 0.5) ** 2
    rates[:, 0] = 0.2 * np.sin(0.5 * t)
    q = integrate_body_rates(np.array([1.0, 0.0, 0.0, 0.0]), rates, dt)
    acc, mag = ideal_imu(q)
    gyr = np.clip(rates + rng.normal(0, 0.003, rates.shape), -FULL_SCALE_RAD_S, FULL_SCALE_RAD_S)
    return (gyr, acc + rng.normal(0, 0.05, acc.shape), mag + rng.normal(0, 0.3, mag.shape),
            ahrskit.Estimate(quat=q, method="truth", params=None))


def _rms_heading_error_after_turn_deg(est, truth):
    d = (est.heading_deg - truth.heading_deg + 180.0) % 360.0 - 180.0
    return float(np.sqrt(np.mean(d[350:] ** 2)))


def test_clipped_samples_are_flagged_from_the_range_or_the_device():
    gyr, acc, mag, _ = _fast_turn()
    assert ahrskit.estimate(gyr, acc, mag, rate_hz=100.0).gyro_clipped is None
    est = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, gyro_range_rad_s=FULL_SCALE_RAD_S)
    assert est.gyro_clipped_count == 11
    assert np.all(np.abs(gyr[est.gyro_clipped]).max(axis=1) >= 0.995 * FULL_SCALE_RAD_S)
    rec = Recording(gyr=gyr, acc=acc, mag=mag, rate_hz=100.0,
                    meta={"device": {"name": "MPU9250", "gyro_range_dps": 2000}})
    np.testing.assert_array_equal(ahrskit.estimate(rec).gyro_clipped, est.gyro_clipped)


def test_paper_ekf_trusts_a_clipped_gyro_less_and_recovers_its_heading_sooner():
    """Measured: RMS heading error over the 6.5 s after the turn 10.1° without the range,
    1.9° with it (the magnetometer corrects the lost turn within about a second)."""
    gyr, acc, mag, truth = _fast_turn()
    plain = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method="paper-ekf")
    told = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method="paper-ekf",
                            gyro_range_rad_s=FULL_SCALE_RAD_S)
    assert told.params.gyr_range_rad_s == FULL_SCALE_RAD_S
    without = _rms_heading_error_after_turn_deg(plain, truth)
    with_range = _rms_heading_error_after_turn_deg(told, truth)
    assert without > 5.0 and with_range < 0.4 * without
    # samples that do not clip are not touched: the same bits before the turn
    np.testing.assert_array_equal(told.quat[:300], plain.quat[:300])
