r"""``mekf``: multiplicative (error-state) quaternion EKF with gyro bias, causal.

State and error
---------------
Nominal state: orientation :math:`q` (sensor-to-earth, ENU), gyro bias :math:`b` (sensor
frame, rad/s) and a horizontal pseudo-velocity :math:`v` (earth frame, m/s, the integral
of the horizontal specific force). The error state has eight components,

.. math:: q_{true} = \exp(δθ) \otimes q, \quad b_{true} = b + δb, \quad
          v_{true} = v + δv,

with :math:`δθ` a small rotation vector **in the earth frame**: :math:`δθ_x, δθ_y` are the
inclination errors and :math:`δθ_z` the heading error. This choice makes every model below
simple and separates tilt from heading exactly.

Propagation (gyro :math:`ω_m`, accelerometer :math:`a_m`, period :math:`Δt`)
-----------------------------------------------------------------------------
.. math::
    q \leftarrow q \otimes \exp\big((ω_m - b)Δt\big), \qquad
    \tilde a = R\,a_m, \qquad v \leftarrow v + \tilde a_{xy} Δt,

.. math::
    F = \begin{bmatrix} I & -RΔt & 0 \\ 0 & I & 0 \\ GΔt & 0 & I \end{bmatrix},\quad
    G = -\big[[\tilde a]_\times\big]_{xy} =
        \begin{bmatrix} 0 & \tilde a_z & -\tilde a_y \\ -\tilde a_z & 0 & \tilde a_x
        \end{bmatrix},

:math:`P \leftarrow F P F^\top + \mathrm{diag}(σ_g^2 Δt\,I_3,\ σ_b^2 Δt\,I_3,\ σ_a^2 Δt\,I_2)`
(:math:`R` the rotation matrix of :math:`q`; the block products are written out by hand).
A tilt error :math:`δθ` shows as a gravity component :math:`g\,(δθ_y, -δθ_x)` in the
horizontal specific force and makes :math:`v` drift.

Accelerometer (tilt) update: bounded velocity
---------------------------------------------
A hand-held or body-worn sensor does not travel far: its velocity stays small and averages
to zero. The pseudo-measurement :math:`z = 0 - v = δv + e` with noise density
:math:`σ_v` (``vel_noise_m_s_sqrt_hz``; :math:`r = σ_v^2/Δt`) closes a second-order loop:
external accelerations are integrated to a bounded velocity before they can tilt the
estimate, so they are attenuated with 40 dB/decade (like vqf's low-pass of the
accelerometer in a quasi-inertial frame) instead of the 20 dB/decade of a direct
"acc = gravity" update — the difference on fast, shaking motion is several degrees.
When :math:`|v|` exceeds ``vel_ref_m_s`` (a sustained acceleration, e.g. in a vehicle)
the noise is inflated by :math:`|v|^2 / v_{ref}^2` and the sample is flagged
``acc_rejected``. Two scalar updates, :math:`H = e_6, e_7`, no singularity at any
attitude.

Magnetometer (heading-only) update
----------------------------------
With :math:`m_E = R m`, the horizontal field points north without error, so

.. math:: z = \operatorname{atan2}(m_{E,x}, m_{E,y})
            ≈ δθ_z - \frac{m_{E,z}}{B_h^2}(m_{E,x}δθ_x + m_{E,y}δθ_y) + e,
          \qquad r = \frac{σ_m^2 + τ_d Δ^2}{B_h^2 Δt}.

The Jacobian keeps the dip's leak of tilt into heading (:math:`\tan(\mathrm{dip})`, 2.4 at
67°) so that the filter's own tilt uncertainty is accounted for; but the gain is
**projected** onto heading and bias — its tilt and velocity rows are zeroed and the
covariance is updated in Joseph form for that gain — so a magnetic disturbance can never
tilt roll and pitch (the paper's decoupling, kept inside a full MEKF).

Disturbances: the field norm :math:`|m|` and dip :math:`\operatorname{atan2}(-m_{E,z},
B_h)` are compared with a reference learned online (slow low-pass while undisturbed).
:math:`Δ` (µT) is the deviation (norm, and dip × norm); ``mag_dist_time_s`` :math:`τ_d`
turns it into noise, so a slightly disturbed field is down-weighted smoothly. A deviation
beyond ``mag_norm_th`` or ``mag_dip_th_rad`` marks the field ``mag_disturbed``: σ_m is
then multiplied by ``mag_disturbed_noise_factor`` (32: weight 1/1000) — a soft rejection,
which lets a long, merely offset field still bound the gyro's heading drift. A new field
that stays steady for ``mag_new_time_s`` of turning (gyro above ``mag_new_min_gyr_rad_s``)
is accepted as the new reference (vqf's idea); the field counts as undisturbed again after
``mag_min_undisturbed_time_s`` of agreement.

Rest and bias
-------------
Gyro and accelerometer are low-passed (``rest_filter_tau_s``); when the gyro, its deviation
from the low-pass and the accelerometer's deviation stay below their thresholds for
``rest_min_time_s``, the sensor is at ``rest``: the raw gyro then measures the bias
directly (three scalar updates, density ``rest_gyr_noise_rad_s_sqrt_hz``), and the attitude
error grows only with that same white-noise density instead of σ_g (which also covers
scale and misalignment errors that need motion). Outside rest the bias is observed
through tilt and heading via the cross-covariances.

Initialisation: the first sample's accelerometer gives the tilt (shortest arc to
:math:`e_z`, defined for every attitude, upside down included) and the magnetometer the
heading; :math:`P_0` from the parameters. A step calls no library function in the common
case (a call-free atan2 for the dip, series for the small rotations and the heading
innovation) and takes a few square roots; the kernels
(``_mekf_kernels``) keep state, coefficients and scratch in one buffer and allocate nothing
in the loop (docs/mekf-speed.md).

Diagnostics (``Estimate.diagnostics``)
--------------------------------------
``gyr_bias`` (N, 3) rad/s, sensor frame; ``sigma_att`` (N, 3) rad, 1-σ of the earth-frame
attitude error (x, y: inclination about east and north; z: heading); ``rest`` (N,) bool;
``acc_rejected`` (N,) bool (velocity beyond ``vel_ref_m_s``, update down-weighted);
``mag_disturbed`` (N,) bool (always False without magnetometer); ``velocity`` (N, 2) m/s,
the horizontal pseudo-velocity; ``innov_mag`` (N,) rad, heading innovation (NaN when not
used); ``mag_ref`` (N, 2), the reference field norm (µT) and dip (rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from ahrskit.filters import _mekf_kernels as K
from ahrskit.filters._mekf_kernels import (
    B_C,
    BUFFER_SIZE,
    D_ACCREJ,
    D_BIAS,
    D_INNM,
    D_MAGDIST,
    D_MREF,
    D_REST,
    D_SIG,
    D_VEL,
    DIAG_SIZE,
    FROZEN_BY_MAG,
    FROZEN_BY_VEL,
    N_COEF,
    NX,
    S_B,
    S_P,
    S_Q,
    S_V,
    STATE_SIZE,
    correct,
    heading_measurement,
    heading_update,
    left_rotvec_inplace,
    mirror_covariance,
    predict,
    projected_update,
    propagate_covariance,
    right_rotvec_inplace,
    rotation_matrix,
    run,
    scalar_update,
    step,
    transition_blocks,
)
from ahrskit.filters.base import (
    CompiledStream,
    MethodSpec,
    compiled_entry,
    register,
    run_batch_kernel,
)
from ahrskit.validation import check_positive

__all__ = [
    "DEFAULT",
    "DEFAULT_6D",
    "DIAGNOSTICS",
    "PRESETS",
    "PRESETS_6D",
    "MekfParams",
    "MekfStream",
    "batch",
    "coefficients",
    "correct",
    "heading_measurement",
    "initial_state",
    "predict",
    "propagate_covariance",
    "run",
    "split_diagnostics",
    "step",
    "transition_blocks",
    "work_buffer",
]

# The compiled kernels live in ``_mekf_kernels`` (shared with the smoother, one file for
# numba's cache); the names above are re-exported from there.
_REEXPORTED = (
    D_ACCREJ, D_INNM, D_MAGDIST, D_MREF, D_REST, FROZEN_BY_MAG, FROZEN_BY_VEL, NX, S_B, S_P,
    S_Q, S_V, correct, heading_measurement, heading_update, left_rotvec_inplace,
    projected_update, propagate_covariance, right_rotvec_inplace, rotation_matrix,
    scalar_update, transition_blocks,
)

DEG = math.pi / 180.0


@dataclass(frozen=True)
class MekfParams:
    """Parameters of ``mekf`` (physical units, independent of the sample rate).

    Attributes
    ----------
    gyr_noise_rad_s_sqrt_hz : float
        σ_g, density of the gyro's angle random walk plus unmodelled gyro errors (scale,
        misalignment), rad/s/√Hz. Larger: trusts the gyro less, follows acc/mag faster.
    gyr_bias_rw_rad_s2_sqrt_hz : float
        σ_b, random-walk density of the gyro bias, rad/s²/√Hz. Larger: the bias estimate
        moves faster (and noisier).
    gyr_bias_init_rad_s : float
        1-σ of the initial gyro bias, rad/s.
    acc_noise_m_s2_sqrt_hz : float
        σ_a, density of the accelerometer noise (drives the pseudo-velocity), m/s²/√Hz.
    vel_noise_m_s_sqrt_hz : float
        σ_v, density of the sensor's velocity as seen by the "velocity ≈ 0" measurement,
        m/s/√Hz. Larger: tilt follows the accelerometer more slowly and rejects external
        acceleration better. The tilt loop's natural frequency is
        :math:`(σ_g g / σ_v)^{1/2}` rad/s.
    vel_ref_m_s : float
        Speed beyond which the velocity measurement is down-weighted (and the sample
        flagged ``acc_rejected``), m/s.
    mag_noise_ut_sqrt_hz : float
        σ_m, density of the magnetometer's error as a measurement of the horizontal field
        (noise, residual hard/soft iron, tilt errors projected by the dip), µT/√Hz.
        Heading time constant ≈ σ_m / (B_h σ_g).
    mag_dist_time_s : float
        τ_d, correlation time of small magnetic disturbances, s: a field deviating from the
        reference by :math:`Δ` (norm, and dip × norm, µT) adds :math:`τ_d Δ^2` to
        :math:`σ_m^2`, so a slightly disturbed field is down-weighted smoothly, long before
        the thresholds below reject it.
    mag_tilt_coupling : bool
        Use the full heading Jacobian (the dip makes a tilt error look like a heading
        error; the filter knows its tilt uncertainty) — True; or :math:`H = e_2`, which
        treats that leakage as noise — False. Either way the gain never touches the tilt.
    mag_norm_th : float
        Relative deviation of |m| from the reference that marks a disturbance (0.1 = 10 %).
    mag_dip_th_rad : float
        Deviation of the dip angle from the reference that marks a disturbance, rad.
    mag_ref_tau_s : float
        Time constant with which the reference norm and dip follow an undisturbed field, s.
    mag_new_time_s : float
        A disturbed but steady field is accepted as the new reference after this much
        turning time, s.
    mag_new_min_gyr_rad_s : float
        Turning faster than this counts towards ``mag_new_time_s``, rad/s (a field that
        stays steady while the sensor turns is homogeneous, not a nearby magnet).
    mag_min_undisturbed_time_s : float
        After a disturbance, the field must agree with the reference this long before the
        heading is updated again, s.
    mag_disturbed_noise_factor : float
        Factor on σ_m while the field is flagged disturbed (32: weight 1/1000). Not an
        outright rejection: over a long disturbance the heading uncertainty of the gyro
        grows and a steady, merely offset field still bounds the drift.
    rest_gyr_th_rad_s : float
        Rest: low-passed gyro norm, and deviation from it, below this, rad/s.
    rest_acc_th_m_s2 : float
        Rest: deviation of the accelerometer from its low-pass below this, m/s².
    rest_min_time_s : float
        Rest is declared after this long within all thresholds, s.
    rest_filter_tau_s : float
        Time constant of the rest detector's low-pass filters, s.
    rest_gyr_noise_rad_s_sqrt_hz : float
        White-noise density of the gyro at rest, rad/s/√Hz: its noise as a measurement of
        the bias, and the attitude process noise while at rest.
    init_tilt_sigma_rad : float
        1-σ of the initial inclination (from one accelerometer sample), rad.
    init_heading_sigma_rad : float
        1-σ of the initial heading (from one magnetometer sample), rad.
    init_vel_sigma_m_s : float
        1-σ of the initial velocity, m/s.
    """

    gyr_noise_rad_s_sqrt_hz: float = 0.0015
    gyr_bias_rw_rad_s2_sqrt_hz: float = 2.5e-6
    gyr_bias_init_rad_s: float = 0.01
    acc_noise_m_s2_sqrt_hz: float = 0.01
    vel_noise_m_s_sqrt_hz: float = 0.05
    vel_ref_m_s: float = 2.0
    mag_noise_ut_sqrt_hz: float = 0.35
    mag_dist_time_s: float = 0.04
    mag_tilt_coupling: bool = True
    mag_norm_th: float = 0.1
    mag_dip_th_rad: float = 15.0 * DEG
    mag_ref_tau_s: float = 60.0
    mag_new_time_s: float = 20.0
    mag_new_min_gyr_rad_s: float = 20.0 * DEG
    mag_min_undisturbed_time_s: float = 0.5
    mag_disturbed_noise_factor: float = 32.0
    rest_gyr_th_rad_s: float = 2.0 * DEG
    rest_acc_th_m_s2: float = 0.5
    rest_min_time_s: float = 1.5
    rest_filter_tau_s: float = 0.5
    rest_gyr_noise_rad_s_sqrt_hz: float = 0.000125
    init_tilt_sigma_rad: float = 0.05
    init_heading_sigma_rad: float = 0.2
    init_vel_sigma_m_s: float = 0.1

    def validate(self) -> None:
        """Raise ``ValueError`` for a non-positive or non-finite value."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        check_positive({k: v for k, v in values.items() if not isinstance(v, bool)})


#: Chosen on the 12 BROAD trials of /work/shared/data/broad (mean total RMSE 1.50°, vqf
#: 1.70°) by coordinate descent in factor-2 steps over gyr_noise, vel_noise, mag_noise,
#: mag_dist_time, mag_disturbed_noise_factor, rest_gyr_noise, gyr_bias_rw, mag_norm_th,
#: mag_dip_th; then rounded where the optimum is flat and checked leave-one-group-out
#: (docs/mekf.md). Equivalent CLI (H3's tuner):
#:   ahrskit tune ../shared/data/broad --method mekf
#:     --param gyr_noise_rad_s_sqrt_hz=0.0005:0.005:log --param vel_noise_m_s_sqrt_hz=0.02:0.2:log
#:     --param mag_noise_ut_sqrt_hz=0.1:2:log --param mag_dist_time_s=0.005:0.5:log
#:     --param mag_dip_th_rad=0.1:0.5 --param mag_norm_th=0.05:0.2
#: Checked: that command's first sweep returns exactly these values (1.4973°); its refinement
#: gains 0.004° (1.4930°, tuned/mekf.broad.json), left out as within the noise of 12 trials.
DEFAULT = MekfParams()
PRESETS = {"default": DEFAULT}
#: ``mekf-6d`` is scored on inclination only (mean 0.647°, vqf 6-D 0.655°): a slower tilt
#: loop (natural frequency √(σ_g g/σ_v) = 0.46 rad/s) and a looser bias at rest; chosen on a
#: (gyr_noise, vel_noise) grid whose optimum is the valley σ_v/σ_g ≈ 47 s (flat along it),
#: then rest_gyr_noise, gyr_bias_rw, acc_noise by coordinate descent on inclination.
DEFAULT_6D = MekfParams(vel_noise_m_s_sqrt_hz=0.07, rest_gyr_noise_rad_s_sqrt_hz=0.002,
                        gyr_bias_rw_rad_s2_sqrt_hz=2e-5, acc_noise_m_s2_sqrt_hz=0.005)
PRESETS_6D = {"default": DEFAULT_6D, "9d": DEFAULT}


def coefficients(params: MekfParams) -> NDArray[np.float64]:
    """Coefficient vector of ``params`` (squared densities, thresholds in SI)."""
    p = params
    c = np.empty(N_COEF)
    c[K.C_QG] = p.gyr_noise_rad_s_sqrt_hz**2
    c[K.C_QB] = p.gyr_bias_rw_rad_s2_sqrt_hz**2
    c[K.C_B0] = p.gyr_bias_init_rad_s**2
    c[K.C_QA] = p.acc_noise_m_s2_sqrt_hz**2
    c[K.C_RV] = p.vel_noise_m_s_sqrt_hz**2
    c[K.C_VREF2] = p.vel_ref_m_s**2
    c[K.C_RM] = p.mag_noise_ut_sqrt_hz**2
    c[K.C_MNORM] = p.mag_norm_th
    c[K.C_MDIP] = p.mag_dip_th_rad
    c[K.C_MREFTAU] = p.mag_ref_tau_s
    c[K.C_MNEW] = p.mag_new_time_s
    c[K.C_MNEWGYR] = p.mag_new_min_gyr_rad_s
    c[K.C_MMINU] = p.mag_min_undisturbed_time_s
    c[K.C_RGYR] = p.rest_gyr_th_rad_s**2
    c[K.C_RACC] = p.rest_acc_th_m_s2**2
    c[K.C_RMIN] = p.rest_min_time_s
    c[K.C_RTAU] = p.rest_filter_tau_s
    c[K.C_RREST] = p.rest_gyr_noise_rad_s_sqrt_hz**2
    c[K.C_P0T] = p.init_tilt_sigma_rad**2
    c[K.C_P0H] = p.init_heading_sigma_rad**2
    c[K.C_P0V] = p.init_vel_sigma_m_s**2
    c[K.C_MDISTF] = p.mag_disturbed_noise_factor
    c[K.C_MDT] = p.mag_dist_time_s
    c[K.C_MTILT] = 1.0 if p.mag_tilt_coupling else 0.0
    return c


def initial_state() -> NDArray[np.float64]:
    """A fresh state (initialised from the first sample)."""
    s = np.zeros(STATE_SIZE)
    s[S_Q] = 1.0
    return s


def work_buffer(params: MekfParams = DEFAULT) -> NDArray[np.float64]:
    """The buffer of :func:`step`: a fresh state, the coefficients of ``params``, scratch."""
    b = np.zeros(BUFFER_SIZE)
    b[:STATE_SIZE] = initial_state()
    b[B_C:B_C + N_COEF] = coefficients(params)
    return b


DIAGNOSTICS = (
    "gyr_bias", "sigma_att", "rest", "acc_rejected", "mag_disturbed", "velocity", "innov_mag",
    "mag_ref",
)


def split_diagnostics(d: NDArray[np.float64]) -> dict[str, NDArray]:
    """Name the diagnostic columns of :func:`run`."""
    return {
        "gyr_bias": d[:, D_BIAS:D_BIAS + 3],
        "sigma_att": d[:, D_SIG:D_SIG + 3],
        "rest": d[:, D_REST] != 0.0,
        "acc_rejected": d[:, D_ACCREJ] != 0.0,
        "mag_disturbed": d[:, D_MAGDIST] != 0.0,
        "velocity": d[:, D_VEL:D_VEL + 2],
        "innov_mag": d[:, D_INNM],
        "mag_ref": d[:, D_MREF:D_MREF + 2],
    }


def batch(gyr, acc, mag, dt, params: MekfParams):
    """Run ``mekf`` over a recording (inputs validated by the API)."""
    q_out, d_out = run_batch_kernel(run, initial_state(), coefficients(params), DIAG_SIZE,
                                    gyr, acc, mag, dt)
    return q_out, split_diagnostics(d_out)


class MekfStream(CompiledStream):
    """Streaming ``mekf``: one sample per :meth:`update`, the same :func:`step`.

    State, coefficients, scratch and outputs live in one preallocated buffer;
    :meth:`update` calls the machine-code entry point of the compiled step (no type
    dispatch; the buffer by its address, the samples and ``dt``) and returns a copy of the
    quaternion (the Estimator's one-call path, :meth:`bind_update`: a row of an output pool).
    Inputs must be float64 arrays (the :class:`ahrskit.Estimator` ensures it); non-finite
    values raise ``ValueError`` (the state is then unchanged).
    """

    def __init__(self, params: MekfParams, dt_s: float) -> None:
        self._buf = work_buffer(params)
        self._q = self._buf[K.B_Q:K.B_Q + 4]
        self._d = self._buf[K.B_D:K.B_D + DIAG_SIZE]
        self._step9 = compiled_entry(K.stream_step, K.STREAM_SIG_9D)
        self._step6 = compiled_entry(K.stream_step_6d, K.STREAM_SIG_6D)

    @property
    def diagnostics(self) -> NDArray[np.float64]:
        """Diagnostic vector of the last update (layout of :func:`split_diagnostics`)."""
        return self._d.copy()

    def get_state(self):
        """Copy of the state vector (full covariance)."""
        s = self._buf[:STATE_SIZE].copy()
        mirror_covariance(s, S_P)
        return s

    def set_state(self, state):
        """Restore a state from :meth:`get_state`."""
        if state.shape != (STATE_SIZE,):
            raise ValueError(f"state must have shape ({STATE_SIZE},); got {state.shape}")
        self._buf[:STATE_SIZE] = state


SUMMARY = "multiplicative quaternion EKF: gyro bias, bounded velocity, heading-only magnetometer"
register(MethodSpec(
    name="mekf", summary=SUMMARY, params_type=MekfParams, presets=PRESETS,
    batch=batch, stream=MekfStream, uses_mag=True, diagnostics=DIAGNOSTICS,
))
register(MethodSpec(
    name="mekf-6d", summary=SUMMARY + "; no magnetometer (heading drifts)",
    params_type=MekfParams, presets=PRESETS_6D, batch=batch, stream=MekfStream,
    uses_mag=False, diagnostics=DIAGNOSTICS,
))
