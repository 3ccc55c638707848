r"""``paper-ekf``: the paper's two decoupled EKFs (Algorithm 1, Table 5).

* **EKF1** — state :math:`x = (φ, θ)`, process model eq. 1–2 discretised with forward Euler,
  :math:`x_k = x_{k-1} + Δt\, f(x_{k-1}, ω_k)`, Jacobian :math:`A = I + Δt\,∂f/∂x` with

  .. math::
      \frac{∂\dot φ}{∂φ} = \tan θ(\cos φ\,ω_y - \sin φ\,ω_z), \quad
      \frac{∂\dot φ}{∂θ} = \frac{\sin φ\,ω_y + \cos φ\,ω_z}{\cos^2 θ}, \quad
      \frac{∂\dot θ}{∂φ} = -\sin φ\,ω_y - \cos φ\,ω_z, \quad
      \frac{∂\dot θ}{∂θ} = 0;

  measurement :math:`z = (φ_a, θ_a)` from eq. 4–5, :math:`H = I`.
* **EKF2** — state :math:`ψ`, process model eq. 3 (corrected) with EKF1's roll and pitch,
  :math:`A = 1`; measurement the tilt-compensated heading eq. 6–8 computed with EKF1's
  updated roll and pitch, :math:`H = 1`. Without a magnetometer EKF2 only integrates the
  gyro, and yaw drifts.

Both innovations are wrapped to ±π. Noise, two ways:

* ``paper`` preset (Table 5): :math:`x_0 = 0`, :math:`P_0 = 10`, :math:`Q = 0.001`,
  :math:`R = 0.03` *per step*. Their effect depends on the sample rate: the steady-state gain
  :math:`K ≈ \sqrt{Q/R} ≈ 0.17` means a time constant of about 6 samples, whatever the rate.
* ``default`` preset: densities. :math:`Q = q\,Δt` with :math:`\sqrt q` the gyro angle
  random walk (rad/s/√Hz), :math:`R = r / Δt` with :math:`\sqrt r` the accelerometer (or
  magnetometer) angle noise density (rad/√Hz). The time constant :math:`τ ≈ \sqrt{r/q}` is
  then the same at any sample rate.

Gimbal lock: at pitch ±90° eq. 1 and 3 divide by :math:`\cos θ`. What the kernel does:

1. *Propagation* (``exact_propagation``, default preset): the angles are moved by the exact
   rotation of the step, :math:`q(x) ⊗ \exp(ωΔt/2)`, converted back to ZYX angles — the same
   model without any division, so crossing the lock costs nothing. The paper preset keeps the
   forward-Euler step with :math:`|\cos θ| ≥ 10^{-3}` (:data:`ahrskit.models.COS_PITCH_MIN`):
   finite, but it errs near the lock.
2. *Covariance*: the Jacobian uses :math:`|\cos θ| ≥ 0.05` (3° from the lock), so P stays
   bounded where the linearisation means nothing.
3. *Measurement* (``tilt_weighted_roll``): eq. 4's roll carries no information when
   :math:`a_y, a_z → 0`; its variance is scaled by :math:`|a|^2/(a_y^2 + a_z^2)`.
4. *Fold*: whenever pitch leaves [-90°, 90°] the state is mapped to the equivalent triple
   :math:`(φ + π, ±π - θ, ψ + π)` (and the sign of the roll–pitch covariance flipped).

Roll and yaw are individually undefined at the lock itself; the output quaternion is not.
Tested by spinning through ±90° pitch and ±180° roll (``tests/test_paper_ekf.py``).

Diagnostics (``Estimate.diagnostics``): ``acc_roll``, ``acc_pitch`` (N,) rad, eq. 4–5;
``mag_yaw`` (N,) rad, eq. 6–8 with EKF1's roll/pitch (NaN without magnetometer);
``sigma_att`` (N, 3) rad, the 1-σ of roll, pitch, yaw from P.
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ahrskit._fastmath import fast_atan2, fast_atan2_inline, fast_sincos, fast_sincos_inline
from ahrskit._jit import buffer_at, njit, pool_append
from ahrskit.filters.base import (
    CompiledStream,
    MethodSpec,
    compiled_entry,
    register,
    run_batch_kernel,
)
from ahrskit.models import COS_PITCH_MIN
from ahrskit.validation import check_positive

#: |cos θ| floor used in the Jacobian A (θ within ~3° of ±90°).
COS_PITCH_MIN_JACOBIAN = 0.05

HALF_PI = 0.5 * math.pi
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class PaperEkfParams:
    """Parameters of ``paper-ekf``.

    Attributes
    ----------
    gyr_noise_rad_s_sqrt_hz : float
        √q, density of the error of gyro-integrated angles (white noise plus what is left of
        bias and scale errors), rad/s/√Hz. ``Q = q·Δt``. Larger: trusts the gyro less.
    acc_angle_noise_rad_sqrt_hz : float
        √r of the accelerometer roll/pitch (eq. 4–5), rad/√Hz: sensor noise and, mostly,
        external acceleration. ``R = r/Δt``. Larger: follows the accelerometer more slowly.
    mag_angle_noise_rad_sqrt_hz : float
        √r of the magnetic heading (eq. 6–8), rad/√Hz.
    q_per_step_rad2, r_acc_per_step_rad2, r_mag_per_step_rad2 : float or None
        Per-step variances (rad²) as in Table 5. When all three are set they replace the
        densities above (and the behaviour then depends on the sample rate).
    p0_rad2 : float
        Initial variance of every angle, rad².
    init_from_first_sample : bool
        Start from the first sample's accelerometer roll/pitch and magnetic heading; the
        paper starts from x0 = 0 (False).
    declination_rad : float
        Magnetic declination, rad, east positive (0: yaw against magnetic north).
    exact_propagation : bool
        Propagate the angles by the exact rotation ``q(x) ⊗ exp(ω Δt / 2)`` (the same model,
        eq. 1–3, integrated without the 1/cos θ singularity) instead of the paper's forward
        Euler step. The covariance still uses the Jacobian A of eq. 1–2.
    tilt_weighted_roll : bool
        Scale the roll measurement variance by ``g² / (a_y² + a_z²)``: eq. 4 loses all
        information as pitch nears ±90° (a_y, a_z → 0), and so must its weight.
    """

    gyr_noise_rad_s_sqrt_hz: float = 0.01
    acc_angle_noise_rad_sqrt_hz: float = 0.02
    mag_angle_noise_rad_sqrt_hz: float = 0.03
    q_per_step_rad2: float | None = None
    r_acc_per_step_rad2: float | None = None
    r_mag_per_step_rad2: float | None = None
    p0_rad2: float = 10.0
    init_from_first_sample: bool = True
    declination_rad: float = 0.0
    exact_propagation: bool = True
    tilt_weighted_roll: bool = True

    @property
    def per_step(self) -> bool:
        """True when the Table-5 style per-step variances are in use."""
        return self.q_per_step_rad2 is not None

    def validate(self) -> None:
        """Raise ``ValueError`` for non-positive noise or a half-set per-step triple."""
        steps = (self.q_per_step_rad2, self.r_acc_per_step_rad2, self.r_mag_per_step_rad2)
        if any(v is None for v in steps) and not all(v is None for v in steps):
            raise ValueError(
                "q_per_step_rad2, r_acc_per_step_rad2 and r_mag_per_step_rad2 go together: "
                "set all three (Table 5 style) or none (densities)"
            )
        values = {
            "gyr_noise_rad_s_sqrt_hz": self.gyr_noise_rad_s_sqrt_hz,
            "acc_angle_noise_rad_sqrt_hz": self.acc_angle_noise_rad_sqrt_hz,
            "mag_angle_noise_rad_sqrt_hz": self.mag_angle_noise_rad_sqrt_hz,
            "p0_rad2": self.p0_rad2,
        }
        if self.per_step:
            values.update(zip(("q_per_step_rad2", "r_acc_per_step_rad2", "r_mag_per_step_rad2"),
                              steps, strict=True))
        check_positive(values)


#: Table 5 of the paper, exactly: x0 = 0, P0 = 10, Q = 0.001, R = 0.03 per step.
PAPER = PaperEkfParams(
    q_per_step_rad2=0.001,
    r_acc_per_step_rad2=0.03,
    r_mag_per_step_rad2=0.03,
    p0_rad2=10.0,
    init_from_first_sample=False,
    exact_propagation=False,
    tilt_weighted_roll=False,
)
#: Densities for the paper's slow platform (time constant τ = √(r/q) = 2 s for roll/pitch,
#: 3 s for yaw), checked with ``ahrskit demo``: the gyro error density is that of a
#: calibrated MPU (white noise plus residual bias and scale), the angle noise that of the
#: accelerometer/magnetometer angles at rest.
DEFAULT = PaperEkfParams()
#: The one set for all 12 BROAD trials in ../shared/data/broad (mean total RMSE 11.75°,
#: against 14.15° for ``default``), chosen by
#: ``ahrskit tune ../shared/data/broad --method paper-ekf
#: --param gyr_noise_rad_s_sqrt_hz=0.001:0.3:log --param acc_angle_noise_rad_sqrt_hz=0.005:2:log
#: --param mag_angle_noise_rad_sqrt_hz=0.005:2:log --iterations 3`` (tuned/paper-ekf.broad.json).
#: Not the default: it trusts the accelerometer 10× less, which hand-held motion wants and a
#: platform does not.
BROAD = PaperEkfParams(acc_angle_noise_rad_sqrt_hz=0.27144, mag_angle_noise_rad_sqrt_hz=0.051390)
PRESETS = {"default": DEFAULT, "paper": PAPER, "broad": BROAD}

# Coefficient slots.
_C_PER_STEP, _C_Q, _C_RA, _C_RM, _C_P0, _C_INIT, _C_DECL, _C_EXACT, _C_TILTW = range(9)
COEF_SIZE = 9
# State slots: roll, pitch, yaw, P (2×2 symmetric: p00, p01, p11), P_yaw, initialised; then a
# cache of the current attitude, so that no step recomputes what the previous one knew:
# sin/cos of roll and pitch, and sin/cos of their halves (the quaternion q_y(θ) ⊗ q_x(φ)).
_S_ROLL, _S_PITCH, _S_YAW, _S_P00, _S_P01, _S_P11, _S_PY, _S_INIT = range(8)
_S_SR, _S_CR, _S_SP, _S_CP = range(8, 12)
_S_SHR, _S_CHR, _S_SHP, _S_CHP = range(12, 16)
STATE_SIZE = 16
DIAG_SIZE = 6
#: Below this |ω Δt|² (rad²) exp(ω Δt / 2) is a series (|ω Δt| < 0.2 rad: 57 rad/s at 286 Hz).
_SERIES_MAX_ANGLE2 = 0.04
# cos(x/2) and sin(x/2)/x as series in y = x²/4 (terms up to y⁵; the next is < 3e-21).
_EC = tuple((-1.0) ** n / math.factorial(2 * n) for n in range(6))
_ES = tuple(0.5 * (-1.0) ** n / math.factorial(2 * n + 1) for n in range(6))
E0, E1, E2, E3, E4, E5 = _EC
F0, F1, F2, F3, F4, F5 = _ES


def coefficients(params: PaperEkfParams) -> NDArray[np.float64]:
    """Coefficient vector of ``params`` (variances; densities are scaled by Δt per step)."""
    if params.per_step:
        q, ra, rm = params.q_per_step_rad2, params.r_acc_per_step_rad2, params.r_mag_per_step_rad2
    else:
        q = params.gyr_noise_rad_s_sqrt_hz**2
        ra = params.acc_angle_noise_rad_sqrt_hz**2
        rm = params.mag_angle_noise_rad_sqrt_hz**2
    return np.array(
        [
            1.0 if params.per_step else 0.0,
            q,
            ra,
            rm,
            params.p0_rad2,
            1.0 if params.init_from_first_sample else 0.0,
            params.declination_rad,
            1.0 if params.exact_propagation else 0.0,
            1.0 if params.tilt_weighted_roll else 0.0,
        ]
    )


def initial_state() -> NDArray[np.float64]:
    """A fresh state (initialised on the first sample)."""
    return np.zeros(STATE_SIZE)


@njit(inline="always", error_model="numpy")
def wrap_pi(a):
    """Wrap to [-π, π) without a division (angles here are at most a few turns off)."""
    while a >= math.pi:
        a -= TWO_PI
    while a < -math.pi:
        a += TWO_PI
    return a


@njit(inline="always", error_model="numpy")
def quat_from_half_angles(shr, chr_, shp, chp, shy, chy):
    """ZYX quaternion ``(w, x, y, z)`` from the sines/cosines of the half angles."""
    return (chy * chp * chr_ + shy * shp * shr,
            chy * chp * shr - shy * shp * chr_,
            chy * shp * chr_ + shy * chp * shr,
            shy * chp * chr_ - chy * shp * shr)


@njit(inline="always", error_model="numpy")
def rotation_step(rx, ry, rz):
    r"""``(w, x, y, z)`` of :math:`\exp(r/2)` for a rotation vector r (rad).

    A series in :math:`|r|^2` for :math:`|r| < 0.2` (no sqrt, no trig), else exact.
    """
    a2 = rx * rx + ry * ry + rz * rz
    if a2 < _SERIES_MAX_ANGLE2:
        y = 0.25 * a2
        dw = E0 + y * (E1 + y * (E2 + y * (E3 + y * (E4 + y * E5))))
        k = F0 + y * (F1 + y * (F2 + y * (F3 + y * (F4 + y * F5))))
    else:
        angle = math.sqrt(a2)
        sh, dw = fast_sincos_inline(0.5 * angle)
        k = sh / angle
    return dw, k * rx, k * ry, k * rz


@njit(inline="always", error_model="numpy")
def euler_of_quaternion(w, x, y, z):
    """ZYX (roll, pitch, yaw) in rad of ``[w, x, y, z]``; pitch in [-π/2, π/2].

    Three :func:`fast_atan2`: pitch as ``atan2(-R₂₀, hypot(R₀₀, R₁₀))`` is accurate at ±90°
    (where ``asin`` is steep).
    """
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (w * z + x * y)
    return (
        fast_atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)),
        fast_atan2(2.0 * (w * y - z * x), math.sqrt(r00 * r00 + r10 * r10)),
        fast_atan2(r10, r00),
    )


@njit(inline="always", error_model="numpy")
def rotate_quaternion(qw, qx, qy, qz, gx, gy, gz, dt):
    """Angles of q ⊗ exp(ω Δt / 2) for a unit quaternion q (rad, rad/s, s)."""
    dw, dx, dy, dz = rotation_step(gx * dt, gy * dt, gz * dt)
    return euler_of_quaternion(
        qw * dw - qx * dx - qy * dy - qz * dz,
        qw * dx + qx * dw + qy * dz - qz * dy,
        qw * dy - qx * dz + qy * dw + qz * dx,
        qw * dz + qx * dy - qy * dx + qz * dw,
    )


@njit(error_model="numpy")
def rotate_euler(roll, pitch, yaw, gx, gy, gz, dt):
    """Angles of q(φ, θ, ψ) ⊗ exp(ω Δt / 2): eq. 1–3 integrated exactly over one step.

    No 1/cos θ anywhere, so the gimbal lock is crossed without error (the returned pitch is
    in [-π/2, π/2]; past the lock roll and yaw come back shifted by π).
    """
    shr, chr_ = fast_sincos(0.5 * roll)
    shp, chp = fast_sincos(0.5 * pitch)
    shy, chy = fast_sincos(0.5 * yaw)
    qw, qx, qy, qz = quat_from_half_angles(shr, chr_, shp, chp, shy, chy)
    return rotate_quaternion(qw, qx, qy, qz, gx, gy, gz, dt)


@njit(inline="always", error_model="numpy")
def clamp_cos(c, floor):
    """``c`` kept at ``|c| ≥ floor`` with its sign."""
    if c >= 0.0:
        return max(c, floor)
    return min(c, -floor)


@njit(error_model="numpy")
def jacobian_cos_pitch(pitch):
    """cos θ for the Jacobian, kept at |cos θ| ≥ COS_PITCH_MIN_JACOBIAN.

    Within 3° of the lock the linearisation is meaningless and 1/cos²θ would blow the
    covariance up by 10⁶, making the next update jump to whatever the accelerometer says.
    """
    return clamp_cos(math.cos(pitch), COS_PITCH_MIN_JACOBIAN)


# --- one sample, in pieces -----------------------------------------------------------------
# The streaming step calls these in order for one sample; the batch loop calls the same
# functions in passes over a block of samples (see :func:`run`), so both give the same bits.
# EKF1's tilt (roll, pitch) never waits for EKF2's yaw: the exact propagation of roll and
# pitch does not involve yaw, and the yaw step only needs the tilt and a yaw increment.


@njit(inline="always", error_model="numpy")
def tilt_measurement(ax, ay, az):
    r"""Eq. 4–5 and the roll weight: ``(φ_a, θ_a, |a|²/(a_y² + a_z²))`` (rad, rad, 1).

    φ_a = atan2(a_y, a_z), θ_a = atan2(−a_x, √(a_y² + a_z²)). The weight scales the roll
    variance when ``tilt_weighted_roll``: eq. 4 carries no roll information at pitch ±90°.
    """
    ayz2 = ay * ay + az * az
    return (fast_atan2_inline(ay, az), fast_atan2_inline(-ax, math.sqrt(ayz2)),
            (ax * ax + ayz2) / (ayz2 + 1e-12))


@njit(inline="always", error_model="numpy")
def fold_tilt(roll, pitch, p01):
    """Pitch back into [-π/2, π/2]: (φ+π, ±π−θ), P₀₁ → −P₀₁; returns (φ, θ, P₀₁, folded).

    The equivalent triple also turns yaw by π: ``folded`` (0 or 1) tells the yaw step.
    """
    if pitch > HALF_PI or pitch < -HALF_PI:
        return (wrap_pi(roll + math.pi), (math.pi if pitch > 0.0 else -math.pi) - pitch,
                -p01, 1.0)
    return roll, pitch, p01, 0.0


@njit(inline="always", error_model="numpy")
def rotation_matrix_step(rx, ry, rz):
    r"""The rotation matrix of :math:`\exp(r/2)` (:func:`rotation_step`), row by row (9 floats)."""
    w, x, y, z = rotation_step(rx, ry, rz)
    return (1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
            2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
            2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))


@njit(inline="always", error_model="numpy")
def exact_tilt_rotation(sr, cr, sp, cp, d):
    r"""Eq. 1–3 integrated exactly over one step, without yaw.

    With R = R_z(ψ) T, T = R_y(θ) R_x(φ), the step gives R' = R ΔR (``d``: ΔR row by row,
    :func:`rotation_matrix_step`). Roll and pitch live in the third row of R, which yaw does
    not touch: g' = g ΔR with g = (−sin θ, sin φ cos θ, cos φ cos θ), and φ' = atan2(g'₁, g'₂),
    θ' = atan2(−g'₀, hypot(g'₁, g'₂)) (accurate at ±90°; no 1/cos θ anywhere). A rotation
    about z on the left only turns the first column: the yaw changes by ψ_r = atan2(T'₁₀, T'₀₀)
    of T' = T ΔR (left to :func:`yaw_increment`). Returns (φ', θ', T'₁₀, T'₀₀).

    The third row is the short path from one sample's angles to the next (three products per
    entry, one hypot); the first column does not feed the recursion.
    """
    g0, g1, g2 = -sp, sr * cp, cr * cp
    n0 = g0 * d[0] + g1 * d[3] + g2 * d[6]
    n1 = g0 * d[1] + g1 * d[4] + g2 * d[7]
    n2 = g0 * d[2] + g1 * d[5] + g2 * d[8]
    roll = fast_atan2_inline(n1, n2)
    pitch = fast_atan2_inline(-n0, math.sqrt(n1 * n1 + n2 * n2))
    t0, t1, t2 = cp, sp * sr, sp * cr  # first row of T; the second is (0, cos φ, −sin φ)
    t00 = t0 * d[0] + t1 * d[3] + t2 * d[6]
    t10 = cr * d[3] - sr * d[6]
    return roll, pitch, t10, t00


@njit(inline="always", error_model="numpy")
def predict_tilt(t, q, gx, gy, gz, d, dt, exact):
    """EKF1 prediction: eq. 1–2 (exact or forward Euler), P⁻ = A P Aᵀ + Q.

    ``t`` is the tilt tuple (see :func:`tilt_tuple`), ``d`` the step rotation ΔR of
    exp(ωΔt/2) row by row (used when ``exact``). Returns (φ, θ, p00, p01, p11, yaw_y,
    yaw_x, folds): the yaw increment of the step is atan2(yaw_y, yaw_x) (exact) or yaw_y
    (Euler), plus ``folds``·π.
    """
    roll, pitch, p00, p01, p11, sr, cr, sp, cp = t[:9]
    u = sr * gy + cr * gz  # appears in eq. 1, 3 and in ∂φ̇/∂θ
    v = cr * gy - sr * gz  # eq. 2, and ∂φ̇/∂φ = tan θ · v
    if exact:
        roll_n, pitch_n, yaw_y, yaw_x = exact_tilt_rotation(sr, cr, sp, cp, d)
        if abs(pitch + dt * v) > HALF_PI:  # the step went over the lock: folded triple
            p01 = -p01
    else:
        cps = clamp_cos(cp, COS_PITCH_MIN)
        roll_n = roll + dt * (gx + sp / cps * u)
        pitch_n = pitch + dt * v
        yaw_y, yaw_x = dt * u / cps, 0.0
    inv_cj = 1.0 / clamp_cos(cp, COS_PITCH_MIN_JACOBIAN)
    a00 = 1.0 + dt * (sp * inv_cj) * v
    a01 = dt * u * (inv_cj * inv_cj)
    a10 = -dt * u
    # P⁻ = A P Aᵀ + Q with A = [[a00, a01], [a10, 1]]
    t00 = a00 * p00 + a01 * p01
    t01 = a00 * p01 + a01 * p11
    t10 = a10 * p00 + p01
    t11 = a10 * p01 + p11
    n00 = t00 * a00 + t01 * a01 + q
    n01 = t00 * a10 + t01
    n11 = t10 * a10 + t11 + q
    roll_n, pitch_n, n01, folds = fold_tilt(roll_n, pitch_n, n01)
    return wrap_pi(roll_n), pitch_n, n00, n01, n11, yaw_y, yaw_x, folds


@njit(inline="always", error_model="numpy")
def update_tilt(roll, pitch, p00, p01, p11, r_pitch, r_roll, acc_roll, acc_pitch):
    """EKF1 update with H = I: K = P⁻(P⁻ + R)⁻¹, x += K ν (ν wrapped), P = (I − K)P⁻.

    Returns (φ, θ, p00, p01, p11, folded).
    """
    s00, s11 = p00 + r_roll, p11 + r_pitch
    inv_det = 1.0 / (s00 * s11 - p01 * p01)
    i00, i01, i11 = s11 * inv_det, -p01 * inv_det, s00 * inv_det
    k00 = p00 * i00 + p01 * i01
    k01 = p00 * i01 + p01 * i11
    k10 = p01 * i00 + p11 * i01
    k11 = p01 * i01 + p11 * i11
    nu0 = wrap_pi(acc_roll - roll)
    nu1 = wrap_pi(acc_pitch - pitch)
    roll = wrap_pi(roll + k00 * nu0 + k01 * nu1)
    pitch = pitch + k10 * nu0 + k11 * nu1
    # (I − K) P⁻, symmetrised
    n00 = (1.0 - k00) * p00 - k01 * p01
    n01 = 0.5 * (((1.0 - k00) * p01 - k01 * p11) + (-k10 * p00 + (1.0 - k11) * p01))
    n11 = -k10 * p01 + (1.0 - k11) * p11
    roll, pitch, n01, folded = fold_tilt(roll, pitch, n01)
    return roll, pitch, n00, n01, n11, folded


@njit(inline="always", error_model="numpy")
def tilt_tuple(roll, pitch, p00, p01, p11):
    """(φ, θ, p00, p01, p11, sin φ, cos φ, sin θ, cos θ, sin φ/2, cos φ/2, sin θ/2, cos θ/2).

    The trigonometric cache is computed once per step and reused by the heading (eq. 6–8),
    the output quaternion and the next prediction: two sincos of half angles.
    """
    shr, chr_ = fast_sincos_inline(0.5 * roll)
    shp, chp = fast_sincos_inline(0.5 * pitch)
    return (roll, pitch, p00, p01, p11, 2.0 * shr * chr_, (chr_ - shr) * (chr_ + shr),
            2.0 * shp * chp, (chp - shp) * (chp + shp), shr, chr_, shp, chp)


@njit(inline="always", error_model="numpy")
def tilt_step(t, q, r_pitch, r_roll, exact, gx, gy, gz, d, acc_roll, acc_pitch, dt):
    """EKF1, one sample: returns (tilt tuple, yaw_y, yaw_x, folds) (see :func:`predict_tilt`)."""
    roll, pitch, p00, p01, p11, yaw_y, yaw_x, folds = predict_tilt(t, q, gx, gy, gz, d, dt,
                                                                   exact)
    roll, pitch, p00, p01, p11, folded = update_tilt(roll, pitch, p00, p01, p11, r_pitch,
                                                     r_roll, acc_roll, acc_pitch)
    return tilt_tuple(roll, pitch, p00, p01, p11), yaw_y, yaw_x, folds + folded


@njit(inline="always", error_model="numpy")
def yaw_increment(yaw_y, yaw_x, folds, exact):
    """Yaw change of one step, rad: ψ_r = atan2(R₁₀, R₀₀) (exact) or Δt·ψ̇ (Euler), + folds·π."""
    base = fast_atan2_inline(yaw_y, yaw_x) if exact else yaw_y
    return base + folds * math.pi


@njit(inline="always", error_model="numpy")
def levelled_field(sr, cr, sp, cp, mx, my, mz):
    """Eq. 6–7: the horizontal field (B_fx, B_fy) of m levelled with roll and pitch (sin/cos)."""
    return mx * cp + (my * sr + mz * cr) * sp, my * cr - mz * sr


@njit(inline="always", error_model="numpy")
def heading_measurement(shr, chr_, shp, chp, mx, my, mz, declination):
    """Eq. 6–8 (ENU) with EKF1's roll and pitch given by their half-angle sines/cosines, rad."""
    sr, cr = 2.0 * shr * chr_, (chr_ - shr) * (chr_ + shr)
    sp, cp = 2.0 * shp * chp, (chp - shp) * (chp + shp)
    bfx, bfy = levelled_field(sr, cr, sp, cp, mx, my, mz)
    return fast_atan2_inline(bfx, bfy) - declination


@njit(error_model="numpy")
def tilt_heading(roll, pitch, mx, my, mz, declination):
    """Eq. 6–8 (ENU): yaw of the field levelled with roll and pitch (rad), rad."""
    sr, cr = fast_sincos(roll)
    sp, cp = fast_sincos(pitch)
    bfx, bfy = levelled_field(sr, cr, sp, cp, mx, my, mz)
    return fast_atan2(bfx, bfy) - declination


@njit(inline="always", error_model="numpy")
def heading_step(yaw, py, q, r_mag, dyaw, mag_yaw, has_mag):
    """EKF2, one sample: ψ⁻ = ψ + Δψ, P⁻ = P + Q; with a heading, K = P⁻/(P⁻ + R), H = 1."""
    yaw = wrap_pi(yaw + dyaw)
    py = py + q
    if has_mag:
        k = py / (py + r_mag)
        yaw = wrap_pi(yaw + k * wrap_pi(mag_yaw - yaw))
        py = (1.0 - k) * py
    return yaw, py


@njit(inline="always", error_model="numpy")
def output_quaternion(shr, chr_, shp, chp, yaw):
    """The ZYX quaternion (w, x, y, z) of the estimate."""
    shy, chy = fast_sincos_inline(0.5 * yaw)
    return quat_from_half_angles(shr, chr_, shp, chp, shy, chy)


@njit(error_model="numpy")
def initial_attitude(cf, acc_roll, acc_pitch, mx, my, mz, has_mag):
    """(tilt tuple, ψ, P_ψ) at the first sample: its angles (or zeros), P = P₀."""
    p0 = cf[_C_P0]
    if cf[_C_INIT] == 0.0:
        return tilt_tuple(0.0, 0.0, p0, 0.0, p0), 0.0, p0
    yaw = tilt_heading(acc_roll, acc_pitch, mx, my, mz, cf[_C_DECL]) if has_mag else 0.0
    return tilt_tuple(acc_roll, acc_pitch, p0, 0.0, p0), yaw, p0


# --- state arrays ----------------------------------------------------------------------------


@njit(inline="always", error_model="numpy")
def load_state(s):
    """The state array (STATE_SIZE floats from index 0) as a tuple."""
    return (s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12],
            s[13], s[14], s[15])


@njit(inline="always", error_model="numpy")
def tilt_of_state(st):
    """The tilt tuple (:func:`tilt_tuple`) of a state tuple."""
    return (st[_S_ROLL], st[_S_PITCH], st[_S_P00], st[_S_P01], st[_S_P11], st[_S_SR],
            st[_S_CR], st[_S_SP], st[_S_CP], st[_S_SHR], st[_S_CHR], st[_S_SHP], st[_S_CHP])


@njit(inline="always", error_model="numpy")
def state_of(t, yaw, py):
    """The state tuple (layout ``_S_*``, started) of a tilt tuple, ψ and P_ψ."""
    return (t[0], t[1], yaw, t[2], t[3], t[4], py, 1.0, t[5], t[6], t[7], t[8], t[9], t[10],
            t[11], t[12])


@njit(error_model="numpy")
def store_state(st, s):
    """Write a state tuple into the state array ``s``."""
    for i in range(STATE_SIZE):
        s[i] = st[i]


@njit(inline="always", error_model="numpy")
def load_coefficients(c, o):
    """The coefficient array (from ``o``) as a tuple."""
    return (c[o], c[o + 1], c[o + 2], c[o + 3], c[o + 4], c[o + 5], c[o + 6], c[o + 7],
            c[o + 8])


@njit(error_model="numpy")
def refresh_cache(s):
    """Recompute the trigonometric cache of a state array from its angles (after set_state)."""
    t = tilt_tuple(s[_S_ROLL], s[_S_PITCH], s[_S_P00], s[_S_P01], s[_S_P11])
    store_state(state_of(t, s[_S_YAW], s[_S_PY]), s)


# --- batch: passes over blocks ---------------------------------------------------------------

#: Samples per block of :func:`run` (its scratch rows stay in the L1 cache).
BLOCK = 128
# Scratch rows of a block (structure of arrays: the vectorised passes read contiguous rows).
(_W_GX, _W_GY, _W_GZ, _W_AX, _W_AY, _W_AZ, _W_MX, _W_MY, _W_MZ, _W_ROLL_A, _W_PITCH_A, _W_Q,
 _W_RA, _W_RR, _W_RM, _W_SHR, _W_CHR, _W_SHP, _W_CHP, _W_YAW_Y, _W_YAW_X, _W_FOLDS, _W_DYAW,
 _W_MAG_YAW, _W_YAW, _W_QW, _W_QX, _W_QY, _W_QZ) = range(29)
_W_D = 29  # rows _W_D.._W_D + 8: the step rotation ΔR, row by row
_W_ROWS = 38


@njit(inline="always", error_model="numpy")
def measurement_noise(cf, dt, weight):
    """(Q, R_pitch, R_roll, R_mag) of one step, rad²: per step (Table 5) or densities
    (q·Δt, r/Δt); R_roll scaled by the tilt weight when ``tilt_weighted_roll``."""
    if cf[_C_PER_STEP] != 0.0:
        q, ra, rm = cf[_C_Q], cf[_C_RA], cf[_C_RM]
    else:
        q, ra, rm = cf[_C_Q] * dt, cf[_C_RA] / dt, cf[_C_RM] / dt
    return q, ra, (ra * weight if cf[_C_TILTW] != 0.0 else ra), rm


@njit(error_model="numpy")
def prepare_pass(cf, gyr, acc, dt, i0, m, w, d_out):
    """The sample-only part of EKF1 for samples i0..i0+m (vectorised).

    Eq. 4–5 (rows ROLL_A, PITCH_A and d_out[:, 0:2]), the noise of the step (Q, RA, RR, RM)
    and, for the exact propagation, the step rotation ΔR of exp(ωΔt/2) (rows D..D+8).
    """
    for k in range(m):
        w[_W_AX, k], w[_W_AY, k], w[_W_AZ, k] = acc[i0 + k, 0], acc[i0 + k, 1], acc[i0 + k, 2]
        w[_W_GX, k], w[_W_GY, k], w[_W_GZ, k] = gyr[i0 + k, 0], gyr[i0 + k, 1], gyr[i0 + k, 2]
    for k in range(m):
        acc_roll, acc_pitch, weight = tilt_measurement(w[_W_AX, k], w[_W_AY, k], w[_W_AZ, k])
        w[_W_ROLL_A, k], w[_W_PITCH_A, k] = acc_roll, acc_pitch
        w[_W_Q, k], w[_W_RA, k], w[_W_RR, k], w[_W_RM, k] = measurement_noise(
            cf, dt[i0 + k], weight)
    if cf[_C_EXACT] != 0.0:
        for k in range(m):
            h = dt[i0 + k]
            (w[_W_D, k], w[_W_D + 1, k], w[_W_D + 2, k], w[_W_D + 3, k], w[_W_D + 4, k],
             w[_W_D + 5, k], w[_W_D + 6, k], w[_W_D + 7, k], w[_W_D + 8, k]) = rotation_matrix_step(
                w[_W_GX, k] * h, w[_W_GY, k] * h, w[_W_GZ, k] * h)
    for k in range(m):
        d_out[i0 + k, 0], d_out[i0 + k, 1] = w[_W_ROLL_A, k], w[_W_PITCH_A, k]


@njit(inline="always", error_model="numpy")
def tilt_sample(t, exact, dt, i0, k, w, d_out):
    """EKF1 on sample i0+k of a block (the recursive part): half angles, yaw parts, P diagonal."""
    d = (w[_W_D, k], w[_W_D + 1, k], w[_W_D + 2, k], w[_W_D + 3, k], w[_W_D + 4, k],
         w[_W_D + 5, k], w[_W_D + 6, k], w[_W_D + 7, k], w[_W_D + 8, k])
    t, yaw_y, yaw_x, folds = tilt_step(t, w[_W_Q, k], w[_W_RA, k], w[_W_RR, k], exact,
                                       w[_W_GX, k], w[_W_GY, k], w[_W_GZ, k], d,
                                       w[_W_ROLL_A, k], w[_W_PITCH_A, k], dt[i0 + k])
    w[_W_SHR, k], w[_W_CHR, k], w[_W_SHP, k], w[_W_CHP, k] = t[9], t[10], t[11], t[12]
    w[_W_YAW_Y, k], w[_W_YAW_X, k], w[_W_FOLDS, k] = yaw_y, yaw_x, folds
    d_out[i0 + k, 3], d_out[i0 + k, 4] = t[2], t[4]  # variances; σ in output_pass
    return t


@njit(inline="always", error_model="numpy")
def heading_sample(yaw, py, has_mag, i0, k, w, d_out):
    """EKF2 on sample i0+k of a block (the recursive part): row YAW; d_out[:, 2], d_out[:, 5]."""
    mag_yaw = w[_W_MAG_YAW, k] if has_mag else math.nan
    yaw, py = heading_step(yaw, py, w[_W_Q, k], w[_W_RM, k], w[_W_DYAW, k], mag_yaw, has_mag)
    w[_W_YAW, k] = yaw
    d_out[i0 + k, 2], d_out[i0 + k, 5] = mag_yaw, math.sqrt(py)
    return yaw, py


@njit(error_model="numpy")
def recursion_pass(t, yaw, py, cf, has_mag, dt, i0, m, w, j0, n, v, d_out):
    """EKF1 over block (i0, m, rows ``w``) beside EKF2 over the block before it (j0, n, ``v``).

    The two recursions do not depend on each other within this pass (EKF2 of a block needs
    EKF1 of that block, done in the pass before), so one loop runs both dependency chains at
    once: EKF2's latency hides under EKF1's. Each chain sees its samples in order, as in
    :func:`step`. Returns (tilt tuple, ψ, P_ψ).
    """
    exact = cf[_C_EXACT] != 0.0
    for k in range(max(m, n)):  # one copy of each body (two would double the compile time)
        if k < m:
            t = tilt_sample(t, exact, dt, i0, k, w, d_out)
        if k < n:
            yaw, py = heading_sample(yaw, py, has_mag, j0, k, v, d_out)
    return t, yaw, py


@njit(error_model="numpy")
def heading_measurement_pass(cf, mag, has_mag, i0, m, w):
    """Yaw increments and eq. 6–8 for samples i0..i0+m: rows DYAW, MAG_YAW (vectorised)."""
    exact = cf[_C_EXACT] != 0.0
    for k in range(m):
        w[_W_DYAW, k] = yaw_increment(w[_W_YAW_Y, k], w[_W_YAW_X, k], w[_W_FOLDS, k], exact)
    if not has_mag:
        return
    for k in range(m):
        w[_W_MX, k], w[_W_MY, k], w[_W_MZ, k] = mag[i0 + k, 0], mag[i0 + k, 1], mag[i0 + k, 2]
    declination = cf[_C_DECL]
    for k in range(m):
        w[_W_MAG_YAW, k] = heading_measurement(w[_W_SHR, k], w[_W_CHR, k], w[_W_SHP, k],
                                               w[_W_CHP, k], w[_W_MX, k], w[_W_MY, k],
                                               w[_W_MZ, k], declination)


@njit(error_model="numpy")
def output_pass(i0, m, w, q_out, d_out):
    """Quaternions (rows QW..QZ) and σ of roll, pitch for samples i0..i0+m (vectorised)."""
    for k in range(m):
        (w[_W_QW, k], w[_W_QX, k], w[_W_QY, k], w[_W_QZ, k]) = output_quaternion(
            w[_W_SHR, k], w[_W_CHR, k], w[_W_SHP, k], w[_W_CHP, k], w[_W_YAW, k])
    for k in range(m):
        i = i0 + k
        q_out[i, 0], q_out[i, 1], q_out[i, 2], q_out[i, 3] = (w[_W_QW, k], w[_W_QX, k],
                                                              w[_W_QY, k], w[_W_QZ, k])
        d_out[i, 3], d_out[i, 4] = math.sqrt(d_out[i, 3]), math.sqrt(d_out[i, 4])


@njit(error_model="numpy")
def run(s, c, gyr, acc, mag, has_mag, dt, q_out, d_out):
    """Batch ``paper-ekf`` (``mag`` may be a (1, 3) dummy when ``has_mag`` is False).

    ``q_out`` (N, 4) and ``d_out`` (N, DIAG_SIZE). Per block of :data:`BLOCK` samples:
    eq. 4–5 (vectorised); EKF1 of the block beside EKF2 of the block before it (serial,
    :func:`recursion_pass`); quaternions of the block before (vectorised); yaw increments
    and eq. 6–8 of the block (vectorised). Only the two recursions are serial, and they are
    short: the transcendental functions of a sample that do not feed its own recursion run
    4–8 samples per instruction. The same functions as :func:`step`, in the same order for
    each recursion, so the same bits.
    """
    cf = load_coefficients(c, 0)
    work = np.empty((2, _W_ROWS, BLOCK))  # two blocks in flight: EKF1's, and EKF2's (one behind)
    st = load_state(s)
    t, yaw, py, started = tilt_of_state(st), st[_S_YAW], st[_S_PY], st[_S_INIT] != 0.0
    # the block behind; intp, not literal 0s (numba would compile literal specialisations too)
    j0 = n = none = np.intp(0)
    for i0 in range(0, gyr.shape[0], BLOCK):
        m = min(BLOCK, gyr.shape[0] - i0)
        w, v = work[(i0 // BLOCK) % 2], work[(i0 // BLOCK + 1) % 2]
        prepare_pass(cf, gyr, acc, dt, i0, m, w, d_out)
        if not started:
            j = i0 if has_mag else 0
            t, yaw, py = initial_attitude(cf, w[_W_ROLL_A, 0], w[_W_PITCH_A, 0], mag[j, 0],
                                          mag[j, 1], mag[j, 2], has_mag)
            started = True
        t, yaw, py = recursion_pass(t, yaw, py, cf, has_mag, dt, i0, m, w, j0, n, v, d_out)
        output_pass(j0, n, v, q_out, d_out)
        heading_measurement_pass(cf, mag, has_mag, i0, m, w)
        j0, n = i0, m
    if n > 0:
        v = work[(j0 // BLOCK) % 2]
        t, yaw, py = recursion_pass(t, yaw, py, cf, has_mag, dt, j0, none, v, j0, n, v, d_out)
        output_pass(j0, n, v, q_out, d_out)
    if started:
        store_state(state_of(t, yaw, py), s)


# --- streaming: one sample -------------------------------------------------------------------

# Streaming buffer: [state | coefficients | diagnostics | quaternion | output pool counter]
_B_C = STATE_SIZE
_B_D = STATE_SIZE + COEF_SIZE
_B_Q = _B_D + DIAG_SIZE
_B_POOL = _B_Q + 4
BUFFER_SIZE = _B_POOL + 1
_STREAM_SIG = "int64(intp, intp, float64[:], float64[:], float64[:], float64)"
_STREAM_SIG_6D = "int64(intp, intp, float64[:], float64[:], float64)"


@njit(inline="always", error_model="numpy")
def step(st, cf, gx, gy, gz, ax, ay, az, mx, my, mz, has_mag, dt):
    """One sample of ``paper-ekf``: the functions of :func:`run`, in its order, on tuples.

    Eq. 4–5, EKF1, the yaw increment, eq. 6–8, EKF2, the quaternion. ``st`` is the state and
    ``cf`` the coefficients as tuples; returns (new state, quaternion (w, x, y, z),
    diagnostics (φ_a, θ_a, ψ_m, σ_φ, σ_θ, σ_ψ)). The streaming entry points run its
    compile-cheap twin :data:`scalar_step`, not this function itself.
    """
    acc_roll, acc_pitch, weight = tilt_measurement(ax, ay, az)
    if st[_S_INIT] == 0.0:
        t, yaw, py = initial_attitude(cf, acc_roll, acc_pitch, mx, my, mz, has_mag)
    else:
        t, yaw, py = tilt_of_state(st), st[_S_YAW], st[_S_PY]
    exact = cf[_C_EXACT] != 0.0
    q, ra, r_roll, rm = measurement_noise(cf, dt, weight)
    d = (rotation_matrix_step(gx * dt, gy * dt, gz * dt) if exact
         else (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0))
    t, yaw_y, yaw_x, folds = tilt_step(t, q, ra, r_roll, exact, gx, gy, gz, d, acc_roll,
                                       acc_pitch, dt)
    dyaw = yaw_increment(yaw_y, yaw_x, folds, exact)
    mag_yaw = math.nan
    if has_mag:
        mag_yaw = heading_measurement(t[9], t[10], t[11], t[12], mx, my, mz, cf[_C_DECL])
    yaw, py = heading_step(yaw, py, q, rm, dyaw, mag_yaw, has_mag)
    quat = output_quaternion(t[9], t[10], t[11], t[12], yaw)
    diag = (acc_roll, acc_pitch, mag_yaw, math.sqrt(t[2]), math.sqrt(t[4]), math.sqrt(py))
    return state_of(t, yaw, py), quat, diag


def _scalar_twins(names: tuple[str, ...]) -> dict:
    """The namespace of the one-sample streaming step: inline helpers compiled cheaply.

    Inlined into a vectorised pass, ``fast_atan2_inline``/``fast_sincos_inline`` make the
    loop SIMD; inlined nine times into one scalar step they cost ~20 s of compilation. The
    twins are the same Python functions (``names``, and everything they call) compiled
    against :func:`fast_atan2`/:func:`fast_sincos` (calls): the same arithmetic in the same
    order, so the same bits (``tests/test_paper_ekf.py``: batch == stream).
    """
    ns = dict(globals(), fast_atan2_inline=fast_atan2, fast_sincos_inline=fast_sincos)
    for name in names:
        py = getattr(ns[name], "py_func", ns[name])
        ns[name] = njit(inline="always", error_model="numpy", cache=False)(types.FunctionType(
            py.__code__, ns, py.__name__, py.__defaults__, py.__closure__))
    return ns


_SCALAR = _scalar_twins(("tilt_measurement", "rotation_step", "rotation_matrix_step",
                         "exact_tilt_rotation", "predict_tilt", "tilt_tuple", "tilt_step",
                         "yaw_increment", "heading_measurement", "output_quaternion", "step"))
#: :func:`step` with the fast functions called, not inlined (see :func:`_scalar_twins`);
#: inlined into each streaming entry point (a called step measured 0.1 µs slower).
scalar_step = _SCALAR["step"]


@njit(inline="always", error_model="numpy")
def finite_sample(g, a, dt):
    """Whether gyr and acc are finite and 0 < dt < inf."""
    return (math.isfinite(g[0] + g[1] + g[2]) and math.isfinite(a[0] + a[1] + a[2])
            and dt > 0.0 and dt < math.inf)


@njit(inline="always", error_model="numpy")
def store_stream_outputs(st, quat, diag, b):
    """State, quaternion and diagnostics into the streaming buffer (straight-line stores:
    a loop or a branch around array arguments makes numba count references)."""
    (b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7], b[8], b[9], b[10], b[11], b[12], b[13],
     b[14], b[15]) = st
    b[_B_Q], b[_B_Q + 1], b[_B_Q + 2], b[_B_Q + 3] = quat
    b[_B_D], b[_B_D + 1], b[_B_D + 2], b[_B_D + 3], b[_B_D + 4], b[_B_D + 5] = diag


@njit(error_model="numpy", _nrt=False)  # no runtime: see base.compiled_entry
def stream_step(address, pool_address, g, a, m, dt):
    """One 9-D sample on the streaming buffer at ``address`` (see :func:`buffer_at`).

    Returns the row of the output pool written (see :func:`pool_append`), or (nothing done)
    -2 when an input is not of length 3, -1 on NaN/inf or a ``dt`` not in (0, inf).
    """
    if g.shape[0] != 3 or a.shape[0] != 3 or m.shape[0] != 3:
        return -2
    if not (finite_sample(g, a, dt) and math.isfinite(m[0] + m[1] + m[2])):
        return -1
    b = buffer_at(address, BUFFER_SIZE)
    st, quat, diag = scalar_step(load_state(b), load_coefficients(b, _B_C), g[0], g[1], g[2],
                                 a[0], a[1], a[2], m[0], m[1], m[2], True, dt)
    store_stream_outputs(st, quat, diag, b)
    return pool_append(b, _B_POOL, pool_address, quat)


@njit(error_model="numpy", _nrt=False)  # no runtime: see base.compiled_entry
def stream_step_6d(address, pool_address, g, a, dt):
    """One 6-D sample on the streaming buffer at ``address``; returns as :func:`stream_step`."""
    if g.shape[0] != 3 or a.shape[0] != 3:
        return -2
    if not finite_sample(g, a, dt):
        return -1
    b = buffer_at(address, BUFFER_SIZE)
    st, quat, diag = scalar_step(load_state(b), load_coefficients(b, _B_C), g[0], g[1], g[2],
                                 a[0], a[1], a[2], 0.0, 0.0, 0.0, False, dt)
    store_stream_outputs(st, quat, diag, b)
    return pool_append(b, _B_POOL, pool_address, quat)


def split_diagnostics(d: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """Name the diagnostic columns of :func:`run`."""
    return {"acc_roll": d[:, 0], "acc_pitch": d[:, 1], "mag_yaw": d[:, 2], "sigma_att": d[:, 3:6]}


def batch(gyr, acc, mag, dt, params: PaperEkfParams):
    """Run ``paper-ekf`` over a recording (inputs validated by the API)."""
    q_out, d_out = run_batch_kernel(run, initial_state(), coefficients(params), DIAG_SIZE,
                                    gyr, acc, mag, dt)
    return q_out, split_diagnostics(d_out)


class PaperEkfStream(CompiledStream):
    """Streaming ``paper-ekf``: one sample per :meth:`update`, the same functions as the batch.

    State, coefficients, diagnostics and the quaternion live in one preallocated buffer;
    :meth:`update` calls the compiled entry point of :func:`stream_step` directly (no type
    dispatch; the buffer by its address) and returns a copy of the quaternion (the
    Estimator's one-call path, :meth:`bind_update`, returns a row of an output pool
    instead). Inputs must be 1-D float64 arrays (the entry point checks neither dtype nor
    ndim; :class:`ahrskit.Estimator` ensures both); other lengths and non-finite values
    raise ``ValueError``.
    """

    def __init__(self, params: PaperEkfParams, dt_s: float) -> None:
        self._buf = np.zeros(BUFFER_SIZE)
        self._buf[_B_C:_B_D] = coefficients(params)
        self._s = self._buf[:_B_C]
        self._q = self._buf[_B_Q:_B_POOL]
        self._step9 = compiled_entry(stream_step, _STREAM_SIG)
        self._step6 = compiled_entry(stream_step_6d, _STREAM_SIG_6D)

    @property
    def diagnostics(self) -> dict[str, float]:
        """Diagnostics of the last sample (as in ``Estimate.diagnostics``, one row)."""
        d = self._buf[_B_D:_B_Q]
        return {"acc_roll": d[0], "acc_pitch": d[1], "mag_yaw": d[2], "sigma_att": d[3:6].copy()}

    def get_state(self):
        """Copy of the state vector."""
        return self._s.copy()

    def set_state(self, state):
        """Restore a state from :meth:`get_state`."""
        if state.shape != (STATE_SIZE,):
            raise ValueError(f"state must have shape ({STATE_SIZE},); got {state.shape}")
        self._s[:] = state
        if self._s[_S_INIT] != 0.0:
            refresh_cache(self._s)


SUMMARY = "the paper's decoupled Euler EKFs (EKF1 roll/pitch + EKF2 yaw)"
register(MethodSpec(
    name="paper-ekf", summary=SUMMARY, params_type=PaperEkfParams, presets=PRESETS,
    batch=batch, stream=PaperEkfStream, uses_mag=True,
    diagnostics=("acc_roll", "acc_pitch", "mag_yaw", "sigma_att"),
))
register(MethodSpec(
    name="paper-ekf-6d", summary=SUMMARY + ", without magnetometer (yaw drifts)",
    params_type=PaperEkfParams, presets=PRESETS, batch=batch, stream=PaperEkfStream,
    uses_mag=False, diagnostics=("acc_roll", "acc_pitch", "mag_yaw", "sigma_att"),
))
