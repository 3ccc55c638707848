"""Tests of ``mekf`` / ``mekf-6d``: models, Jacobians, flags, consistency.

Simulated data come from a small local generator (exact quaternion integration of a
piecewise-constant body rate), so every property is checked against a known truth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

import ahrskit
from ahrskit import quaternion as Q
from ahrskit.conventions import STANDARD_GRAVITY_M_S2 as G
from ahrskit.filters import get_method, make_params, mekf
from ahrskit.metrics import broad_error_series
from tests import _mekf_wrappers as W

FIELD_UT = 50.0
DIP_RAD = math.radians(65.0)
M_EARTH = FIELD_UT * np.array([0.0, math.cos(DIP_RAD), -math.sin(DIP_RAD)])


def integrate(omega, dt, q0=(1.0, 0.0, 0.0, 0.0)):
    """True orientation (N, 4): q_k = q_{k-1} ⊗ exp(ω_k dt), ω_0 unused."""
    n = omega.shape[0]
    q = np.empty((n, 4))
    q[0] = q0
    cur = np.array(q0, dtype=float)
    for k in range(1, n):
        W.right_rotvec_inplace(cur, *(omega[k] * dt))
        q[k] = cur
    return q


def smooth_rates(rng, n, dt, amp_rad_s=1.0, corr_s=1.0):
    """Random, smooth body rates (N, 3): low-passed white noise scaled to ``amp``."""
    white = rng.standard_normal((n, 3))
    alpha = dt / (corr_s + dt)
    out = np.empty_like(white)
    acc = np.zeros(3)
    for k in range(n):
        acc += alpha * (white[k] - acc)
        out[k] = acc
    return amp_rad_s * out / np.std(out)


def measure(rng, q, omega, *, bias=(0.0, 0.0, 0.0), gyr_noise=0.0, acc_noise=0.0,
            mag_noise=0.0, a_ext=None, mag_offset=None, dt=0.01):
    """IMU readings of the truth: gyro (+bias, noise), specific force, field (µT)."""
    n = q.shape[0]
    sd = 1.0 / math.sqrt(dt)
    qc = Q.conjugate(q)
    gravity = np.array([0.0, 0.0, G])
    f_earth = np.tile(gravity, (n, 1)) if a_ext is None else a_ext + gravity
    acc = Q.rotate(qc, f_earth) + acc_noise * sd * rng.standard_normal((n, 3))
    mag = Q.rotate(qc, np.tile(M_EARTH, (n, 1))) + mag_noise * sd * rng.standard_normal((n, 3))
    if mag_offset is not None:
        mag = mag + mag_offset
    gyr = omega + np.asarray(bias) + gyr_noise * sd * rng.standard_normal((n, 3))
    return gyr, acc, mag


def errors_deg(q_est, q_true):
    s = broad_error_series(q_est, q_true)
    return {k: np.degrees(v) for k, v in s.items()}


def run(gyr, acc, mag, dt, method="mekf", **params):
    return ahrskit.estimate(gyr, acc, mag, rate_hz=1.0 / dt, method=method, **params)


# ----------------------------------------------------------------------------------------
# Models and Jacobians
# ----------------------------------------------------------------------------------------


def _state_error(q_ref, b_ref, v_ref, q, b, v):
    e = Q.multiply(q_ref, Q.conjugate(q))
    e = e * np.sign(e[0])
    return np.concatenate([2.0 * e[1:], b_ref - b, v_ref - v])


def test_transition_matrix_matches_finite_differences(rng):
    """F of the error state = derivative of one propagation step of the nominal state."""
    dt = 0.01
    q = Q.normalize(rng.standard_normal(4))
    b = 0.05 * rng.standard_normal(3)
    v = rng.standard_normal(2)
    gyr = rng.standard_normal(3)
    acc = np.array([1.0, -2.0, 9.0])

    def prop(q, b, v):
        q = q.copy()
        W.right_rotvec_inplace(q, *((gyr - b) * dt))
        ae = Q.rotate(q, acc)
        return q, b, v + ae[:2] * dt, ae

    q1, b1, v1, ae = prop(q, b, v)
    r = np.empty(9)
    W.rotation_matrix(q1, r)
    f = np.eye(8)
    a_blk, g_blk = np.empty(9), np.empty(6)
    W.transition_blocks(r, ae, dt, a_blk, g_blk)
    f[0:3, 3:6] = a_blk.reshape(3, 3)
    f[6:8, 0:3] = g_blk.reshape(2, 3)
    eps = 1e-6
    numeric = np.empty((8, 8))
    for j in range(8):
        d = np.zeros(8)
        d[j] = eps
        qp = q.copy()
        W.left_rotvec_inplace(qp, *d[:3])
        q2, b2, v2, _ = prop(qp, b + d[3:6], v + d[6:])
        numeric[:, j] = _state_error(q2, b2, v2, q1, b1, v1) / eps
    # F takes R and ã at the end of the interval: exact to first order in Δt, the rest is
    # O((|ω| + |a|)Δt²) (entries of F - I are O(Δt) and O(gΔt) = 0.1)
    tol = 2.0 * (np.linalg.norm(gyr - b) + np.linalg.norm(acc)) * dt * dt
    np.testing.assert_allclose(numeric, f, atol=tol)


def test_covariance_propagation_equals_dense_product(rng):
    dt = 0.005
    a = rng.standard_normal((8, 8))
    p = a @ a.T
    q = Q.normalize(rng.standard_normal(4))
    ae = np.array([0.5, -1.0, 9.7])
    r = np.empty(9)
    W.rotation_matrix(q, r)
    a_blk, g_blk = np.empty(9), np.empty(6)
    W.transition_blocks(r, ae, dt, a_blk, g_blk)
    f = np.eye(8)
    f[0:3, 3:6] = a_blk.reshape(3, 3)
    f[6:8, 0:3] = g_blk.reshape(2, 3)
    qn = np.diag([1e-4] * 3 + [1e-6] * 3 + [1e-2] * 2) * dt
    expected = f @ p @ f.T + qn
    got = p.ravel().copy()
    W.propagate_covariance(got, r, ae, 1e-4, 1e-6, 1e-2, dt)
    np.testing.assert_allclose(got.reshape(8, 8), expected, rtol=1e-12, atol=1e-12)


def test_heading_measurement_and_jacobian(rng):
    """z(δθ) = atan2(m_E,x, m_E,y) is 0 at the truth; its Jacobian (h0, h1, 1) by FD."""
    q_true = Q.normalize(rng.standard_normal(4))
    m_s = Q.rotate(Q.conjugate(q_true), M_EARTH)
    r = np.empty(9)
    out = np.empty(6)

    def z_of(delta, q_from=None):
        """Measurement at the estimate exp(-δ) ⊗ q_from (δ: error of the estimate)."""
        q_est = (q_true if q_from is None else q_from).copy()
        W.left_rotvec_inplace(q_est, *(-np.asarray(delta)))
        W.rotation_matrix(q_est, r)
        W.heading_measurement(r, *m_s, out)
        return out.copy(), q_est

    base, _ = z_of([0.0, 0.0, 0.0])
    assert base[0] == pytest.approx(0.0, abs=1e-12)
    assert base[1] == pytest.approx(FIELD_UT, rel=1e-12)
    assert base[2] == pytest.approx(DIP_RAD, abs=1e-12)
    assert base[3] == pytest.approx(FIELD_UT * math.cos(DIP_RAD), rel=1e-12)
    # at the truth the field points north: h = (0, tan(dip), 1)
    assert base[4] == pytest.approx(0.0, abs=1e-12)
    assert base[5] == pytest.approx(math.tan(DIP_RAD), rel=1e-9)
    # finite differences at a perturbed estimate against the analytic (h0, h1, 1)
    z0, q0 = z_of([0.01, -0.02, 0.03])
    eps = 1e-7
    fd = [(z_of(eps * np.eye(3)[k], q0)[0][0] - z0[0]) / eps for k in range(3)]
    np.testing.assert_allclose(fd, [z0[4], z0[5], 1.0], atol=1e-5)


def test_heading_update_never_tilts(rng):
    a = rng.standard_normal((8, 8))
    p = (a @ a.T).ravel()
    p0 = p.copy().reshape(8, 8)
    dx = np.zeros(8)
    W.heading_update(p, dx, np.empty(8), 0.3, 2.4, 0.1, 0.5,
                        mekf.FROZEN_BY_MAG)
    assert dx[0] == 0.0 and dx[1] == 0.0 and dx[6] == 0.0 and dx[7] == 0.0
    assert dx[2] != 0.0
    pm = p.reshape(8, 8)
    np.testing.assert_allclose(pm, pm.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(pm) > -1e-9)
    np.testing.assert_allclose(pm[:2, :2], p0[:2, :2], atol=1e-12)


def test_tilt_error_drives_velocity_as_gravity():
    """A tilt error δθ_x makes the horizontal specific force show g·(0, -δθ_x)... via G."""
    r = np.eye(3).ravel()
    a_blk, g_blk = np.empty(9), np.empty(6)
    W.transition_blocks(r, np.array([0.0, 0.0, G]), 1.0, a_blk, g_blk)
    g_mat = g_blk.reshape(2, 3)
    np.testing.assert_allclose(g_mat @ [1e-3, 0, 0], [0.0, -G * 1e-3])
    np.testing.assert_allclose(g_mat @ [0, 1e-3, 0], [G * 1e-3, 0.0])


def test_projected_update_keeps_frozen_rows_and_psd(rng):
    a = rng.standard_normal((8, 8))
    p = (a @ a.T).ravel()
    dx = np.zeros(8)
    p0 = p.copy().reshape(8, 8)
    W.projected_update(p, dx, np.empty(8), 2, 0.1, 0.5, mekf.FROZEN_BY_MAG)
    assert dx[0] == 0.0 and dx[1] == 0.0 and dx[6] == 0.0 and dx[7] == 0.0
    assert dx[2] != 0.0
    pm = p.reshape(8, 8)
    np.testing.assert_allclose(pm, pm.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(pm) > -1e-12)
    # tilt block unchanged: the heading update carries no information into it
    np.testing.assert_allclose(pm[:2, :2], p0[:2, :2], atol=1e-12)


# ----------------------------------------------------------------------------------------
# Behaviour on simulated motion
# ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def motion():
    rng = np.random.default_rng(4)
    dt = 0.01
    n = 9000
    omega = smooth_rates(rng, n, dt, amp_rad_s=0.8)
    omega[:1500] = 0.0  # 15 s at rest first
    q = integrate(omega, dt)
    return rng, dt, omega, q


def test_gyro_bias_converges(motion):
    rng, dt, omega, q = motion
    bias = np.array([0.02, -0.015, 0.01])
    gyr, acc, mag = measure(rng, q, omega, bias=bias, gyr_noise=2e-4, acc_noise=2e-3,
                            mag_noise=0.05, dt=dt)
    est = run(gyr, acc, mag, dt)
    b = est.diagnostics["gyr_bias"]
    # at rest (after 15 s) the gyro measures the bias directly
    assert np.all(np.abs(b[1490] - bias) < 0.001)
    # and it stays right through 75 s of motion
    assert np.all(np.abs(b[-500:] - bias).max(axis=0) < 0.002)
    err = errors_deg(est.quat, q)
    assert np.sqrt(np.mean(err["total"][2000:] ** 2)) < 1.0


def test_rest_flag_on_simulation(motion):
    rng, dt, omega, q = motion
    gyr, acc, mag = measure(rng, q, omega, gyr_noise=2e-4, acc_noise=2e-3, dt=dt)
    rest = run(gyr, acc, mag, dt).diagnostics["rest"]
    assert rest[200:1500].all()  # rest declared after rest_min_time_s = 1.5 s
    assert not rest[:140].any()
    assert rest[1700:].mean() < 0.01


def test_batch_equals_stream_and_state_restore(motion):
    rng, dt, omega, q = motion
    gyr, acc, mag = measure(rng, q[:3000], omega[:3000], bias=(0.01, 0, 0), gyr_noise=1e-3,
                            acc_noise=0.01, mag_noise=0.1, dt=dt)
    batch = run(gyr, acc, mag, dt).quat
    est = ahrskit.Estimator("mekf", rate_hz=1.0 / dt)
    out = np.array([est.update(g, a, m) for g, a, m in zip(gyr, acc, mag, strict=True)])
    np.testing.assert_allclose(out, batch, rtol=0, atol=1e-12)
    # save/restore: a second estimator restored at sample 1500 continues identically
    est1 = ahrskit.Estimator("mekf", rate_hz=1.0 / dt)
    for k in range(1500):
        est1.update(gyr[k], acc[k], mag[k])
    est2 = ahrskit.Estimator("mekf", rate_hz=1.0 / dt)
    est2.set_state(est1.get_state())
    tail = np.array([est2.update(gyr[k], acc[k], mag[k]) for k in range(1500, 3000)])
    np.testing.assert_allclose(tail, batch[1500:], rtol=0, atol=1e-12)


def test_set_state_rejects_wrong_shape():
    est = ahrskit.Estimator("mekf", rate_hz=100.0)
    with pytest.raises(ValueError, match="shape"):
        est.set_state(np.zeros(5))


def test_sample_rate_independence():
    """The same continuous motion at 100 Hz and 200 Hz gives the same estimate."""
    rng = np.random.default_rng(7)
    t_end = 40.0
    out = {}
    for rate in (100.0, 200.0):
        dt = 1.0 / rate
        n = int(t_end * rate)
        t = np.arange(n) * dt
        omega = np.stack([0.6 * np.sin(0.7 * t), 0.4 * np.cos(0.5 * t), 0.3 * np.sin(0.3 * t)], 1)
        omega[t < 5.0] = 0.0
        q = integrate(omega, dt)
        gyr, acc, mag = measure(rng, q, omega, bias=(0.01, -0.01, 0.005), dt=dt)
        est = run(gyr, acc, mag, dt)
        k = n - 1
        out[rate] = (est.quat[k], est.diagnostics["gyr_bias"][k], q[k])
    e = Q.multiply(out[100.0][0], Q.conjugate(out[200.0][0]))
    assert math.degrees(2 * math.acos(min(abs(e[0]), 1.0))) < 0.2
    np.testing.assert_allclose(out[100.0][1], out[200.0][1], atol=2e-4)


@pytest.mark.parametrize("axis", [0, 1])
def test_through_gimbal_lock_and_upside_down(axis):
    """Roll through ±180° and pitch through ±90°: finite and correct."""
    dt = 0.01
    n = 4000
    omega = np.zeros((n, 3))
    omega[500:3500, axis] = 2 * math.pi / 10.0  # three full turns at 36 °/s
    q = integrate(omega, dt)
    gyr, acc, mag = measure(np.random.default_rng(1), q, omega, dt=dt)
    est = run(gyr, acc, mag, dt)
    assert np.all(np.isfinite(est.quat))
    err = errors_deg(est.quat, q)
    assert err["total"].max() < 1.0


def test_upside_down_initialisation():
    dt = 0.01
    q0 = (0.0, 1.0, 0.0, 0.0)  # 180° about x: accelerometer reads -g on z
    n = 300
    omega = np.zeros((n, 3))
    q = integrate(omega, dt, q0=q0)
    gyr, acc, mag = measure(np.random.default_rng(2), q, omega, dt=dt)
    est = run(gyr, acc, mag, dt)
    assert np.all(np.isfinite(est.quat))
    assert errors_deg(est.quat, q)["total"].max() < 0.1


def test_external_acceleration_flag_and_attenuation():
    """A sustained push flags acc_rejected; shaking is attenuated (bounded velocity)."""
    dt = 0.01
    n = 6000
    t = np.arange(n) * dt
    omega = np.zeros((n, 3))
    q = integrate(omega, dt)
    a_ext = np.zeros((n, 3))
    push = (t >= 20.0) & (t < 23.0)
    a_ext[push, 0] = 2.0  # 2 m/s² for 3 s (a vehicle, not a hand) ...
    a_ext[push.nonzero()[0] + 300, 0] = -2.0  # ... and back to rest
    shake = t >= 40.0
    a_ext[shake, 1] = 8.0 * np.sin(2 * math.pi * 2.0 * t[shake])  # 2 Hz, 0.8 g
    gyr, acc, mag = measure(np.random.default_rng(3), q, omega, dt=dt, a_ext=a_ext)
    est = run(gyr, acc, mag, dt, vel_ref_m_s=0.5)
    rej = est.diagnostics["acc_rejected"]
    assert not rej[t < 20.0].any()
    assert rej[(t > 21.0) & (t < 23.0)].mean() > 0.8
    err = errors_deg(est.quat, q)["inclination"]
    assert err[t < 20.0].max() < 0.05
    # "acc = gravity" would tilt by atan(2/g) = 11.5° during the push
    assert err[push].max() < 0.6 * math.degrees(math.atan(2.0 / G))
    assert err[(t > 36.0) & (t < 40.0)].max() < 0.5  # recovered
    # 0.8 g of shaking at 2 Hz tilts a direct "acc = gravity" filter by degrees
    assert np.sqrt(np.mean(err[t > 45.0] ** 2)) < 0.5


def test_magnetic_disturbance_flag_and_decoupling():
    """A magnet near the sensor: flagged, heading held, and roll/pitch not touched at all."""
    rng = np.random.default_rng(5)
    dt = 0.01
    n = 8000
    t = np.arange(n) * dt
    omega = smooth_rates(rng, n, dt, amp_rad_s=0.5)
    omega[t < 5.0] = 0.0
    q = integrate(omega, dt)
    offset = np.zeros((n, 3))
    magnet = (t >= 40.0) & (t < 50.0)
    offset[magnet] = [30.0, -20.0, 10.0]
    gyr, acc, mag = measure(rng, q, omega, dt=dt, gyr_noise=2e-4, acc_noise=2e-3,
                            mag_noise=0.05)
    # a magnet carried with the sensor under rotation is now estimated as hard iron and the
    # field used again (tests/test_mekf_hard_iron.py); the detector alone is checked here
    clean = run(gyr, acc, mag, dt, mag_offset_online=False)
    est = run(gyr, acc, mag + offset, dt, mag_offset_online=False)
    dist = est.diagnostics["mag_disturbed"]
    assert dist[magnet].mean() > 0.95
    assert not dist[(t > 5.0) & (t < 40.0)].any()
    assert dist[t > 52.0].mean() < 0.01
    err = errors_deg(est.quat, q)
    assert err["heading"][magnet].max() < 1.0
    # the heading update cannot tilt: inclination identical with and without the magnet
    inc_clean = errors_deg(clean.quat, q)["inclination"]
    assert np.abs(err["inclination"] - inc_clean).max() < 0.05


def test_new_steady_field_is_accepted():
    """A lasting new field (norm +30 %) seen while turning becomes the reference."""
    dt = 0.02
    n = 3500
    t = np.arange(n) * dt
    omega = np.zeros((n, 3))
    omega[:, 2] = 0.5  # turning at 29 °/s about the vertical
    omega[0] = 0.0
    q = integrate(omega, dt)
    gyr, acc, mag = measure(np.random.default_rng(8), q, omega, dt=dt)
    mag[t >= 20.0] *= 1.3
    est = run(gyr, acc, mag, dt)
    d = est.diagnostics
    assert not d["mag_disturbed"][t < 20.0].any()
    assert d["mag_disturbed"][(t > 20.5) & (t < 39.0)].all()
    assert not d["mag_disturbed"][t > 42.0].any()
    assert d["mag_ref"][-1, 0] == pytest.approx(1.3 * FIELD_UT, rel=0.02)
    assert errors_deg(est.quat, q)["heading"].max() < 1.0


def test_six_d_heading_is_gyro_only():
    dt = 0.01
    n = 3000
    omega = np.zeros((n, 3))
    omega[1000:2000, 2] = 0.5
    q = integrate(omega, dt)
    gyr, acc, _ = measure(np.random.default_rng(6), q, omega, dt=dt)
    est = ahrskit.estimate(gyr, acc, rate_hz=1.0 / dt, method="mekf-6d")
    assert not est.diagnostics["mag_disturbed"].any()
    assert np.isnan(est.diagnostics["innov_mag"]).all()
    assert errors_deg(est.quat, q)["total"].max() < 0.2


#: ``mekf``'s parameters matching :func:`model_run`'s truth.
MODEL_PARAMS = {"gyr_noise_rad_s_sqrt_hz": 0.01, "vel_noise_m_s_sqrt_hz": 0.02,
                "acc_noise_m_s2_sqrt_hz": 0.01, "mag_noise_ut_sqrt_hz": 0.2,
                "gyr_bias_rw_rad_s2_sqrt_hz": 1e-6, "mag_norm_th": 0.5,
                "gyr_bias_init_rad_s": 1e-3, "rest_gyr_th_rad_s": 1e-9}


def model_run(rng, n, dt):
    """Truth (N, 4) and readings of a run that follows the filter's model exactly.

    White gyro noise, white accelerometer noise, and a velocity that is white with the
    density the filter assumes (so the "velocity ≈ 0" measurement is exactly as noisy as
    modelled); parameters :data:`MODEL_PARAMS`.
    """
    omega = smooth_rates(rng, n, dt, amp_rad_s=0.5)
    q = integrate(omega, dt)
    vel = 0.02 / math.sqrt(dt) * rng.standard_normal((n, 3))
    vel[:, 2] = 0.0
    a_ext = np.zeros((n, 3))
    a_ext[1:] = np.diff(vel, axis=0) / dt
    bias = 1e-3 * rng.standard_normal(3)
    gyr, acc, mag = measure(rng, q, omega, bias=bias, gyr_noise=0.01, acc_noise=0.01,
                            mag_noise=0.2, a_ext=a_ext, dt=dt)
    return q, gyr, acc, mag


def test_nees_is_consistent():
    """Attitude NEES over Monte-Carlo runs of the filter's own model (:func:`model_run`) is
    χ²-consistent."""
    params = make_params(get_method("mekf"), **MODEL_PARAMS)
    rng = np.random.default_rng(11)
    dt = 0.01
    n = 1500
    runs = 40
    nees = []
    for _ in range(runs):
        q, gyr, acc, mag = model_run(rng, n, dt)
        state = mekf.initial_state()
        quat = np.empty((n, 4))
        mekf.run(state, mekf.coefficients(params), gyr, acc, mag, True, np.full(n, dt), quat,
                 np.empty((n, mekf.DIAG_SIZE)))
        e = Q.multiply(q[-1], Q.conjugate(quat[-1]))
        dth = 2.0 * e[1:] * np.sign(e[0])
        p_att = state[mekf.S_P:mekf.S_P + 64].reshape(8, 8)[:3, :3]
        nees.append(dth @ np.linalg.solve(p_att, dth))
    total = float(np.sum(nees))
    lo, hi = stats.chi2.ppf([0.005, 0.995], 3 * runs)
    assert lo < total < hi, (total, lo, hi)


# ----------------------------------------------------------------------------------------
# Registry, parameters
# ----------------------------------------------------------------------------------------


def test_registered_methods():
    spec = get_method("mekf")
    assert spec.uses_mag and spec.stream is not None and not spec.offline
    spec6 = get_method("mekf-6d")
    assert not spec6.uses_mag
    for name in ("gyr_bias", "sigma_att", "rest", "acc_rejected", "mag_disturbed"):
        assert name in spec.diagnostics


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="vel_noise_m_s_sqrt_hz"):
        make_params(get_method("mekf"), vel_noise_m_s_sqrt_hz=-1.0)
    with pytest.raises(ValueError, match="unknown parameter"):
        make_params(get_method("mekf"), tau_acc=3.0)


def test_diagnostic_shapes(motion):
    rng, dt, omega, q = motion
    gyr, acc, mag = measure(rng, q[:500], omega[:500], dt=dt)
    d = run(gyr, acc, mag, dt).diagnostics
    assert d["gyr_bias"].shape == (500, 3) and d["sigma_att"].shape == (500, 3)
    for k in ("rest", "acc_rejected", "mag_disturbed"):
        assert d[k].shape == (500,) and d[k].dtype == bool
    assert np.all(d["sigma_att"] > 0)


# ----------------------------------------------------------------------------------------
# Real data
# ----------------------------------------------------------------------------------------


def test_flags_on_real_rest_excerpt(data_dir):
    """BROAD trial 05, 64–79 s: turning, still from ~68 s to ~75.5 s, turning again."""
    z = np.load(data_dir / "rest_excerpt.npz")
    rate = float(z["rate_hz"])
    est = ahrskit.estimate(z["gyr"].astype(float), z["acc"].astype(float),
                           z["mag"].astype(float), rate_hz=rate, method="mekf")
    t = float(z["t0_s"]) + np.arange(z["gyr"].shape[0]) / rate
    moving = z["movement"]
    d = est.diagnostics
    assert d["rest"][(t > 70.0) & (t < 75.3)].all()
    assert not d["rest"][moving].any()
    assert not d["acc_rejected"].any()  # slow rotation: no external acceleration
    assert not d["mag_disturbed"].any()  # undisturbed trial
    err = errors_deg(est.quat, z["quat"].astype(float))
    settled = t > 65.0
    assert np.nanmax(err["inclination"][settled]) < 1.0
    assert np.nanmax(err["heading"][settled]) < 1.5


def _load_broad(path):
    h5py = pytest.importorskip("h5py")
    with h5py.File(path, "r") as f:
        out = {k: np.asarray(f[k], dtype=float) for k in ("imu_gyr", "imu_acc", "imu_mag",
                                                          "opt_quat")}
        out["movement"] = np.asarray(f["movement"]).astype(bool).ravel()
        out["rate"] = float(f.attrs["sampling_rate"])
    return out


@pytest.mark.broad
def test_broad_stationary_magnet_beats_vqf(broad_dir):
    """Trial 30 (a magnet in the room): vqf 2.1.2 reaches 2.57° total RMSE online."""
    from ahrskit.metrics import broad_errors

    d = _load_broad(broad_dir / "30_disturbed_stationary_magnet_C.hdf5")
    est = ahrskit.estimate(d["imu_gyr"], d["imu_acc"], d["imu_mag"], rate_hz=d["rate"],
                           method="mekf")
    assert broad_errors(est.quat, d["opt_quat"], d["movement"])["total_deg"] < 2.57
    assert est.diagnostics["mag_disturbed"][d["movement"]].mean() > 0.02  # it was seen


# ----------------------------------------------------------------------------------------
# Speed-related structure: same results, cached kernels, streaming checks
# ----------------------------------------------------------------------------------------


def test_every_kernel_is_cached_in_a_kernel_source():
    """Every compiled function of mekf and mekf-smoother is cached on disk, and defined in a
    file whose edits drop the caches (``ahrskit._jit.KERNEL_SOURCES``)."""
    from ahrskit._jit import JIT_DISABLED, kernel_files

    if JIT_DISABLED:
        pytest.skip("AHRSKIT_DISABLE_JIT is set")
    import importlib
    import inspect
    from pathlib import Path

    from numba.core.registry import CPUDispatcher

    sources = set(kernel_files())
    found = 0
    for name in ("layout", "geometry", "covariance", "step", "stream_kernels",
                 "samples", "smoother_kernels", "smoother_algebra"):
        module = importlib.import_module(f"ahrskit.filters.mekf.{name}")
        for value in vars(module).values():
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == module.__name__:
                found += 1
                assert Path(inspect.getfile(value.py_func)).resolve() in sources, value
                if not value.targetoptions.get("inline", "never") == "always":
                    # cached on disk (numba keeps a NullCache when caching is off)
                    assert type(value._cache).__name__ != "NullCache", value
    assert found > 10


def _random_spd(rng):
    a = rng.standard_normal((8, 8))
    return a @ a.T + 0.1 * np.eye(8)


@pytest.mark.parametrize("frozen", [0, mekf.FROZEN_BY_VEL, mekf.FROZEN_BY_MAG])
def test_projected_update_equals_joseph_form(rng, frozen):
    """The rank-1 upper-triangle update equals the dense Joseph form of the projected gain."""
    p = _random_spd(rng)
    h = np.zeros(8)
    h[6] = 1.0
    r = 0.3
    c = p @ h
    s = h @ c + r
    k = np.array([0.0 if (frozen >> a) & 1 else c[a] / s for a in range(8)])
    i_kh = np.eye(8) - np.outer(k, h)
    expected = i_kh @ p @ i_kh.T + r * np.outer(k, k)
    dx = np.full(8, 0.01)
    got = p.ravel().copy()
    W.projected_update(got, dx, np.empty(8), 6, 0.2, r, frozen)
    np.testing.assert_allclose(got.reshape(8, 8), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(dx, 0.01 + k * (0.2 - 0.01), rtol=1e-12, atol=1e-15)


def test_heading_update_equals_joseph_form(rng):
    p = _random_spd(rng)
    h = np.array([0.3, -1.1, 1.0, 0, 0, 0, 0, 0])
    r = 0.05
    c = p @ h
    s = h @ c + r
    frozen = mekf.FROZEN_BY_MAG
    k = np.array([0.0 if (frozen >> a) & 1 else c[a] / s for a in range(8)])
    i_kh = np.eye(8) - np.outer(k, h)
    expected = i_kh @ p @ i_kh.T + r * np.outer(k, k)
    got = p.ravel().copy()
    W.heading_update(got, np.zeros(8), np.empty(8), 0.3, -1.1, 0.1, r, frozen)
    np.testing.assert_allclose(got.reshape(8, 8), expected, rtol=1e-12, atol=1e-12)


def test_small_angle_series_matches_libm():
    """The quaternion exponential's series agrees with sin/cos to rounding below 0.1 rad."""
    for angle in (1e-9, 1e-4, 0.01, 0.05, 0.0999):
        for axis in (np.array([1.0, 0, 0]), np.array([0.3, -0.5, 0.8]) / np.linalg.norm(
                [0.3, -0.5, 0.8])):
            q = np.array([1.0, 0.0, 0.0, 0.0])
            W.right_rotvec_inplace(q, *(angle * axis))
            expected = np.r_[math.cos(angle / 2), math.sin(angle / 2) * axis]
            np.testing.assert_allclose(q, expected, rtol=0, atol=3e-16)


def test_stream_rejects_bad_samples_and_keeps_state():
    est = ahrskit.Estimator("mekf", rate_hz=100.0)
    g, a, m = np.zeros(3), np.array([0.0, 0.0, G]), np.array([0.0, 20.0, -40.0])
    for _ in range(5):
        est.update(g, a, m)
    state = est.get_state()
    with pytest.raises(ValueError):
        est.update(np.array([0.0, math.nan, 0.0]), a, m)
    with pytest.raises(ValueError, match="shape"):
        est.update(np.zeros(4), a, m)
    np.testing.assert_array_equal(est.get_state(), state)
    # a magnetometer sample that cannot be a field is no sample, not an error
    q_inf = est.update(g, a, np.array([math.inf, 0.0, 0.0]))
    est.set_state(state)
    np.testing.assert_array_equal(q_inf, est.update(g, a, None))
    est.set_state(state)
    # lists and other dtypes take the converting path, with the same result
    q1 = est.update(g, a, m)
    est.set_state(state)
    q2 = est.update([0.0, 0.0, 0.0], np.array([0.0, 0.0, G], dtype=np.float32).astype(float),
                    m.tolist())
    np.testing.assert_array_equal(q1, q2)
    # strided views are read as such; other shapes take the converting path and fail there
    est.set_state(state)
    q3 = est.update(np.c_[g, g].T[0], np.c_[a, a].T[1], np.c_[m, -m].T[0])
    np.testing.assert_array_equal(q1, q3)
    with pytest.raises(ValueError):
        est.update(g.reshape(3, 1), a, m)
    with pytest.raises(ValueError):
        est.update(g, a, np.zeros(2))
    six = ahrskit.Estimator("mekf-6d", rate_hz=100.0)
    assert six.update(g, a, m).shape == (4,)
    with pytest.raises(ValueError):
        six.update(g, np.array([0.0, 0.0, math.nan]))


def test_state_covariance_is_full_and_symmetric(motion):
    _, dt, omega, q = motion
    rng = np.random.default_rng(7)
    gyr, acc, mag = measure(rng, q[:500], omega[:500], gyr_noise=0.01, acc_noise=0.05,
                            mag_noise=0.3, dt=dt)
    est = ahrskit.Estimator("mekf", rate_hz=1.0 / dt)
    for k in range(500):
        est.update(gyr[k], acc[k], mag[k])
    state = est.get_state()
    p = state["cov"]
    np.testing.assert_array_equal(p, np.asarray(state)[mekf.S_P:mekf.S_P + 64].reshape(8, 8))
    np.testing.assert_array_equal(p, p.T)
    assert np.all(np.linalg.eigvalsh(p) > 0.0)


def test_small_atan2_series_matches_libm(rng):
    from ahrskit.filters import small_angles as K

    x = rng.uniform(0.1, 100.0, 2000)
    for y in (x * rng.uniform(-0.125, 0.125, 2000), x * rng.uniform(-5, 5, 2000)):
        got = np.array([K.atan2_small(a, b) for a, b in zip(y, x, strict=True)])
        np.testing.assert_allclose(got, np.arctan2(y, x), rtol=4e-16, atol=1e-300)
    assert K.atan2_small(1.0, -1.0) == math.atan2(1.0, -1.0)
    assert K.atan2_small(0.0, 2.0) == 0.0
