"""ahrskit.sim noise terms: bias instability, rate random walk, unchanged seeds; random_motion."""

import math

import numpy as np
import pytest

from ahrskit import quaternion as quat
from ahrskit.calibration import allan
from ahrskit.sensors import device, si_to_counts
from ahrskit.sim import (
    ImuErrors,
    bias_instability,
    bias_instability_avar,
    random_motion,
    random_walk,
    simulate_imu,
    still_capture,
)
from ahrskit.sim.noise import FLICKER_FLOOR, flicker_correlation_s

DEG = math.pi / 180.0


@pytest.mark.parametrize("rate_hz", [10.0, 100.0, 1000.0])
def test_flicker_allan_deviation_is_flat_within_one_percent(rate_hz):
    taus = np.geomspace(1.0 / rate_hz, 1e4, 80)
    adev = np.sqrt(bias_instability_avar(taus, 2e-4, rate_hz))
    np.testing.assert_allclose(adev, FLICKER_FLOOR * 2e-4, rtol=0.01)


def test_flicker_correlation_times_three_per_decade_from_half_a_sample():
    t = flicker_correlation_s(100.0)
    assert t[0] <= 0.5 / 100.0 * 10 ** (1 / 3) and t[0] >= 0.5 / 100.0
    np.testing.assert_allclose(np.diff(np.log10(t)), 1 / 3)
    assert t[-1] == pytest.approx(1e5)


def test_simulated_bias_instability_has_its_analytic_allan_deviation():
    rate, b = 10.0, 1e-4
    x = bias_instability(72_000, rate, b, np.random.default_rng(2))
    res = allan(x, rate, taus=[0.1, 1.0, 10.0])
    expected = np.sqrt(bias_instability_avar(res.taus_s, b, rate))
    np.testing.assert_allclose(res.adev.mean(axis=1), expected, rtol=0.04)


def test_random_walk_allan_variance_is_k2_tau_over_3():
    rate, k = 10.0, 3e-5
    x = random_walk(72_000, rate, k, np.random.default_rng(4))
    assert np.all(x[0] == 0.0)
    res = allan(x, rate, taus=[1.0, 10.0])
    np.testing.assert_allclose(res.avar.mean(axis=1), k**2 * res.taus_s / 3, rtol=0.1)


def test_new_terms_zero_keep_the_documented_draws():
    """With the new terms zero, the draws (and so every existing seed's output) are as before."""
    cfg = device("MPU9250")
    errors = ImuErrors(gyr_noise_rad_s_sqrt_hz=1e-3, acc_noise_m_s2_sqrt_hz=0.01,
                       gyr_bias_rw_rad_s_sqrt_s=1e-4, gyr_bias_rad_s=(0.01, 0.0, -0.02))
    traj = random_motion(2.0, 100.0, np.random.default_rng(1))
    cap = simulate_imu(traj, cfg, errors, None, np.random.default_rng(9))
    rng = np.random.default_rng(9)
    gyr_noise, _acc_noise = rng.standard_normal((201, 3)), rng.standard_normal((201, 3))
    steps = rng.standard_normal((201, 3)) * 1e-4 / 10.0
    steps[0] = 0.0
    bias = np.asarray(errors.gyr_bias_rad_s) + np.cumsum(steps, axis=0)
    gyr = traj.gyr_true + bias + 1e-3 * 10.0 * gyr_noise
    np.testing.assert_array_equal(cap.gyr_bias_rad_s, bias)
    np.testing.assert_array_equal(cap.gyr_counts, si_to_counts(cfg, gyr, cap.si().acc, None).gyr)
    assert rng.standard_normal() == np.random.default_rng(9).standard_normal(1810)[-1]


def test_still_capture_carries_drifting_biases_of_both_sensors():
    errors = ImuErrors(gyr_bias_instability_rad_s=1e-3, acc_bias_instability_m_s2=1e-2,
                       acc_bias_rw_m_s2_sqrt_s=1e-3)
    cap = still_capture(device("MPU6050"), errors, None, np.random.default_rng(0), n=2000,
                        rate_hz=100.0)
    assert cap.acc_bias_m_s2.shape == (2000, 3)
    assert np.std(cap.gyr_bias_rad_s) > 1e-4 and np.std(cap.acc_bias_m_s2) > 1e-3
    si = cap.si()
    resid = si.acc - cap.acc_bias_m_s2 - np.array([0.0, 0.0, 9.80665])
    assert np.max(np.abs(resid)) < 2e-3  # quantisation only


@pytest.mark.parametrize("name", ["gyr_bias_instability_rad_s", "acc_bias_rw_m_s2_sqrt_s"])
def test_negative_new_terms_are_refused(name):
    with pytest.raises(ValueError, match=name):
        ImuErrors(**{name: -1.0})


def test_random_motion_honours_yaw_swing_and_start_yaw():
    traj = random_motion(30.0, 50.0, np.random.default_rng(3), yaw_swing_deg=20.0,
                         start_yaw_deg=40.0)
    yaw = quat.to_euler(traj.quat)[:, 2] / DEG
    assert yaw[0] == pytest.approx(40.0, abs=1e-6)
    assert np.max(np.abs(yaw - 40.0)) == pytest.approx(20.0, abs=0.5)
    flat = random_motion(5.0, 50.0, np.random.default_rng(3), yaw_swing_deg=0.0,
                         start_yaw_deg=-90.0, max_tilt_deg=0.0)
    np.testing.assert_allclose(quat.to_euler(flat.quat)[:, 2] / DEG, -90.0, atol=1e-6)


def test_random_motion_refuses_bad_yaw_arguments():
    with pytest.raises(ValueError, match="yaw_swing_deg"):
        random_motion(5.0, 50.0, np.random.default_rng(0), yaw_swing_deg=-1.0)
    with pytest.raises(ValueError, match="start_yaw_deg"):
        random_motion(5.0, 50.0, np.random.default_rng(0), start_yaw_deg=float("nan"))
