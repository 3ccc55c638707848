r"""Magnetometer calibration: hard iron :math:`h` and soft iron :math:`S`.

The model (accel/gyro sensor frame, µT):

.. math:: m_c = S\,(m - h)

:math:`m` the measured field, :math:`h` (3,) the hard-iron offset in µT, :math:`S` (3, 3) the
dimensionless soft-iron matrix, :math:`m_c` the calibrated field whose norm is constant
(``field_ut``) in a clean environment.

Methods of :func:`fit_magnetometer`:

``"minmax"``
    The paper's eq. 9–10: :math:`h_i = (\max_i + \min_i)/2`, half-ranges
    :math:`r_i = (\max_i - \min_i)/2`, diagonal :math:`S_{ii} = \bar r / r_i` (the field norm
    becomes :math:`\bar r`, the mean half-range, or ``expected_field_ut`` when given).
    Not robust: one wild sample moves a min or a max. Biased when an axis never points along
    the field: after the paper's rotations the axis swept only in the flat Z turn sees
    :math:`\pm B\cos I` (horizontal part) instead of :math:`\pm B`, so its scale is off by
    :math:`1/\cos I` (28 % at São Paulo's I = −39°).
``"diagonal"``
    Robust axis-aligned ellipsoid fit (:func:`~ahrskit.calibration.ellipsoid.fit_axis_aligned`):
    diagonal :math:`S` like min/max but fitted to the norm, so two full turns in two planes
    (the paper's captures) determine it without the inclination bias. Scale as ``"ellipsoid"``.
``"ellipsoid"``
    Robust full ellipsoid fit (:mod:`ahrskit.calibration.ellipsoid`): symmetric :math:`S`
    (the symmetric square root; the rotation the model cannot see is that of the polar
    decomposition of the true inverse distortion). Its scale makes :math:`\det S = 1`
    (``field_ut`` = geometric mean of the ellipsoid's semi-axes) unless ``expected_field_ut``
    is given, in which case the calibrated norm is that field.

Exports: :meth:`MagCalibration.to_fusion` (Fusion's ``c = S (u − h)``),
:meth:`MagCalibration.to_matlab` (MATLAB ``magcal``: ``C = (D − b)·A`` with row vectors, so
``A = Sᵀ``, ``b = hᵀ``), :meth:`MagCalibration.to_minmax` (offsets and per-axis scales).

Past 400 lines as one model (``m_cal = S (m − h)``) with its fits, their checks and
exports; the ellipsoid algebra is already apart (:mod:`.ellipsoid`). The next split would
put the diagonal and sphere fits in a module of their own.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit.calibration.ellipsoid import fit_axis_aligned, fit_ellipsoid
from ahrskit.calibration.quality import (
    CaptureWarning,
    MagLimits,
    QualityReport,
    UnfitCaptureError,
    axis_name,
    direction_spread,
    least_visited_axis,
    other_axes,
    sphere_coverage,
)
from ahrskit.calibration.sanity import (
    MAX_HARD_IRON_UT,
    SOFT_IRON_SINGULAR_VALUES,
    check_matrix_near_identity,
    check_offset,
)
from ahrskit.validation import MAG_NORM_BAND_UT, as_samples, mag_unit_message

__all__ = ["MAG_METHODS", "MagCalibration", "assess_magnetometer", "fit_magnetometer"]

MAG_METHODS = ("minmax", "ellipsoid", "diagonal")


def _as_vector3(x: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = (
        np.asarray(x, dtype=np.float64).reshape(-1)
        if np.ndim(x) == 2
        else np.asarray(x, dtype=np.float64)
    )
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,); got {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _as_matrix3(x: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (3, 3):
        raise ValueError(f"{name} must have shape (3, 3); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if abs(np.linalg.det(arr)) < 1e-12:
        raise ValueError(f"{name} is singular; a calibration matrix must be invertible")
    return arr


def _optional_field(x: Any, name: str = "field_ut") -> float | None:
    if x is None:
        return None
    v = float(x)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive field magnitude in µT; got {x!r}")
    return v


def apply_to_samples(x: ArrayLike, name: str, fn) -> NDArray[np.float64]:
    """Apply ``fn`` to samples (N, 3) or one sample (3,), returning the same shape."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape == (3,):
        return fn(as_samples(arr[None, :], name))[0]
    return fn(as_samples(arr, name))


@dataclass(frozen=True, eq=False)
class MagCalibration:
    r"""Magnetometer calibration :math:`m_c = S\,(m - h)`.

    Attributes
    ----------
    hard_iron_ut : ndarray (3,)
        :math:`h`, µT, sensor (accel) frame.
    soft_iron : ndarray (3, 3)
        :math:`S`, dimensionless (symmetric for the ellipsoid fit, diagonal for min/max).
    field_ut : float or None
        Norm of the calibrated field, µT (None when unknown, e.g. after an import).
    method : str
        ``"minmax"``, ``"ellipsoid"``, or where it came from (``"fusion"``, ``"matlab"``, ...).
    report : QualityReport or None
        Quality of the fit (None for imported parameters).
    """

    hard_iron_ut: NDArray[np.float64]
    soft_iron: NDArray[np.float64]
    field_ut: float | None = None
    method: str = "ellipsoid"
    report: QualityReport | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "hard_iron_ut", _as_vector3(self.hard_iron_ut, "hard_iron_ut"))
        object.__setattr__(self, "soft_iron", _as_matrix3(self.soft_iron, "soft_iron"))
        object.__setattr__(self, "field_ut", _optional_field(self.field_ut))
        check_offset(self.hard_iron_ut, "hard_iron_ut", MAX_HARD_IRON_UT, "µT")
        check_matrix_near_identity(self.soft_iron, "soft_iron_unitless", SOFT_IRON_SINGULAR_VALUES)

    @property
    def hard_iron(self) -> NDArray[np.float64]:
        """Alias of :attr:`hard_iron_ut` (µT)."""
        return self.hard_iron_ut

    @classmethod
    def identity(cls) -> MagCalibration:
        """No correction (h = 0, S = I)."""
        return cls(np.zeros(3), np.eye(3), None, "identity")

    def apply(self, mag: ArrayLike) -> NDArray[np.float64]:
        """Calibrated field :math:`S(m-h)`, µT, for ``mag`` (N, 3) or (3,) in µT."""
        return apply_to_samples(mag, "mag", lambda m: (m - self.hard_iron_ut) @ self.soft_iron.T)

    def allclose(self, other: MagCalibration, *, rtol: float = 1e-9, atol: float = 1e-9) -> bool:
        """True when ``h`` and ``S`` of both agree within tolerances."""
        return bool(
            np.allclose(self.hard_iron_ut, other.hard_iron_ut, rtol=rtol, atol=atol)
            and np.allclose(self.soft_iron, other.soft_iron, rtol=rtol, atol=atol)
        )

    # --- JSON -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict, unit in every key (inverse of :meth:`from_dict`)."""
        return {
            "method": self.method,
            "hard_iron_ut": self.hard_iron_ut.tolist(),
            "soft_iron_unitless": self.soft_iron.tolist(),
            "field_ut": self.field_ut,
            "quality": None if self.report is None else self.report.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MagCalibration:
        """Rebuild from :meth:`to_dict` output (``ValueError`` naming a missing key)."""
        if not isinstance(d, dict):
            raise ValueError(f"a magnetometer calibration must be a dict; got {type(d).__name__}")
        for key in ("hard_iron_ut", "soft_iron_unitless"):
            if key not in d:
                raise ValueError(f"magnetometer calibration lacks {key!r}")
        quality = d.get("quality")
        return cls(
            hard_iron_ut=d["hard_iron_ut"],
            soft_iron=d["soft_iron_unitless"],
            field_ut=d.get("field_ut"),
            method=str(d.get("method", "unknown")),
            report=None if quality is None else QualityReport.from_dict(quality),
        )

    # --- exports --------------------------------------------------------------------------
    def to_fusion(self) -> dict[str, list]:
        """Fusion (xioTechnologies) layout: ``c = softIronMatrix · (u − hardIronOffset)``.

        Returns ``{"soft_iron_matrix": S (3×3 nested list), "hard_iron_offset": h (3,)}`` in µT,
        in ahrskit's sensor (accel) frame.
        """
        return {
            "soft_iron_matrix": self.soft_iron.tolist(),
            "hard_iron_offset": self.hard_iron_ut.tolist(),
        }

    @classmethod
    def from_fusion(
        cls, soft_iron_matrix: ArrayLike, hard_iron_offset: ArrayLike, field_ut: float | None = None
    ) -> MagCalibration:
        """Import Fusion's ``softIronMatrix`` (3, 3) and ``hardIronOffset`` (3,) µT."""
        return cls(_as_vector3(hard_iron_offset, "hard_iron_ut"),
                   _as_matrix3(soft_iron_matrix, "soft_iron"), field_ut, "fusion")

    def to_matlab(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """MATLAB ``magcal`` layout ``(A, b)``: ``C = (D − b)·A`` with samples as rows.

        Returns ``A = Sᵀ`` (3, 3) and ``b = hᵀ`` (1, 3) µT.
        """
        return self.soft_iron.T.copy(), self.hard_iron_ut[None, :].copy()

    @classmethod
    def from_matlab(
        cls, a: ArrayLike, b: ArrayLike, field_ut: float | None = None
    ) -> MagCalibration:
        """Import MATLAB ``magcal``'s ``A`` (3, 3) and ``b`` (1, 3) or (3,) µT (``S = Aᵀ``)."""
        return cls(_as_vector3(b, "hard_iron_ut"), np.asarray(a, dtype=np.float64).T, field_ut,
                   "matlab")

    def to_minmax(self) -> dict[str, list]:
        """Offsets and per-axis scales ``c_i = scale_i (u_i − offset_i)``.

        Returns ``{"offset_ut": h (3,), "scale": diag(S) (3,)}``.

        Raises
        ------
        ValueError
            When :math:`S` has off-diagonal terms (a full soft iron has no per-axis form).
        """
        off = self.soft_iron - np.diag(np.diag(self.soft_iron))
        if np.max(np.abs(off)) > 1e-9 * np.max(np.abs(self.soft_iron)):
            raise ValueError(
                "soft_iron has off-diagonal terms; per-axis min/max scales cannot represent it "
                "(export with to_fusion() or to_matlab())"
            )
        return {"offset_ut": self.hard_iron_ut.tolist(), "scale": np.diag(self.soft_iron).tolist()}

    @classmethod
    def from_minmax(
        cls, offset_ut: ArrayLike, scale: ArrayLike, field_ut: float | None = None
    ) -> MagCalibration:
        """Import per-axis offsets (3,) µT and scales (3,)."""
        return cls(_as_vector3(offset_ut, "hard_iron_ut"), np.diag(_as_vector3(scale, "scale")),
                   field_ut, "minmax")


# --- fitting ------------------------------------------------------------------------------
def _check_mag(mag: ArrayLike) -> NDArray[np.float64]:
    m = as_samples(mag, "mag")
    norm = float(np.median(np.linalg.norm(m, axis=1)))
    lo, hi = MAG_NORM_BAND_UT
    if not lo <= norm <= hi:
        raise ValueError(mag_unit_message(norm))
    return m


def _check_method(method: str) -> str:
    if method not in MAG_METHODS:
        raise ValueError(f"unknown magnetometer method {method!r}; expected one of {MAG_METHODS}")
    return method


def _minmax(m: NDArray[np.float64], expected: float | None):
    hi, lo = m.max(axis=0), m.min(axis=0)
    center = 0.5 * (hi + lo)
    half_range = 0.5 * (hi - lo)
    field_ut = expected if expected is not None else float(np.mean(half_range))
    return center, half_range, field_ut


def fit_magnetometer(
    mag: ArrayLike,
    method: str = "ellipsoid",
    *,
    expected_field_ut: float | None = None,
    limits: MagLimits | None = None,
    trim_sigma: float = 3.5,
    strict: bool = True,
) -> MagCalibration:
    """Fit hard and soft iron to a magnetometer capture.

    Parameters
    ----------
    mag : array (N, 3)
        Raw field, µT, sensor (accel) frame, taken while rotating the device.
    method : {"ellipsoid", "minmax", "diagonal"}
        See the module docstring.
    expected_field_ut : float, optional
        The local field magnitude (µT, e.g. from a geomagnetic model): sets the calibrated norm
        and is compared with the fit in the report.
    limits : MagLimits, optional
        Thresholds of the verdict.
    trim_sigma : float
        Ellipsoid only: outlier threshold in robust standard deviations of the norm residual.
    strict : bool
        When False, a fit that the capture does not determine but that could still be computed
        is returned (``report.fit_ok = False``, with a :class:`CaptureWarning`) instead of
        raising :class:`UnfitCaptureError` (the paper's procedure uses this).

    Returns
    -------
    MagCalibration
        With ``report`` (:class:`QualityReport`). When a check fails that still leaves the fit
        determined (low coverage, large residual, field far from the expected one), the
        calibration is returned with ``report.fit_ok = False`` and a :class:`CaptureWarning`
        is issued.

    Raises
    ------
    UnfitCaptureError
        (a ``ValueError``) when the capture cannot determine the fit: one plane (or an
        ill-conditioned fit) for ``"ellipsoid"``, an axis that was not swept for ``"minmax"``.
        Its ``report`` holds the verdict and the advice.
    ValueError
        Bad input (shape, NaN, not in µT, unknown method).
    """
    m = _check_mag(mag)
    _check_method(method)
    expected = _optional_field(expected_field_ut, "expected_field_ut")
    lim = limits if limits is not None else MagLimits()
    if method == "minmax":
        center, half_range, field_ut = _minmax(m, expected)
        if np.min(half_range) <= 0:
            raise UnfitCaptureError(
                _report(m, None, "minmax", expected, lim, half_range=half_range)
            )
        cal = MagCalibration(center, np.diag(field_ut / half_range), field_ut, "minmax")
        report = _report(
            m,
            cal,
            "minmax",
            expected,
            lim,
            half_range=half_range,
            natural_field_ut=float(np.mean(half_range)),
        )
    else:
        cal, report = _fit_ellipsoid(m, expected, lim, trim_sigma, method)
    if not report.fit_ok and (cal is None or (strict and _undetermined(report, lim))):
        raise UnfitCaptureError(report)
    if not report.fit_ok:
        warnings.warn(f"{report.verdict} {' '.join(report.advice)}", CaptureWarning, stacklevel=2)
    return replace(cal, report=report)


def _fit_ellipsoid(m, expected, lim, trim_sigma, method):
    spread, _ = direction_spread(m - np.median(m, axis=0))
    if method == "ellipsoid" and spread < lim.min_spread_ratio:
        return None, _report(m, None, method, expected, lim)
    fitter = fit_ellipsoid if method == "ellipsoid" else fit_axis_aligned
    try:
        fit = fitter(m, trim_sigma=trim_sigma)
    except ValueError as exc:
        return None, _report(m, None, method, expected, lim, failure=str(exc))
    s_unit = fit.matrix
    natural = float(np.linalg.det(s_unit) ** (-1.0 / 3.0))  # the field when det S = 1
    field_ut = expected if expected is not None else natural
    cal = MagCalibration(fit.center, field_ut * s_unit, field_ut, method)
    report = _report(
        m,
        cal,
        method,
        expected,
        lim,
        inliers=fit.inliers,
        condition=fit.condition_number,
        center_std=fit.center_std,
        natural_field_ut=natural,
    )
    return cal, report


def _undetermined(report: QualityReport, lim: MagLimits) -> bool:
    """True when the capture cannot determine the fit (as opposed to a doubtful fit)."""
    mt = report.metrics
    if report.method == "minmax":
        return not mt["axis_range_ratio"] >= lim.min_axis_range_ratio
    determined = mt["condition_number"] <= lim.max_condition_number  # False for NaN
    return not (determined and mt["spread_ratio"] >= lim.min_spread_ratio)


def assess_magnetometer(
    mag: ArrayLike,
    calibration: MagCalibration,
    *,
    expected_field_ut: float | None = None,
    limits: MagLimits | None = None,
) -> QualityReport:
    """Quality report of ``calibration`` on a (possibly different) capture ``mag`` (N, 3) µT.

    Use it to check a stored calibration against a fresh capture: the norm residual and the
    coverage are those of ``mag``; no sample is treated as an outlier.
    """
    m = _check_mag(mag)
    expected = _optional_field(expected_field_ut, "expected_field_ut")
    lim = limits if limits is not None else MagLimits()
    return _report(m, calibration, calibration.method, expected, lim)


def _norm_std_percent(v: NDArray[np.float64]) -> float:
    n = np.linalg.norm(v, axis=1)
    return float(100.0 * np.std(n) / np.mean(n))


def _report(
    m: NDArray[np.float64],
    cal: MagCalibration | None,
    method: str,
    expected: float | None,
    lim: MagLimits,
    *,
    inliers: NDArray[np.bool_] | None = None,
    condition: float = float("nan"),
    half_range: NDArray[np.float64] | None = None,
    failure: str | None = None,
    center_std: NDArray[np.float64] | None = None,
    natural_field_ut: float | None = None,
) -> QualityReport:
    keep = np.ones(m.shape[0], bool) if inliers is None else inliers
    center = cal.hard_iron_ut if cal is not None else 0.5 * (m.max(axis=0) + m.min(axis=0))
    calibrated = cal.apply(m[keep]) if cal is not None else m[keep] - center
    if half_range is None:
        half_range = 0.5 * (m[keep].max(axis=0) - m[keep].min(axis=0))
    raw_center = 0.5 * (m[keep].max(axis=0) + m[keep].min(axis=0))
    raw = m[keep] - raw_center
    spread, normal = direction_spread(raw)
    field_ut = float(np.mean(np.linalg.norm(calibrated, axis=1))) if cal is not None else np.nan
    # The field the data imply (det S = 1, or the mean half-range), before any rescaling to
    # the expected one: that is what is compared with the expected field.
    fitted_ut = field_ut if natural_field_ut is None else natural_field_ut
    hard_std = np.nan if center_std is None else float(np.max(center_std))
    metrics = {
        "n_samples": float(m.shape[0]),
        "n_outliers": float(m.shape[0] - int(keep.sum())),
        "outlier_fraction": float(1.0 - keep.mean()),
        "norm_std_percent_before": _norm_std_percent(m[keep]),
        "norm_std_percent": _norm_std_percent(calibrated) if cal is not None else np.nan,
        "coverage_fraction": sphere_coverage(calibrated),
        "spread_ratio": spread,
        "axis_range_ratio": float(np.min(half_range) / np.max(half_range))
        if np.max(half_range) > 0
        else 0.0,
        "condition_number": float(condition),
        "hard_iron_std_ut": hard_std,
        "hard_iron_std_percent": 100.0 * hard_std / fitted_ut if cal is not None else np.nan,
        "field_ut": field_ut,
        "fitted_field_ut": fitted_ut,
        "expected_field_ut": np.nan if expected is None else expected,
        "field_error_percent": np.nan
        if expected is None or cal is None
        else float(100.0 * (fitted_ut / expected - 1.0)),
    }
    narrow = "XYZ"[int(np.argmin(half_range))]
    verdict, advice = _verdict(metrics, method, lim, calibrated, normal, failure, narrow, raw)
    return QualityReport("mag", method, not advice, verdict, tuple(advice), metrics)


def _verdict(mt, method, lim: MagLimits, calibrated, normal, failure, narrow: str, raw):
    advice: list[str] = []
    cover = mt["coverage_fraction"]
    if failure is not None:
        advice.append(f"the fit failed ({failure}); rotate the device through many orientations")
    if method == "ellipsoid" and not mt["spread_ratio"] >= lim.min_spread_ratio:
        ax = axis_name(normal)
        advice.append(
            f"the samples lie in one plane (rotation about sensor {ax} only): a 3-D fit needs "
            f"rotations about {other_axes(ax)} too (rotate more about {other_axes(ax)[0]})"
        )
    elif method == "diagonal" and not mt["spread_ratio"] >= lim.min_spread_ratio:
        ax = axis_name(normal)
        mt["hard_iron_std_ut"] = mt["hard_iron_std_percent"] = float("inf")
        advice.append(
            f"the samples lie in one plane (rotation about sensor {ax} only): the hard iron "
            f"along {ax} and the {ax} scale are not determined (one circle fits any of them: "
            f"the hard iron is uncertain by as much as the field itself); the diagonal fit "
            f"needs two full turns in two planes (turn about {other_axes(ax)[0]} too)"
        )
    elif method != "minmax" and mt["condition_number"] > lim.max_condition_number:
        advice.append(
            f"the fit is ill-conditioned (condition number {mt['condition_number']:.3g}): the "
            f"capture does not determine all {9 if method == 'ellipsoid' else 6} parameters; "
            "tumble the device through all "
            f"orientations (the field never came near sensor {least_visited_axis(raw)})"
        )
    if method == "minmax" and not mt["axis_range_ratio"] >= lim.min_axis_range_ratio:
        advice.append(
            f"sensor {narrow} was barely swept (range ratio {mt['axis_range_ratio']:.2f}): "
            f"rotate about {other_axes(narrow)} too, so that {narrow} points along and against "
            "the field"
        )
    if not advice and mt["hard_iron_std_percent"] > lim.max_hard_iron_std_percent:
        advice.append(
            f"the hard iron is uncertain (±{mt['hard_iron_std_ut']:.2f} µT, "
            f"{mt['hard_iron_std_percent']:.2f} % of the field): rotate through more "
            f"orientations (the field never came near sensor {least_visited_axis(calibrated)})"
        )
    if method == "ellipsoid" and not advice and cover < lim.min_coverage_fraction:
        advice.append(
            f"only {100 * cover:.0f} % of the directions were visited: rotate more, e.g. so "
            f"that sensor {least_visited_axis(calibrated)} points along the field"
        )
    if mt["norm_std_percent"] > lim.max_norm_std_percent:
        if method in ("minmax", "diagonal"):
            cause = (
                "min/max scales an axis by the range it saw, which is short of the full field "
                "for an axis that never pointed along it (the field's inclination) and long by "
                "the noise: prefer method 'diagonal' (two turns suffice) or, with a full "
                "tumble, 'ellipsoid'"
                if method == "minmax"
                else "a diagonal soft iron cannot undo a full one: tumble the device and use "
                "method 'ellipsoid'"
            )
        else:
            cause = "move away from iron, magnets and motors, and rotate slowly"
        advice.append(
            f"the calibrated norm still varies by {mt['norm_std_percent']:.2f} % (std): {cause}"
        )
    if abs(mt["field_error_percent"]) > lim.max_field_error_percent:
        advice.append(
            f"the fitted field {mt['fitted_field_ut']:.1f} µT differs from the expected "
            f"{mt['expected_field_ut']:.1f} µT by {mt['field_error_percent']:+.1f} %: check the "
            "expected value and the surroundings (a disturbed field)"
        )
    if advice:
        return "The capture is unfit for a trustworthy calibration.", advice
    return (
        f"Good fit: the calibrated field norm varies by {mt['norm_std_percent']:.2f} % "
        f"with {100 * cover:.0f} % of directions covered.",
        advice,
    )
