r"""Gyro bias from still segments, its white-noise density and an optional temperature slope.

Model: :math:`\omega_c = \omega - b_g(T)` with :math:`b_g(T) = b_0 + k\,(T - T_0)` (rad/s; the
slope :math:`k` in rad/s/°C is fitted only when temperatures are given, :math:`T_0` is their mean
over the still samples).

Noise density. The per-sample white noise :math:`\sigma` (rad/s) is estimated from first
differences within still runs, :math:`\sigma = \operatorname{std}(\Delta\omega)/\sqrt 2`, which
a slowly drifting bias does not inflate. The density follows as
:math:`N = \sigma / \sqrt{f_s}` (rad/s/√Hz), the convention of Allan-variance angle random walk
(:math:`\sigma = N/\sqrt{\Delta t}`), which is what :mod:`ahrskit.sim` uses to generate noise.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit.calibration.quality import CaptureWarning, QualityReport, UnfitCaptureError
from ahrskit.calibration.robust import spike_rows
from ahrskit.calibration.still import StillLimits, detect_still_rows, runs
from ahrskit.validation import as_samples, check_rate

__all__ = ["GYRO_METHODS", "GyroCalibration", "fit_gyro_bias", "noise_density"]

GYRO_METHODS = ("mean", "minmax")
#: Least total still time for a trustworthy bias and noise estimate, s.
MIN_STILL_S = 2.0
#: Least temperature span for a temperature slope, °C.
MIN_TEMP_SPAN_C = 2.0


@dataclass(frozen=True, eq=False)
class GyroCalibration:
    """Result of :func:`fit_gyro_bias`.

    Attributes
    ----------
    bias_rad_s : ndarray (3,)
        :math:`b_0`, rad/s (at ``temp_ref_c`` when a slope was fitted).
    noise_density_rad_s_sqrt_hz : ndarray (3,)
        White-noise density per axis, rad/s/√Hz.
    temp_coeff_rad_s_per_c : ndarray (3,) or None
        :math:`k`, rad/s per °C.
    temp_ref_c : float or None
        :math:`T_0`, °C.
    still : ndarray (N,) bool
        The samples used.
    report : QualityReport
    """

    bias_rad_s: NDArray[np.float64]
    noise_density_rad_s_sqrt_hz: NDArray[np.float64]
    temp_coeff_rad_s_per_c: NDArray[np.float64] | None = None
    temp_ref_c: float | None = None
    still: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    report: QualityReport | None = None

    def bias_at(self, temperature_c: ArrayLike | None = None) -> NDArray[np.float64]:
        """Bias (3,) or (N, 3), rad/s, at ``temperature_c`` (°C; scalar or (N,))."""
        return bias_at(self.bias_rad_s, self.temp_coeff_rad_s_per_c, self.temp_ref_c, temperature_c)


def bias_at(bias, coeff, ref_c, temperature_c) -> NDArray[np.float64]:
    """:math:`b_0 + k (T - T_0)`; just :math:`b_0` without a slope or a temperature."""
    if temperature_c is None or coeff is None or ref_c is None:
        return bias
    t = np.asarray(temperature_c, dtype=np.float64)
    if not np.all(np.isfinite(t)):
        raise ValueError("temperature_c contains NaN or inf")
    if t.ndim == 0:
        return bias + coeff * (float(t) - ref_c)
    if t.ndim != 1:
        raise ValueError(f"temperature_c must be a scalar or shape (N,); got {t.shape}")
    return bias[None, :] + (t - ref_c)[:, None] * coeff[None, :]


def noise_density(gyr_still: NDArray[np.float64], rate_hz: float, segments) -> NDArray[np.float64]:
    """White-noise density (3,) in (unit)/√Hz from still samples, first differences per run."""
    diffs = [np.diff(gyr_still[a:b], axis=0) for a, b in segments if b - a > 2]
    if not diffs:
        return np.full(3, np.nan)
    d = np.concatenate(diffs)
    sigma = np.std(d, axis=0) / np.sqrt(2.0)
    return sigma / np.sqrt(rate_hz)


def _temperature_fit(g: NDArray[np.float64], t: NDArray[np.float64]):
    ref = float(np.mean(t))
    x = t - ref
    coeff = (x @ (g - g.mean(axis=0))) / (x @ x)
    return g.mean(axis=0), coeff, ref


def fit_gyro_bias(
    gyr: ArrayLike,
    acc: ArrayLike | None = None,
    *,
    rate_hz: float,
    method: str = "mean",
    still: ArrayLike | None = None,
    temperature_c: ArrayLike | None = None,
    limits: StillLimits | None = None,
    min_still_s: float = MIN_STILL_S,
) -> GyroCalibration:
    """Gyro bias (and noise density, and temperature slope) from the still parts of a capture.

    Parameters
    ----------
    gyr : array (N, 3)
        Angular rate, rad/s.
    acc : array (N, 3), optional
        Specific force, m/s²: makes the still detection much safer.
    rate_hz : float
        Sample rate, Hz.
    method : {"mean", "minmax"}
        Bias as the mean of the still samples, or the paper's (max + min)/2 (eq. 11).
    still : array (N,) bool, optional
        Use these samples instead of detecting still segments (spike rows are still left
        out: :mod:`ahrskit.calibration.robust`; their count is the report's
        ``n_rejected_rows``).
    temperature_c : array (N,), optional
        Chip temperature, °C: fits the slope when it spans at least 2 °C.
    limits : StillLimits, optional
        Thresholds of the still detection.
    min_still_s : float
        Least still time for ``fit_ok`` (s); below it a :class:`CaptureWarning` is issued.

    Raises
    ------
    UnfitCaptureError
        No still segment at all (the report says how to capture one).
    """
    g = as_samples(gyr, "gyr")
    a = None if acc is None else as_samples(acc, "acc", g.shape[0])
    rate = check_rate(rate_hz)
    if method not in GYRO_METHODS:
        raise ValueError(f"unknown gyro method {method!r}; expected one of {GYRO_METHODS}")
    mask, rejected = _still_mask(g, a, rate, still, limits)
    temps = _temperatures(temperature_c, g.shape[0])
    segments = runs(mask)
    n_still = int(mask.sum())
    if n_still < 2:
        report = QualityReport(
            "gyro",
            method,
            False,
            "No still segment was found.",
            ("hold the device still (on a table) for a few seconds",),
            {"n_samples": float(g.shape[0]), "n_still": float(n_still)},
        )
        raise UnfitCaptureError(report)
    gs = g[mask]
    if method == "minmax":
        bias = 0.5 * (gs.max(axis=0) + gs.min(axis=0))
    else:
        bias = gs.mean(axis=0)
    coeff = ref = None
    if temps is not None and np.ptp(temps[mask]) >= MIN_TEMP_SPAN_C:
        bias, coeff, ref = _temperature_fit(gs, temps[mask])
    density = noise_density(g, rate, segments)
    report = _report(g, gs, mask, rate, method, density, temps, coeff, min_still_s)
    report.metrics["n_rejected_rows"] = float(rejected)
    if not report.fit_ok:
        warnings.warn(f"{report.verdict} {' '.join(report.advice)}", CaptureWarning, stacklevel=2)
    return GyroCalibration(bias, density, coeff, ref, mask, report)


def _still_mask(g, a, rate, still, limits) -> tuple[NDArray[np.bool_], int]:
    """The still samples without spike rows, and the number of spike rows left out."""
    if still is None:
        return detect_still_rows(g, a, rate, limits)
    mask = np.asarray(still).astype(bool).reshape(-1)
    if mask.shape != (g.shape[0],):
        raise ValueError(f"still must have shape ({g.shape[0]},); got {np.shape(still)}")
    spikes = mask & (spike_rows(g) if a is None else spike_rows(g, a))
    return mask & ~spikes, int(spikes.sum())


def _temperatures(temperature_c, n: int) -> NDArray[np.float64] | None:
    if temperature_c is None:
        return None
    t = np.asarray(temperature_c, dtype=np.float64).reshape(-1)
    if t.shape != (n,):
        raise ValueError(f"temperature_c must have shape ({n},); got {np.shape(temperature_c)}")
    if not np.all(np.isfinite(t)):
        raise ValueError("temperature_c contains NaN or inf")
    return t


def _report(g, gs, mask, rate, method, density, temps, coeff, min_still_s) -> QualityReport:
    still_s = gs.shape[0] / rate
    sigma = np.std(gs, axis=0)
    metrics: dict[str, Any] = {
        "n_samples": float(g.shape[0]),
        "n_still": float(gs.shape[0]),
        "still_fraction": float(mask.mean()),
        "still_duration_s": float(still_s),
        "n_segments": float(len(runs(mask))),
        "bias_norm_rad_s": float(np.linalg.norm(gs.mean(axis=0))),
        "bias_std_error_rad_s": float(np.max(sigma) / np.sqrt(gs.shape[0])),
        "noise_density_rad_s_sqrt_hz": float(np.nanmax(density)),
        "temperature_span_c": float(np.ptp(temps[mask])) if temps is not None else float("nan"),
    }
    advice = []
    if still_s < min_still_s:
        advice.append(
            f"only {still_s:.1f} s of still data: hold the device still for at least "
            f"{min_still_s:.0f} s"
        )
    if temps is not None and coeff is None:
        advice.append(
            f"the temperature spans only {metrics['temperature_span_c']:.1f} °C: no slope fitted "
            f"(needs {MIN_TEMP_SPAN_C:.0f} °C; record while the chip warms up)"
        )
    if advice:
        return QualityReport("gyro", method, False, "The bias is doubtful.", tuple(advice), metrics)
    verdict = f"Good: bias from {still_s:.1f} s of still data in {int(metrics['n_segments'])} runs."
    return QualityReport("gyro", method, True, verdict, (), metrics)
