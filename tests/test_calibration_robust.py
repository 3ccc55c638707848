"""Statistics over captures are not moved by a few corrupt rows (framing slips)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ahrskit.calibration import (
    calibrate_recording,
    check_still_capture,
    detect_still,
    fit_accelerometer,
    fit_gyro_bias,
)
from ahrskit.calibration.paper import accel_offset, gyro_offset
from ahrskit.calibration.robust import spike_rows
from ahrskit.conventions import STANDARD_GRAVITY_M_S2 as G
from ahrskit.io import Recording

RATE = 100.0
BIAS = np.array([0.012, -0.02, 0.004])
#: Two rows of a real MPU9250 still capture after a framing slip: every field shifted into
#: the next (same field count, plausible integers converted to SI), 1.3 s apart.
SLIP_ROWS = (137, 268)
SLIP_GYR = np.array([[0.61, -1.3, 0.27], [-0.44, 0.9, 1.1]])
SLIP_ACC = np.array([[9.7, -2.4, 0.8], [-1.9, 9.1, 3.3]])


def still_capture(rng, seconds=4.0):
    n = int(seconds * RATE)
    gyr = BIAS + rng.normal(scale=0.0017, size=(n, 3))
    acc = np.array([0.1, -0.1, G + 0.05]) + rng.normal(scale=0.02, size=(n, 3))
    return gyr, acc


def with_slips(gyr, acc):
    g, a = gyr.copy(), acc.copy()
    g[list(SLIP_ROWS)], a[list(SLIP_ROWS)] = SLIP_GYR, SLIP_ACC
    return g, a


def test_spike_rows_finds_the_slips_and_nothing_else(rng):
    g, a = with_slips(*still_capture(rng))
    assert np.flatnonzero(spike_rows(g, a)).tolist() == list(SLIP_ROWS)
    t = np.linspace(0, 10, 1000)[:, None]
    motion = np.hstack([np.sin(t), np.cos(2 * t), t]) + rng.normal(scale=0.01, size=(1000, 3))
    assert not spike_rows(motion).any()  # smooth motion with noise is no spike
    assert not spike_rows(np.zeros((50, 3))).any()


def test_gyro_bias_and_still_detection_do_not_move(rng):
    clean_g, clean_a = still_capture(rng)
    g, a = with_slips(clean_g, clean_a)
    clean = fit_gyro_bias(clean_g, clean_a, rate_hz=RATE)
    slipped = fit_gyro_bias(g, a, rate_hz=RATE)
    # without the rejection the mean moves by ~(1.3 + 0.9) / 400 = 5e-3 rad/s
    assert np.abs(slipped.bias_rad_s - clean.bias_rad_s).max() < 2e-4
    assert slipped.report.metrics["n_rejected_rows"] == 2
    assert clean.report.metrics["n_rejected_rows"] == 0
    still = detect_still(g, a, RATE)
    expected = detect_still(clean_g, clean_a, RATE)
    expected[list(SLIP_ROWS)] = False
    assert np.array_equal(still, expected)  # one run, the slips left out, nothing cut
    for method in ("minmax", "mean"):
        fit = fit_gyro_bias(g, a, rate_hz=RATE, method=method, still=np.ones(len(g), bool))
        assert np.abs(fit.bias_rad_s - BIAS).max() < 0.01
        assert fit.report.metrics["n_rejected_rows"] == 2


@pytest.mark.parametrize("method", ["minmax", "mean"])
def test_paper_offsets_do_not_move(rng, method):
    clean_g, clean_a = still_capture(rng, seconds=1.0)  # the paper's 100 samples
    g, a = clean_g.copy(), clean_a.copy()
    g[[20, 70]], a[[20, 70]] = SLIP_GYR, SLIP_ACC
    keep = np.ones(len(g), bool)
    keep[[20, 70]] = False
    assert np.allclose(gyro_offset(g, method), gyro_offset(clean_g[keep], method), atol=1e-12)
    assert np.allclose(accel_offset(a, method), accel_offset(clean_a[keep], method), atol=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "the device moved" from two corrupt rows
        report = check_still_capture(g, a)
    assert report.fit_ok and report.metrics["n_rejected_rows"] == 2


def test_six_position_poses_do_not_move(rng):
    from tests.test_calibration_accel_gyro import SIX, accel_recording

    acc, gyr = accel_recording(rng, SIX, np.diag([1.02, 0.985, 1.01]))
    clean = fit_accelerometer(acc, gyr, rate_hz=RATE)
    first = clean.poses[0].runs[0][0] + 50  # inside the first pose
    a, g = acc.copy(), gyr.copy()
    a[[first, first + 40]], g[[first, first + 40]] = SLIP_ACC, SLIP_GYR
    slipped = fit_accelerometer(a, g, rate_hz=RATE)
    assert len(slipped.poses) == len(clean.poses) == 6
    assert np.abs(slipped.offset_m_s2 - clean.offset_m_s2).max() < 2e-3
    assert slipped.report.metrics["n_rejected_rows"] == 2


def test_a_recording_with_slips_and_a_time_jump_calibrates_as_without(rng):
    clean_g, clean_a = still_capture(rng)
    g, a = with_slips(clean_g, clean_a)
    t = np.arange(len(g)) / RATE
    t[SLIP_ROWS[0]] += 4295.0  # the slipped row's µs time: a jump (the parser keeps order)
    t[SLIP_ROWS[0] + 1 :] += 4295.0
    rec = Recording(gyr=g, acc=a, t_s=t, name="slipped")
    clean = Recording(gyr=clean_g, acc=clean_a, rate_hz=RATE, name="clean")
    fit, ref = calibrate_recording(rec, "gyro"), calibrate_recording(clean, "gyro")
    assert np.abs(fit.gyro_offset_rad_s - ref.gyro_offset_rad_s).max() < 2e-4
    assert fit.quality["gyro"].metrics["n_rejected_rows"] == 2
