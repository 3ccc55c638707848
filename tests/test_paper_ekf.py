"""paper-ekf and paper-ekf-bias: Algorithm 1, presets, batch == streaming, singularities."""

import dataclasses

import numpy as np
import pytest

import ahrskit
from ahrskit import models, quaternion
from ahrskit.filters import paper_ekf
from ahrskit.filters.ekf import ExtendedKalmanFilter
from ahrskit.metrics import wrap

from ._motion import angle_error_rad, ideal_imu, integrate_body_rates, smooth_rates


def _noisy(q, rng, acc_sigma=0.05, mag_sigma=0.3):
    acc, mag = ideal_imu(q)
    return acc + rng.normal(0, acc_sigma, acc.shape), mag + rng.normal(0, mag_sigma, mag.shape)


def _reference_algorithm1(gyr, acc, mag, dt, p: paper_ekf.PaperEkfParams):
    """Algorithm 1 with the generic ExtendedKalmanFilter (the readable oracle)."""
    q, ra, rm = p.q_per_step_rad2, p.r_acc_per_step_rad2, p.r_mag_per_step_rad2
    ekf1 = ExtendedKalmanFilter(np.zeros(2), p.p0_rad2 * np.eye(2))
    ekf2 = ExtendedKalmanFilter(np.zeros(1), p.p0_rad2 * np.eye(1))
    out = np.empty((gyr.shape[0], 3))
    for k in range(gyr.shape[0]):
        phi, theta = ekf1.x
        w = gyr[k]
        rates = models.euler_rates([[phi, theta]], [w])[0]
        su, cu = np.sin(phi), np.cos(phi)
        u = su * w[1] + cu * w[2]
        v = cu * w[1] - su * w[2]
        A = np.eye(2) + dt * np.array([[np.tan(theta) * v, u / np.cos(theta) ** 2], [-u, 0.0]])
        ekf1.predict(ekf1.x + dt * rates[:2], A, q * np.eye(2))
        ekf2.predict(ekf2.x + dt * rates[2:], np.eye(1), q * np.eye(1))
        z = models.accel_roll_pitch(acc[k : k + 1])[0]
        ekf1.update(z, ekf1.x, np.eye(2), ra * np.eye(2))
        psi_m = models.magnetic_heading(ekf1.x[None, :], mag[k : k + 1])
        ekf2.update(psi_m, ekf2.x, np.eye(1), rm * np.eye(1))
        out[k] = [*ekf1.x, wrap(ekf2.x[0])]
    return out


def test_compiled_kernel_is_algorithm_1(rng):
    dt, n = 0.01, 400
    gyr = smooth_rates(n, dt, rng, amplitude_rad_s=0.5)
    q = integrate_body_rates(quaternion.from_euler(0.1, 0.2, 0.3), gyr, dt)
    acc, mag = _noisy(q, rng)
    est = ahrskit.estimate(gyr, acc, mag, rate_hz=1 / dt, preset="paper",
                           method="paper-ekf")
    ref = _reference_algorithm1(gyr, acc, mag, dt, paper_ekf.PAPER)
    assert np.max(np.abs(ref[:, 1])) < 1.2
    assert np.allclose(wrap(est.euler - ref), 0.0, atol=1e-9)


def test_paper_preset_is_table_5():
    p = paper_ekf.PAPER
    assert (p.q_per_step_rad2, p.r_acc_per_step_rad2, p.r_mag_per_step_rad2) == (0.001, 0.03, 0.03)
    assert p.p0_rad2 == 10.0 and not p.init_from_first_sample
    # x0 = 0: the first output is one Algorithm-1 step away from zero, towards the measurement
    n = 5
    acc = np.tile([0.0, 9.80665 * np.sin(0.5), 9.80665 * np.cos(0.5)], (n, 1))
    est = ahrskit.estimate(np.zeros((n, 3)), acc, rate_hz=100.0, preset="paper",
                           method="paper-ekf")
    k = (10.0 + 0.001) / (10.0 + 0.001 + 0.03)
    assert est.euler[0, 0] == pytest.approx(k * 0.5, rel=1e-12)


@pytest.mark.parametrize("method", ["paper-ekf", "paper-ekf-bias", "paper-ekf-6d"])
def test_batch_equals_streaming_and_state_restore(method, rng):
    dt, n = 0.01, 300
    gyr = smooth_rates(n, dt, rng)
    q = integrate_body_rates(np.array([1.0, 0, 0, 0]), gyr, dt)
    acc, mag = _noisy(q, rng)
    batch = ahrskit.estimate(gyr, acc, mag, rate_hz=100.0, method=method).quat
    stream = ahrskit.Estimator(method, rate_hz=100.0)
    out = np.array([stream.update(gyr[k], acc[k], mag[k]) for k in range(150)])
    saved = stream.get_state()
    rest = np.array([stream.update(gyr[k], acc[k], mag[k]) for k in range(150, n)])
    assert np.array_equal(np.vstack([out, rest]), batch)
    again = ahrskit.Estimator(method, rate_hz=100.0)
    again.set_state(saved)
    assert np.array_equal(again.update(gyr[150], acc[150], mag[150]), rest[0])


def test_roll_across_180_and_pitch_through_90_stay_finite_and_correct(rng):
    dt = 0.005
    for axis in (0, 1):  # roll spins, pitch spins through ±90°
        n = int(8.0 / dt)
        gyr = np.zeros((n, 3))
        gyr[:, axis] = np.deg2rad(90.0)  # two full turns in 8 s
        gyr += rng.normal(0, 0.002, gyr.shape)
        q = integrate_body_rates(quaternion.from_euler(0.0, 0.0, 0.4), gyr, dt)
        hold = np.zeros((400, 3))
        q = np.vstack([q, np.tile(q[-1], (400, 1))])
        gyr = np.vstack([gyr, hold])
        acc, mag = _noisy(q, rng, 0.02, 0.1)
        for method in ("paper-ekf", "paper-ekf-bias"):
            est = ahrskit.estimate(gyr, acc, mag, rate_hz=1 / dt, method=method)
            assert np.all(np.isfinite(est.quat))
            err = np.degrees(angle_error_rad(est.quat, q))
            assert np.median(err[: n]) < 5.0, (axis, method)  # during the spin
            assert np.max(err[-100:]) < 1.0, (axis, method)  # recovered after it


def test_default_preset_is_rate_independent_paper_preset_is_not(rng):
    # a step in roll seen only by the accelerometer: the default's time constant is in seconds
    def settle_time(rate, preset):
        n = int(6 * rate)
        acc = np.tile([0.0, 9.80665 * np.sin(0.3), 9.80665 * np.cos(0.3)], (n, 1))
        acc[: int(rate)] = [0.0, 0.0, 9.80665]
        est = ahrskit.estimate(np.zeros((n, 3)), acc, rate_hz=rate, preset=preset,
                               method="paper-ekf")
        k = np.argmax(est.euler[:, 0] > 0.3 * (1 - np.exp(-1)))
        return k / rate - 1.0

    default = [settle_time(r, None) for r in (50.0, 400.0)]
    paper = [settle_time(r, "paper") for r in (50.0, 400.0)]
    assert default[0] == pytest.approx(default[1], rel=0.1)
    assert paper[0] == pytest.approx(8 * paper[1], rel=0.25)


def test_bias_states_converge(rng):
    dt, n = 0.01, 6000
    bias = np.array([0.02, -0.015, 0.01])
    gyr = smooth_rates(n, dt, rng, amplitude_rad_s=0.3)
    q = integrate_body_rates(quaternion.from_euler(0.0, 0.0, 0.0), gyr, dt)
    acc, mag = _noisy(q, rng, 0.02, 0.1)
    est = ahrskit.estimate(gyr + bias, acc, mag, rate_hz=100.0, method="paper-ekf-bias")
    b = est.diagnostics["gyr_bias"][-500:].mean(0)
    assert np.allclose(b, bias, atol=2e-3)
    plain = ahrskit.estimate(gyr + bias, acc, mag, rate_hz=100.0, method="paper-ekf")
    assert np.mean(angle_error_rad(est.quat, q)[-2000:]) < np.mean(
        angle_error_rad(plain.quat, q)[-2000:]
    )


def test_params_validation():
    with pytest.raises(ValueError, match="go together"):
        ahrskit.estimate(np.zeros((3, 3)), np.tile([0, 0, 9.8], (3, 1)), rate_hz=10,
                         method="paper-ekf", q_per_step_rad2=0.1)
    with pytest.raises(ValueError, match="positive"):
        ahrskit.estimate(np.zeros((3, 3)), np.tile([0, 0, 9.8], (3, 1)), rate_hz=10,
                         method="paper-ekf", gyr_noise_rad_s_sqrt_hz=-1.0)
    assert dataclasses.replace(paper_ekf.DEFAULT).per_step is False
