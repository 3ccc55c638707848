"""The noise model fitted to simulated hour-long still recordings recovers the known figures."""

import math

import numpy as np
import pytest

from ahrskit.calibration import allan, fit_noise_model
from ahrskit.sensors import device
from ahrskit.sim import ImuErrors, still_capture

RATE = 10.0  # Hz: an hour is 36 000 samples
G = 9.80665
DEG = math.pi / 180.0
CHIP = device("MPU6050")
TRUTH = ImuErrors(
    gyr_noise_rad_s_sqrt_hz=0.005 * DEG,  # the datasheet's
    gyr_bias_instability_rad_s=1e-4,
    gyr_bias_rw_rad_s_sqrt_s=5e-5,
    acc_noise_m_s2_sqrt_hz=400e-6 * G,
    acc_bias_instability_m_s2=4e-3,
    acc_bias_rw_m_s2_sqrt_s=2e-3,
)


def _white_truth(density, lsb):
    """The white density of the readings: the chip's plus rounding to counts (LSB²/12)."""
    return math.sqrt(density**2 + lsb**2 / 12.0 / RATE)


EXPECTED = {
    "gyro": (
        ("white", _white_truth(TRUTH.gyr_noise_rad_s_sqrt_hz, DEG / CHIP.gyro_lsb_per_dps)),
        ("bias_instability", TRUTH.gyr_bias_instability_rad_s),
        ("random_walk", TRUTH.gyr_bias_rw_rad_s_sqrt_s),
    ),
    "accel": (
        ("white", _white_truth(TRUTH.acc_noise_m_s2_sqrt_hz, G / CHIP.accel_lsb_per_g)),
        ("bias_instability", TRUTH.acc_bias_instability_m_s2),
        ("random_walk", TRUTH.acc_bias_rw_m_s2_sqrt_s),
    ),
}
TOLERANCE = {"white": 0.10, "bias_instability": 0.25, "random_walk": 0.10}


def _models(seed):
    si = still_capture(CHIP, TRUTH, None, np.random.default_rng(seed), n=int(3600 * RATE),
                       rate_hz=RATE).si()
    return {
        "gyro": fit_noise_model(allan(si.gyr, RATE), "gyro"),
        "accel": fit_noise_model(allan(si.acc, RATE), "accel"),
    }


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fitted_figures_are_within_tolerance_of_the_truth(seed):
    for sensor, model in _models(seed).items():
        for term, truth in EXPECTED[sensor]:
            f = model.figure(term)
            assert f.value == pytest.approx(truth, rel=TOLERANCE[term]), (sensor, term)
            assert f.visible
        assert not model.figure("quantisation").visible
        assert 0.2 < model.residual_chi2_dof < 3.0
        assert 1.0 < model.bias_instability_tau_s < 100.0


@pytest.mark.slow
def test_intervals_cover_the_truth_in_90_percent_of_50_seeds():
    covered: dict[tuple[str, str], int] = {}
    for seed in range(100, 150):
        for sensor, model in _models(seed).items():
            for term, truth in EXPECTED[sensor]:
                f = model.figure(term)
                covered[sensor, term] = covered.get((sensor, term), 0) + int(f.lo <= truth <= f.hi)
    assert all(n >= 45 for n in covered.values()), covered


def test_pure_white_noise_gives_no_bias_terms():
    rng = np.random.default_rng(0)
    y = 1e-3 * math.sqrt(RATE) * rng.standard_normal((36_000, 3))
    model = fit_noise_model(allan(y, RATE), "gyro")
    assert model.figure("white").value == pytest.approx(1e-3, rel=0.01)
    assert model.figure("random_walk").lo == 0.0 and not model.figure("random_walk").visible


def test_per_axis_fit_and_bad_input():
    rng = np.random.default_rng(1)
    res = allan(rng.standard_normal((5000, 3)), RATE)
    assert fit_noise_model(res, "accel", column=2).sensor == "accel"
    with pytest.raises(ValueError, match="gyro' or 'accel"):
        fit_noise_model(res, "mag")
    with pytest.raises(ValueError, match="too short"):
        fit_noise_model(allan(rng.standard_normal(20), RATE), "gyro")
