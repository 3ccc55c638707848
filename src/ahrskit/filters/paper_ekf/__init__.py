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

from __future__ import annotations


The package: :mod:`.params` (parameters, presets, coefficients), :mod:`.layout` (state,
coefficient and diagnostic vectors, declared once), :mod:`.angles`, :mod:`.tilt` (EKF1),
:mod:`.heading` (EKF2), :mod:`.batch` (passes over blocks) and :mod:`.stream` (one sample);
:class:`ahrskit.filters.ekf.EulerEkf` is the plain reference the kernels are tested against.
"""

from __future__ import annotations

from ahrskit.filters.base import MethodSpec, register
from ahrskit.filters.paper_ekf.batch import batch, run, split_diagnostics
from ahrskit.filters.paper_ekf.layout import COEFFICIENTS, DIAGNOSTICS, STATE
from ahrskit.filters.paper_ekf.params import (
    BROAD,
    DEFAULT,
    PAPER,
    PRESETS,
    PaperEkfParams,
    coefficients,
    initial_state,
)
from ahrskit.filters.paper_ekf.stream import PaperEkfStream, stream_step, stream_step_6d

__all__ = [
    "BROAD", "COEFFICIENTS", "DEFAULT", "DIAGNOSTICS", "PAPER", "PRESETS", "STATE",
    "PaperEkfParams", "PaperEkfStream", "batch", "coefficients", "initial_state", "run",
    "split_diagnostics", "stream_step", "stream_step_6d",
]

SUMMARY = "the paper's decoupled Euler EKFs (EKF1 roll/pitch + EKF2 yaw)"
register(MethodSpec(
    name="paper-ekf", summary=SUMMARY, params_type=PaperEkfParams, presets=PRESETS,
    batch=batch, stream=PaperEkfStream, uses_mag=True, diagnostics_optional=True,
    diagnostics=DIAGNOSTICS.names(),
))
register(MethodSpec(
    name="paper-ekf-6d", summary=SUMMARY + ", without magnetometer (yaw drifts)",
    params_type=PaperEkfParams, presets=PRESETS, batch=batch, stream=PaperEkfStream,
    uses_mag=False, diagnostics_optional=True, diagnostics=DIAGNOSTICS.names(),
))
