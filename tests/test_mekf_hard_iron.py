"""Online hard iron of ``mekf`` (filters/mekf/hard_iron.py) on simulated recordings.

A magnet attached to the sensor is a constant sensor-frame offset: under rotation the
filter estimates it and uses the field again; without rotation it cannot, and must leave
the calibration's offset (zero) in place.
"""

from __future__ import annotations

import numpy as np
import pytest

from ahrskit.filters import mekf
from tests.test_mekf import errors_deg, integrate, measure, run, smooth_rates

DT = 0.01
MAGNET_UT = np.array([12.0, -8.0, 6.0])


def rms(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


@pytest.fixture(scope="module")
def turning():
    """100 s of smooth turning (1 rad/s rms), a magnet attached from 30 s to 80 s."""
    rng = np.random.default_rng(11)
    n = 10000
    t = np.arange(n) * DT
    omega = smooth_rates(rng, n, DT, amp_rad_s=1.0)
    omega[t < 5.0] = 0.0
    q = integrate(omega, DT)
    gyr, acc, mag = measure(rng, q, omega, bias=(0.004, -0.003, 0.005), gyr_noise=3e-3,
                            acc_noise=2e-3, mag_noise=0.05, dt=DT)
    magnet = (t >= 30.0) & (t < 80.0)
    mag = mag + np.where(magnet[:, None], MAGNET_UT, 0.0)
    return t, q, gyr, acc, mag, magnet


def test_attached_magnet_is_estimated_and_the_field_used_again(turning):
    t, q, gyr, acc, mag, _ = turning
    est = run(gyr, acc, mag, DT)
    d = est.diagnostics
    late = (t > 45.0) & (t < 80.0)  # 15 s after the magnet came
    # the offset converges to the magnet's field and the heading is corrected again
    assert np.abs(d["mag_offset"][late] - MAGNET_UT).max() < 0.5
    assert d["mag_disturbed"][late].mean() < 0.05
    assert d["mag_offset_sigma"][late].max() < 0.3
    heading = errors_deg(est.quat, q)["heading"]
    without = run(gyr, acc, mag, DT, mag_offset_online=False)
    heading_without = errors_deg(without.quat, q)["heading"]
    assert rms(heading[late]) < 1.0
    assert rms(heading_without[late]) > 3.0 * rms(heading[late])
    # removed: back to the calibration's offset (exactly), not disturbed
    after = t > 83.0
    assert np.all(d["mag_offset"][after] == 0.0)
    assert d["mag_disturbed"][after].mean() < 0.01
    # nothing changes before the magnet
    before = t < 30.0
    assert np.all(d["mag_offset"][before] == 0.0)
    np.testing.assert_allclose(est.quat[before], without.quat[before], atol=1e-12)


def test_still_recording_keeps_the_calibration_offset():
    """At rest the offset is unobservable: a magnet attached then is flagged, not
    estimated; the offset in use stays the calibration's and the estimate stays put."""
    rng = np.random.default_rng(12)
    n = 6000
    t = np.arange(n) * DT
    omega = np.zeros((n, 3))
    q = integrate(omega, DT, q0=(0.9, 0.1, -0.2, 0.37))
    gyr, acc, mag = measure(rng, q, omega, gyr_noise=2e-4, acc_noise=2e-3, mag_noise=0.05,
                            dt=DT)
    clean_state = mekf.initial_state()
    mekf.batch(gyr, acc, mag, np.full(n, DT), mekf.DEFAULT, state=clean_state)
    estimate = mekf.STATE.unpack(clean_state)["mag_offset_estimate"]
    # µT: without rotation only R^T h + o is seen; o takes its share of the measurement
    # noise (by its random walk), well within its prior 1-σ of 0.3 µT
    assert np.abs(estimate).max() < 0.15
    mag[t >= 20.0] += MAGNET_UT
    est = run(gyr, acc, mag, DT)
    d = est.diagnostics
    assert np.all(d["mag_offset"] == 0.0)
    assert d["mag_disturbed"][t > 21.0].all()
    heading = errors_deg(est.quat, q)["heading"]
    assert np.abs(heading[t > 21.0] - heading[1999]).max() < 0.1  # held by the gyro


def test_offset_off_is_the_filter_without_it(turning):
    """``mag_offset_online=False``: the offset in use stays zero, σ reports nothing."""
    _, _, gyr, acc, mag, _ = turning
    d = run(gyr, acc, mag, DT, mag_offset_online=False).diagnostics
    assert np.all(d["mag_offset"] == 0.0)
    assert np.all(d["mag_offset_sigma"] == 0.0)
