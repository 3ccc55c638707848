r"""The IEEE 952 noise model fitted to an Allan variance.

.. math::

    σ^2(τ) = \frac{3 Q^2}{τ^2} + \frac{N^2}{τ} + \frac{2 \ln 2}{π} B^2 + \frac{K^2 τ}{3}

with :math:`Q` the quantisation noise (unit·s, slope −1), :math:`N` the white rate noise
(angle or velocity random walk, unit/√Hz, slope −½: :math:`N = σ(1\,\mathrm{s})` on that
line), :math:`B` the bias instability (unit, the flat floor :math:`σ ≈ 0.664 B`) and
:math:`K` the rate random walk (unit/√s, slope +½: :math:`K = σ(3\,\mathrm{s})` on that line).

The fit is linear in :math:`c = (Q^2, N^2, B^2, K^2) ≥ 0`: iteratively reweighted
non-negative least squares with :math:`\mathrm{Var}\,\hat σ^2_i = 2 σ^4_i / ν_i`
(:math:`ν_i` the equivalent degrees of freedom of the term dominating the model at
:math:`τ_i`, :func:`ahrskit.calibration.allan.edf`), and the correlation between the
overlapping estimates at neighbouring octaves, :math:`ρ^{|\log_2 τ_i/τ_j|}` with
:data:`OCTAVE_CORRELATION`, in the weight matrix (generalised least squares). The
covariance of :math:`c` is :math:`(A^T W A)^{-1}`; a figure :math:`\sqrt{c}` has the
uncertainty :math:`σ_c / (2\sqrt{c})` and the interval :math:`[\sqrt{c - zσ_c},
\sqrt{c + zσ_c}]`. A term whose lower bound is 0 is *not visible* in the recording. The
covariance includes :data:`MODEL_TOLERANCE`, is scaled by :math:`χ^2/\mathrm{dof}` when
that exceeds 1, and by :data:`UNCERTAINTY_SCALE`². Quantisation is fitted only where
visible: when σ falls faster than :math:`τ^{-3/4}` over the first octave (a rate-output
MEMS sensor rounds the *rate*, which adds white rate noise, not the −1 slope of an angle
quantiser).

The fit's residual is reported as :math:`χ^2/\mathrm{dof}` of the weighted fit (≈ 1 for a
recording the model describes) and the rms relative difference of the deviations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ahrskit.calibration.allan import AllanResult, edf, local_slope

__all__ = [
    "MODEL_TOLERANCE",
    "OCTAVE_CORRELATION",
    "UNCERTAINTY_SCALE",
    "NoiseFigure",
    "NoiseModel",
    "fit_noise_model",
    "quantisation_visible",
]

#: Correlation assumed between overlapping Allan variances one octave apart.
OCTAVE_CORRELATION = 0.7
#: Factor on the figures' 1-σ uncertainties. Without it the spread of (fit − truth)/σ reached
#: 1.2–1.25 on simulated hours whose terms overlap strongly (tests/test_noise_model.py's
#: figures with a rate random walk of 3e-5 rad/s/√s): the χ² model of the weights is
#: approximate. ``python benchmarks/allan_bench.py`` prints the spread with it.
UNCERTAINTY_SCALE = 1.25
#: Relative accuracy of the model itself, on σ²: added in quadrature to each estimate's
#: statistical scatter, so that a recording of millions of samples does not claim more
#: precision than a four-term model can describe.
MODEL_TOLERANCE = 0.01
_FLICKER = 2.0 * math.log(2.0) / math.pi
_TERMS = ("quantisation", "white", "bias_instability", "random_walk")
_SLOPES = np.array([-1.0, -0.5, 0.0, 0.5])
_UNITS = {
    "gyro": {"unit": "rad_s", "quantisation": "quantisation_rad", "white": "arw_rad_s_sqrt_hz",
             "bias_instability": "bias_instability_rad_s", "random_walk": "rrw_rad_s_sqrt_s"},
    "accel": {"unit": "m_s2", "quantisation": "quantisation_m_s", "white": "vrw_m_s2_sqrt_hz",
              "bias_instability": "bias_instability_m_s2", "random_walk": "rrw_m_s2_sqrt_s"},
}


@dataclass(frozen=True)
class NoiseFigure:
    """One figure of the model with its uncertainty.

    Attributes
    ----------
    value : float
        Best estimate, in the unit named by the figure's key.
    sigma : float
        1-σ uncertainty, same unit.
    lo, hi : float
        Confidence interval at :attr:`NoiseModel.confidence`, same unit.
    visible : bool
        False when the interval reaches 0: the term does not show in this recording.
    """

    value: float
    sigma: float
    lo: float
    hi: float
    visible: bool

    def to_dict(self) -> dict[str, float | bool]:
        """JSON-able dict."""
        return {"value": float(self.value), "sigma": float(self.sigma), "lo": float(self.lo),
                "hi": float(self.hi),
                "visible": bool(self.visible)}


@dataclass(frozen=True)
class NoiseModel:
    """Fitted noise model of one sensor (one axis, or all axes pooled).

    Attributes
    ----------
    sensor : str
        ``"gyro"`` (rad/s) or ``"accel"`` (m/s²).
    figures : dict[str, NoiseFigure]
        Keyed by name with unit: gyro ``quantisation_rad``, ``arw_rad_s_sqrt_hz``,
        ``bias_instability_rad_s``, ``rrw_rad_s_sqrt_s``; accel ``quantisation_m_s``,
        ``vrw_m_s2_sqrt_hz``, ``bias_instability_m_s2``, ``rrw_m_s2_sqrt_s``.
    bias_instability_tau_s : float
        τ of the flat minimum of the fitted deviation, s.
    residual_chi2_dof : float
        χ²/dof of the weighted fit.
    residual_rms_rel : float
        rms of σ̂/σ_fit − 1 over the τ fitted.
    confidence : float
        Level of the figures' intervals.
    taus_s, adev_fit : ndarray (T,)
        τ and the fitted σ(τ) (for plots).
    coefficients : ndarray (4,)
        (Q², N², B², K²).
    covariance : ndarray (4, 4)
        Their covariance.
    """

    sensor: str
    figures: dict[str, NoiseFigure]
    bias_instability_tau_s: float
    residual_chi2_dof: float
    residual_rms_rel: float
    confidence: float
    taus_s: NDArray[np.float64]
    adev_fit: NDArray[np.float64]
    coefficients: NDArray[np.float64]
    covariance: NDArray[np.float64]

    def figure(self, term: str) -> NoiseFigure:
        """The figure of ``term``: quantisation, white, bias_instability or random_walk."""
        return self.figures[_UNITS[self.sensor][term]]

    def term_adev(self, term: str, taus_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """σ(τ) of one term alone (the straight line of the log-log plot)."""
        i = _TERMS.index(term)
        return np.sqrt(self.coefficients[i] * _design(np.asarray(taus_s, dtype=float))[:, i])

    def to_dict(self) -> dict:
        """JSON-able summary (figures, τ of the minimum, residuals)."""
        return {
            **{k: f.to_dict() for k, f in self.figures.items()},
            "bias_instability_tau_s": self.bias_instability_tau_s,
            "residual_chi2_dof": self.residual_chi2_dof,
            "residual_rms_rel": self.residual_rms_rel,
            "confidence": self.confidence,
        }


def _design(taus: NDArray[np.float64]) -> NDArray[np.float64]:
    """Columns of σ²(τ) per unit coefficient (Q², N², B², K²)."""
    return np.column_stack([3.0 / taus**2, 1.0 / taus, np.full(taus.shape, _FLICKER), taus / 3.0])


def _weight_matrix(avar_model, nu, log2_tau) -> NDArray[np.float64]:
    sd = avar_model * np.sqrt(2.0 / nu + MODEL_TOLERANCE**2)
    corr = OCTAVE_CORRELATION ** np.abs(log2_tau[:, None] - log2_tau[None, :])
    return np.linalg.inv(corr * np.outer(sd, sd))


def _nnls_gls(a, b, w) -> NDArray[np.float64]:
    """argmin (Ac − b)ᵀ W (Ac − b) with c ≥ 0."""
    from scipy.optimize import nnls

    chol = np.linalg.cholesky(w)  # W = L Lᵀ -> ‖Lᵀ(Ac − b)‖²
    scale = np.sqrt(np.sum((chol.T @ a) ** 2, axis=0))
    scale[scale == 0] = 1.0
    c, _ = nnls((chol.T @ a) / scale, chol.T @ b, maxiter=1000)
    return c / scale


def fit_noise_model(
    result: AllanResult,
    sensor: str,
    *,
    column: int | None = None,
    confidence: float = 0.95,
    iterations: int = 8,
) -> NoiseModel:
    """Fit the model of the module docstring to an Allan deviation.

    Parameters
    ----------
    result : AllanResult
        From :func:`ahrskit.calibration.allan`.
    sensor : str
        ``"gyro"`` or ``"accel"`` (names and units of the figures).
    column : int, optional
        Axis of a (T, k) result; default: all axes pooled (mean Allan variance, degrees
        of freedom summed — axes assumed independent and alike).
    confidence : float
        Level of the figures' intervals (default 0.95).
    iterations : int
        Reweighting passes.
    """
    from scipy.stats import norm

    if sensor not in _UNITS:
        raise ValueError(f"sensor must be 'gyro' or 'accel'; got {sensor!r}")
    avar, axes = _pooled_avar(result, column)
    taus = result.taus_s
    if taus.size < 5:
        raise ValueError(
            f"only {taus.size} averaging times: the recording is too short for a noise model "
            "(use at least a few minutes of still data)"
        )
    a = _design(taus)
    if not quantisation_visible(avar):
        a[:, 0] = 0.0  # rate-output sensors round the rate: white, not angle quantisation
    log2_tau = np.log2(taus)
    model = avar.copy()
    slopes = local_slope(taus, np.sqrt(avar))  # first pass: the measured slopes
    for _ in range(iterations):
        nu = axes * edf(result.n_samples + 1, result.factors, slopes)
        w = _weight_matrix(np.maximum(model, np.finfo(float).tiny), nu, log2_tau)
        c = _nnls_gls(a, avar, w)
        model = a @ c
        slopes = _SLOPES[np.argmax(a * c, axis=1)]  # then: the term dominating the model
    resid = avar - model
    dof = max(taus.size - int(np.count_nonzero(c > 0)), 1)
    chi2_dof = float(resid @ w @ resid / dof)
    cov = np.linalg.pinv(a.T @ w @ a) * max(chi2_dof, 1.0) * UNCERTAINTY_SCALE**2
    z = float(norm.ppf(0.5 + confidence / 2.0))
    names = _UNITS[sensor]
    figures = {names[t]: _figure(c[i], cov[i, i], z) for i, t in enumerate(_TERMS)}
    fine = np.geomspace(taus[0], taus[-1], 400)
    return NoiseModel(
        sensor=sensor,
        figures=figures,
        bias_instability_tau_s=float(fine[np.argmin(_design(fine) @ c)]),
        residual_chi2_dof=chi2_dof,
        residual_rms_rel=float(np.sqrt(np.mean((np.sqrt(avar / model) - 1.0) ** 2))),
        confidence=confidence,
        taus_s=taus,
        adev_fit=np.sqrt(model),
        coefficients=c,
        covariance=np.asarray(cov, dtype=np.float64),
    )


def quantisation_visible(avar: NDArray[np.float64]) -> bool:
    """True when σ falls faster than τ^−¾ over the first octave (towards the −1 slope of Q)."""
    return bool(avar[1] < avar[0] * 2.0**-1.5)


def _pooled_avar(result: AllanResult, column: int | None) -> tuple[NDArray[np.float64], int]:
    avar = result.avar
    if avar.ndim == 1:
        return avar, 1
    if column is not None:
        return avar[:, column], 1
    return avar.mean(axis=1), avar.shape[1]


def _figure(c: float, var_c: float, z: float) -> NoiseFigure:
    sigma_c = math.sqrt(max(var_c, 0.0))
    value = math.sqrt(max(c, 0.0))
    lo_c, hi_c = c - z * sigma_c, c + z * sigma_c
    sigma = sigma_c / (2.0 * value) if value > 0 else math.sqrt(sigma_c)
    return NoiseFigure(
        value=value,
        sigma=sigma,
        lo=math.sqrt(max(lo_c, 0.0)),
        hi=math.sqrt(max(hi_c, 0.0)),
        visible=lo_c > 0.0,
    )
