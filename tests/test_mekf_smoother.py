"""Tests of ``mekf-smoother`` / ``mekf-smoother-6d`` (RTS on the error state)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import ahrskit
from ahrskit.filters import get_method, mekf_smoother
from tests import _mekf_wrappers as W
from tests.test_mekf import errors_deg, integrate, measure, smooth_rates


@pytest.fixture(scope="module")
def sim():
    rng = np.random.default_rng(21)
    dt = 0.01
    n = 6000
    t = np.arange(n) * dt
    omega = smooth_rates(rng, n, dt, amp_rad_s=0.8)
    omega[t > 50.0] = 0.0  # the rest is at the end: only the smoother knows the bias early
    q = integrate(omega, dt)
    bias = np.array([0.01, -0.02, 0.015])
    a_ext = np.zeros((n, 3))
    a_ext[:, 0] = 3.0 * np.sin(2 * math.pi * 1.5 * t)
    gyr, acc, mag = measure(rng, q, omega, bias=bias, gyr_noise=3e-4, acc_noise=3e-3,
                            mag_noise=0.1, a_ext=a_ext, dt=dt)
    return dt, q, bias, gyr, acc, mag


def test_smoother_beats_filter_and_learns_bias_backwards(sim):
    """Same parameters forward and backward (the smoother's ``mekf`` preset)."""
    dt, q, bias, gyr, acc, mag = sim
    fwd = ahrskit.estimate(gyr, acc, mag, rate_hz=1 / dt, method="mekf")
    smo = ahrskit.estimate(gyr, acc, mag, rate_hz=1 / dt, method="mekf-smoother", preset="mekf")
    e_f = errors_deg(fwd.quat, q)["total"]
    e_s = errors_deg(smo.quat, q)["total"]
    rms = lambda e: float(np.sqrt(np.mean(e**2)))  # noqa: E731
    assert rms(e_s) < 0.7 * rms(e_f)
    # forward bias starts from zero; the smoothed one is right from the first second
    b_s = smo.diagnostics["gyr_bias"]
    b_f = fwd.diagnostics["gyr_bias"]
    assert np.abs(b_s[50] - bias).max() < 0.003
    assert np.abs(b_f[50] - bias).max() > 0.005
    # smoothed uncertainty never exceeds the filtered one
    assert np.all(smo.diagnostics["sigma_att"] <= fwd.diagnostics["sigma_att"] * (1 + 1e-9))


def test_smoother_end_equals_filter_end(sim):
    dt, _q, _bias, gyr, acc, mag = sim
    fwd = ahrskit.estimate(gyr, acc, mag, rate_hz=1 / dt, method="mekf")
    smo = ahrskit.estimate(gyr, acc, mag, rate_hz=1 / dt, method="mekf-smoother", preset="mekf")
    np.testing.assert_allclose(smo.quat[-1], fwd.quat[-1], atol=1e-12)
    # decisions are the forward pass's
    np.testing.assert_array_equal(smo.diagnostics["rest"], fwd.diagnostics["rest"])


def test_six_d_smoother_inclination(sim):
    dt, q, _bias, gyr, acc, _ = sim
    fwd = ahrskit.estimate(gyr, acc, rate_hz=1 / dt, method="mekf-6d")
    smo = ahrskit.estimate(gyr, acc, rate_hz=1 / dt, method="mekf-smoother-6d")
    inc_f = errors_deg(fwd.quat, q)["inclination"]
    inc_s = errors_deg(smo.quat, q)["inclination"]
    assert np.sqrt(np.mean(inc_s**2)) < 0.8 * np.sqrt(np.mean(inc_f**2))
    assert np.all(np.isfinite(smo.quat))


def test_default_preset_runs(sim):
    dt, q, _bias, gyr, acc, mag = sim
    smo = ahrskit.estimate(gyr, acc, mag, rate_hz=1 / dt, method="mekf-smoother")
    assert smo.params.mag_dist_time_s == mekf_smoother.DEFAULT.mag_dist_time_s
    assert np.sqrt(np.mean(errors_deg(smo.quat, q)["total"] ** 2)) < 1.0


def test_registry_and_offline():
    for name, mag in (("mekf-smoother", True), ("mekf-smoother-6d", False)):
        spec = get_method(name)
        assert spec.offline and spec.stream is None and spec.uses_mag is mag
    with pytest.raises(ValueError, match="offline"):
        ahrskit.Estimator("mekf-smoother", rate_hz=100.0)


def _unpack(row):
    p = np.zeros((8, 8))
    p[np.triu_indices(8)] = row
    return p + np.triu(p, 1).T


def test_backward_covariance_equals_dense_rts(sim):
    """Packed storage, structured F, LDLᵀ gain and covariance step against numpy RTS."""
    from ahrskit.filters import mekf
    from ahrskit.filters.mekf import layout as K
    from ahrskit.filters.mekf.smoother_kernels import forward, smooth

    dt, _q, _bias, gyr, acc, mag = (x[:400] if isinstance(x, np.ndarray) and x.ndim == 2
                                    else x for x in sim)
    n = gyr.shape[0]
    xp, xf, pf = np.empty((n, K.NS)), np.empty((n, K.NS)), np.empty((n, K.NP))
    q_out, d_out = np.empty((n, 4)), np.empty((n, K.DIAG_SIZE))
    c = mekf.coefficients(mekf_smoother.DEFAULT)
    dts = np.full(n, dt)
    forward(mekf.initial_state(), c, gyr, acc, mag, True, dts, xp, xf, pf, q_out, d_out)
    # the forward pass is mekf's filter: same final covariance as the batch kernel
    state = mekf.initial_state()
    mekf.run(state, mekf.coefficients(mekf_smoother.DEFAULT), gyr, acc, mag, True,
             np.full(n, dt), np.empty((n, 4)), np.empty((n, K.DIAG_SIZE)))
    np.testing.assert_allclose(_unpack(pf[-1]), state[K.S_P:K.S_P + 64].reshape(8, 8),
                               rtol=0, atol=1e-15)
    rest = d_out[:, K.D_REST] != 0.0
    smooth(c, acc, dts, xp, xf, pf, q_out, d_out)
    ps = _unpack(pf[-1])
    sig = [np.sqrt(np.diag(ps)[:3])]
    params = mekf_smoother.DEFAULT
    for k in range(n - 2, -1, -1):
        r = np.empty(9)
        W.rotation_matrix(xp[k + 1, :4].copy(), r)
        a_blk, g_blk = np.empty(9), np.empty(6)
        W.transition_blocks(r, r.reshape(3, 3) @ acc[k + 1], dt, a_blk, g_blk)
        f = np.eye(8)
        f[0:3, 3:6] = a_blk.reshape(3, 3)
        f[6:8, 0:3] = g_blk.reshape(2, 3)
        sg = params.rest_gyr_noise_rad_s_sqrt_hz if rest[k] else params.gyr_noise_rad_s_sqrt_hz
        q_noise = np.diag([sg**2] * 3 + [params.gyr_bias_rw_rad_s2_sqrt_hz**2] * 3
                          + [params.acc_noise_m_s2_sqrt_hz**2] * 2) * dt
        p_post = _unpack(pf[k])
        p_prior = f @ p_post @ f.T + q_noise
        c = p_post @ f.T @ np.linalg.inv(p_prior)
        ps = p_post + c @ (ps - p_prior) @ c.T
        sig.append(np.sqrt(np.diag(ps)[:3]))
    np.testing.assert_allclose(d_out[:, K.D_SIG:K.D_SIG + 3], np.array(sig[::-1]), rtol=1e-6)
