"""Accelerometer six-position / any-orientation fits, gyro bias and noise, still detection."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ahrskit.calibration import (
    CaptureWarning,
    StillLimits,
    UnfitCaptureError,
    detect_still,
    detect_still_poses,
    fit_accelerometer,
    fit_accelerometer_poses,
    fit_gyro_bias,
)
from ahrskit.conventions import STANDARD_GRAVITY_M_S2 as G

RATE = 100.0
GYR_BIAS = np.array([0.03, -0.02, 0.01])
GYR_SIGMA = 0.002  # rad/s per sample
ACC_BIAS = np.array([0.15, -0.25, 0.3])
SIX = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]], float)


def accel_recording(rng, directions, m_true, hold_s=2.0, move_s=1.0, noise=0.02):
    """Still poses (specific force G·direction) joined by motion; reading a = M⁻¹ f + b."""
    inv = np.linalg.inv(m_true)
    acc, gyr = [], []
    n_hold, n_move = int(hold_s * RATE), int(move_s * RATE)
    for k, d in enumerate(directions):
        f = G * d / np.linalg.norm(d)
        acc.append(f @ inv.T + ACC_BIAS + rng.normal(scale=noise, size=(n_hold, 3)))
        gyr.append(GYR_BIAS + rng.normal(scale=GYR_SIGMA, size=(n_hold, 3)))
        if k + 1 < len(directions):  # a turn: large rates, the accelerometer swinging
            t = np.linspace(0, np.pi, n_move)[:, None]
            acc.append(np.sin(3 * t) * 4.0 + f + rng.normal(scale=0.3, size=(n_move, 3)))
            gyr.append(np.sin(t) * 1.5 + rng.normal(scale=GYR_SIGMA, size=(n_move, 3)))
    return np.vstack(acc), np.vstack(gyr)


def test_six_positions_give_offsets_and_scales(rng):
    m_true = np.diag([1.02, 0.985, 1.01])
    acc, gyr = accel_recording(rng, SIX, m_true)
    poses = detect_still_poses(acc, gyr, rate_hz=RATE)
    assert len(poses) == 6
    cal = fit_accelerometer(acc, gyr, rate_hz=RATE)
    assert cal.model == "diagonal"  # six poses cannot determine misalignment
    assert cal.report.fit_ok
    assert np.allclose(cal.offset_m_s2, ACC_BIAS, atol=0.01)
    assert np.allclose(cal.matrix, m_true, atol=1e-3)
    still = cal.apply(np.array([p.mean_acc_m_s2 for p in poses]))
    assert np.allclose(np.linalg.norm(still, axis=1), G, atol=0.01)


def test_many_orientations_give_misalignment(rng):
    m_true = np.array([[1.02, 0.01, -0.008], [0.01, 0.985, 0.012], [-0.008, 0.012, 1.01]])
    dirs = Rotation.random(14, random_state=rng).apply([0.0, 0.0, 1.0])
    acc, gyr = accel_recording(rng, dirs, m_true, move_s=1.5)
    poses = detect_still_poses(acc, gyr, rate_hz=RATE)
    assert len(poses) >= 13  # random directions closer than 5° would merge
    cal = fit_accelerometer(acc, gyr, rate_hz=RATE)
    assert cal.model == "full"
    assert np.allclose(cal.matrix, cal.matrix.T)
    assert np.allclose(cal.matrix, m_true, atol=2e-3)
    assert np.allclose(cal.offset_m_s2, ACC_BIAS, atol=0.02)
    with pytest.warns(CaptureWarning, match="residual"):  # misalignment left unmodelled
        diag = fit_accelerometer(acc, gyr, rate_hz=RATE, model="diagonal")
    assert diag.report.metrics["residual_rms_m_s2"] > cal.report.metrics["residual_rms_m_s2"]


def test_too_few_poses_are_unfit_with_advice(rng):
    acc, gyr = accel_recording(rng, SIX[:4], np.eye(3))
    with pytest.raises(UnfitCaptureError) as info:
        fit_accelerometer(acc, gyr, rate_hz=RATE)
    report = info.value.report
    assert report.metrics["n_poses"] == 4
    text = " ".join(report.advice)
    assert "needs at least 6" in text and "+Y" in text and "-Y" in text


def test_poses_that_do_not_determine_the_fit(rng):
    # six poses, all within 40° of z up: the x and y scales and offsets are not separable
    tilts = Rotation.from_euler(
        "xy", np.radians([[0, 0], [30, 0], [-30, 0], [0, 30], [0, -30], [25, 25]])
    )
    means = tilts.apply([0.0, 0.0, G]) + ACC_BIAS
    with pytest.raises(UnfitCaptureError, match=r"cannot determine|condition"):
        fit_accelerometer_poses(means, model="diagonal")


def test_accel_fit_rejects_bad_input(rng):
    with pytest.raises(ValueError, match="unknown accelerometer model"):
        fit_accelerometer_poses(SIX * G, model="affine")
    with pytest.raises(ValueError, match="rate_hz"):
        fit_accelerometer(SIX * G, rate_hz=0.0)


def gyro_recording(rng, still_s=(6.0, 6.0), move_s=3.0, sigma=GYR_SIGMA):
    parts, acc = [], []
    for k, s in enumerate(still_s):
        n = int(s * RATE)
        parts.append(GYR_BIAS + rng.normal(scale=sigma, size=(n, 3)))
        acc.append(np.tile([0.0, 0.0, G], (n, 1)) + rng.normal(scale=0.02, size=(n, 3)))
        if k + 1 < len(still_s):
            n = int(move_s * RATE)
            t = np.linspace(0, 2 * np.pi, n)[:, None]
            parts.append(GYR_BIAS + np.sin(t * [1, 2, 3]) + rng.normal(scale=sigma, size=(n, 3)))
            acc.append(np.tile([0.0, 0.0, G], (n, 1)) + np.sin(t * 5) * 2.0)
    return np.vstack(parts), np.vstack(acc)


def test_gyro_bias_and_noise_density_from_still_segments(rng):
    gyr, acc = gyro_recording(rng)
    cal = fit_gyro_bias(gyr, acc, rate_hz=RATE)
    n = cal.still.sum()
    assert 0.85 * 1200 < n <= 1200  # the two still segments, less the window edges
    assert np.allclose(cal.bias_rad_s, GYR_BIAS, atol=4 * GYR_SIGMA / np.sqrt(n))
    # density N = σ / √f_s (the simulator's σ = N √f_s)
    assert np.allclose(cal.noise_density_rad_s_sqrt_hz, GYR_SIGMA / np.sqrt(RATE), rtol=0.1)
    assert cal.report.fit_ok
    assert cal.report.metrics["n_segments"] == 2
    paper = fit_gyro_bias(gyr, acc, rate_hz=RATE, method="minmax")
    assert np.allclose(paper.bias_rad_s, GYR_BIAS, atol=2 * GYR_SIGMA)


def test_gyro_bias_temperature_slope(rng):
    gyr, acc = gyro_recording(rng, still_s=(20.0,), move_s=0.0)
    temps = np.linspace(25.0, 35.0, gyr.shape[0])
    slope = np.array([1e-3, -5e-4, 2e-4])  # rad/s per °C
    gyr = gyr + np.outer(temps - 30.0, slope)
    cal = fit_gyro_bias(gyr, acc, rate_hz=RATE, temperature_c=temps)
    assert np.allclose(cal.temp_coeff_rad_s_per_c, slope, atol=3e-5)
    assert cal.temp_ref_c == pytest.approx(30.0, abs=0.1)
    assert np.allclose(cal.bias_at(30.0), GYR_BIAS, atol=5e-4)
    with pytest.warns(CaptureWarning, match="spans only"):
        flat = fit_gyro_bias(
            gyr[:50],
            acc[:50],
            rate_hz=RATE,
            temperature_c=temps[:50],
            still=np.ones(50, bool),
            min_still_s=0.1,
        )
    assert flat.temp_coeff_rad_s_per_c is None


def test_short_or_missing_still_data(rng):
    gyr, acc = gyro_recording(rng, still_s=(1.5,), move_s=0.0)
    with pytest.warns(CaptureWarning, match="only 1.5 s"):
        short = fit_gyro_bias(gyr, acc, rate_hz=RATE)
    assert not short.report.fit_ok
    t = np.arange(500)[:, None] / RATE
    moving = np.sin(t * [3.0, 5.0, 7.0])
    with pytest.raises(UnfitCaptureError, match="hold the device still"):
        fit_gyro_bias(moving, rate_hz=RATE)


def test_detect_still_rejects_a_slow_yaw_turn(rng):
    """A constant slow turn about the vertical leaves both variances small."""
    n = 600
    gyr = GYR_BIAS + rng.normal(scale=GYR_SIGMA, size=(n, 3))
    gyr[300:, 2] += 0.3  # 17 °/s about z from t = 3 s, accelerometer unchanged
    acc = np.tile([0.0, 0.0, G], (n, 1)) + rng.normal(scale=0.02, size=(n, 3))
    still = detect_still(gyr, acc, RATE)
    assert still[:250].all()
    assert not still[330:].any()
    # a window limit of 5 rad/s would accept the turn: the threshold is what decides
    assert detect_still(gyr, acc, RATE, StillLimits(max_rate_rad_s=5.0))[330:].all()


def test_still_limits_are_validated():
    with pytest.raises(ValueError, match="window_s"):
        StillLimits(window_s=0.0)


def test_six_positions_in_g_are_named_not_a_good_fit(rng):
    """The probe: data in g gave "Good fit" with a ×9.81 matrix."""
    acc, gyr = accel_recording(rng, SIX, np.eye(3))
    with pytest.raises(ValueError, match=r"looks like g: multiply by 9\.80665"):
        fit_accelerometer(acc / G, gyr, rate_hz=RATE)
    means = np.array([p.mean_acc_m_s2 for p in detect_still_poses(acc, gyr, rate_hz=RATE)])
    with pytest.raises(ValueError, match=r"still poses' mean acc .*looks like g"):
        fit_accelerometer_poses(means / G)
