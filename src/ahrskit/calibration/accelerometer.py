r"""Accelerometer calibration from still poses (six-position or any orientation).

Model: :math:`a_c = M_a\,(a - b_a)` with the offset :math:`b_a` (3,) in m/s² and the
dimensionless matrix :math:`M_a` (3, 3) holding scales (diagonal) and misalignment
(off-diagonal). At rest :math:`\lVert a_c \rVert = g`, so the still means :math:`\bar a_k` of
the poses give the residuals

.. math:: e_k = \lVert M_a (\bar a_k - b_a) \rVert - g ,

minimised by nonlinear least squares. Gravity alone cannot see a rotation of :math:`M_a`, so
:math:`M_a` is taken **symmetric** (6 parameters; the same choice as the magnetometer's soft
iron). Models: ``"diagonal"`` (offsets and scales, 6 parameters: the classic six-position
calibration, needs ≥ 6 distinct poses), ``"full"`` (offsets, scales and misalignment, 9
parameters, needs ≥ 9 poses), ``"auto"`` (full when there are ≥ 9 poses and the fit is
well conditioned, else diagonal).

Poses are found automatically (:func:`detect_still_poses`): still runs (see
:mod:`ahrskit.calibration.still`; spike rows left out and counted in the report's
``n_rejected_rows``) whose mean directions differ by more than
``min_separation_rad`` (5°) are distinct poses; closer runs are one pose revisited, averaged.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import optimize

from ahrskit.calibration.ellipsoid import upper_to_symmetric
from ahrskit.calibration.quality import (
    AXES,
    CaptureWarning,
    QualityReport,
    UnfitCaptureError,
)
from ahrskit.calibration.still import StillLimits, detect_still_rows, runs
from ahrskit.conventions import STANDARD_GRAVITY_M_S2
from ahrskit.validation import as_samples, check_acc_units, check_rate

__all__ = [
    "ACCEL_MODELS",
    "AccelCalibration",
    "StillPose",
    "detect_still_poses",
    "fit_accelerometer",
    "fit_accelerometer_poses",
]

ACCEL_MODELS = ("auto", "diagonal", "full")
#: Parameters of each model.
N_PARAMS = {"diagonal": 6, "full": 9}
#: Above this condition number of the Jacobian the fit is not determined.
MAX_CONDITION = 1e3
#: Residual RMS beyond which the fit is poor, m/s² (~5 mg).
MAX_RESIDUAL_M_S2 = 0.05


@dataclass(frozen=True)
class StillPose:
    """One still pose: ``mean_acc_m_s2`` (3,), the number of samples, and its runs."""

    mean_acc_m_s2: NDArray[np.float64]
    n_samples: int
    runs: tuple[tuple[int, int], ...]


@dataclass(frozen=True, eq=False)
class AccelCalibration:
    """Result of :func:`fit_accelerometer`: ``a_c = matrix @ (a − offset_m_s2)``.

    Attributes
    ----------
    offset_m_s2 : ndarray (3,)
    matrix : ndarray (3, 3)
        Symmetric, dimensionless (diagonal for the ``"diagonal"`` model).
    model : str
    poses : tuple of StillPose
    report : QualityReport
    """

    offset_m_s2: NDArray[np.float64]
    matrix: NDArray[np.float64]
    model: str
    poses: tuple[StillPose, ...] = ()
    report: QualityReport | None = None

    def apply(self, acc: ArrayLike) -> NDArray[np.float64]:
        """Calibrated specific force (N, 3) or (3,), m/s²."""
        a = np.asarray(acc, dtype=np.float64)
        return (a - self.offset_m_s2) @ self.matrix.T


def detect_still_poses(
    acc: ArrayLike,
    gyr: ArrayLike | None = None,
    *,
    rate_hz: float,
    limits: StillLimits | None = None,
    min_separation_rad: float = np.radians(5.0),
) -> list[StillPose]:
    """Distinct still poses of a recording (see the module docstring).

    Parameters
    ----------
    acc : array (N, 3)
        Specific force, m/s².
    gyr : array (N, 3), optional
        Angular rate, rad/s (without it stillness is judged from the accelerometer alone).
    rate_hz : float
        Sample rate, Hz.
    limits : StillLimits, optional
        Thresholds of the still detection.
    min_separation_rad : float
        Still runs whose mean directions are closer than this angle (rad; default 5°) are one
        pose revisited and are averaged (averaging truly different directions would shorten
        the mean and bias the fit, so keep it small).
    """
    return _detect_poses(acc, gyr, rate_hz, limits, min_separation_rad)[0]


def _detect_poses(acc, gyr, rate_hz, limits, min_separation_rad) -> tuple[list[StillPose], int]:
    """:func:`detect_still_poses` and the number of spike rows left out of the poses."""
    a = as_samples(acc, "acc")
    check_acc_units(a)
    rate = check_rate(rate_hz)
    if gyr is None:
        g = np.zeros_like(a)
    else:
        g = as_samples(gyr, "gyr", a.shape[0])
    mask, rejected = detect_still_rows(g, a, rate, limits)
    poses: list[StillPose] = []
    cos_sep = np.cos(min_separation_rad)
    for start, stop in runs(mask):
        mean = a[start:stop].mean(axis=0)
        n = stop - start
        for i, p in enumerate(poses):
            u, v = mean / np.linalg.norm(mean), p.mean_acc_m_s2 / np.linalg.norm(p.mean_acc_m_s2)
            if u @ v > cos_sep:
                total = p.n_samples + n
                merged = (p.mean_acc_m_s2 * p.n_samples + mean * n) / total
                poses[i] = StillPose(merged, total, (*p.runs, (start, stop)))
                break
        else:
            poses.append(StillPose(mean, n, ((start, stop),)))
    return poses, rejected


def _residual(p, means, model, g):
    b = p[:3]
    m = np.diag(p[3:]) if model == "diagonal" else upper_to_symmetric(p[3:])
    return np.linalg.norm((means - b) @ m.T, axis=1) - g


def _solve(means, model, g):
    p0 = np.concatenate(
        [np.zeros(3), np.ones(3) if model == "diagonal" else np.eye(3)[np.triu_indices(3)]]
    )
    # Scale the problem to g = 1 so the Jacobian's columns are comparable.
    res = optimize.least_squares(
        _residual,
        p0 * np.r_[np.full(3, 1.0 / g), np.ones(p0.size - 3)],
        args=(means / g, model, 1.0),
        method="lm" if means.shape[0] >= p0.size else "trf",
        xtol=1e-14,
        ftol=1e-14,
    )
    sv = np.linalg.svd(res.jac, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv.size and sv[-1] > 0 else float("inf")
    if means.shape[0] < p0.size:
        cond = float("inf")
    p = res.x.copy()
    p[:3] *= g
    m = np.diag(p[3:]) if model == "diagonal" else upper_to_symmetric(p[3:])
    return p[:3], m, cond


def fit_accelerometer_poses(
    means: ArrayLike,
    *,
    model: str = "auto",
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
    poses: tuple[StillPose, ...] = (),
) -> AccelCalibration:
    """Fit offset and matrix to still means (K, 3) m/s² (see the module docstring).

    Raises
    ------
    UnfitCaptureError
        Fewer poses than the model's parameters, or poses that do not determine them (e.g.
        all with the same axis down).
    """
    mu = as_samples(means, "means")
    check_acc_units(mu, "the still poses' mean acc")
    if model not in ACCEL_MODELS:
        raise ValueError(f"unknown accelerometer model {model!r}; expected one of {ACCEL_MODELS}")
    g = float(gravity_m_s2)
    if not (np.isfinite(g) and g > 0):
        raise ValueError(f"gravity_m_s2 must be positive; got {gravity_m_s2!r}")
    chosen = model
    if model == "auto":
        chosen = "full" if mu.shape[0] >= N_PARAMS["full"] else "diagonal"
    offset, matrix, cond = _solve(mu, chosen, g)
    if model == "auto" and chosen == "full" and not cond <= MAX_CONDITION:
        chosen = "diagonal"
        offset, matrix, cond = _solve(mu, chosen, g)
    report = _report(mu, offset, matrix, cond, chosen, g)
    if mu.shape[0] < N_PARAMS[chosen] or not cond <= MAX_CONDITION:
        raise UnfitCaptureError(report)
    if not report.fit_ok:
        warnings.warn(f"{report.verdict} {' '.join(report.advice)}", CaptureWarning, stacklevel=2)
    return AccelCalibration(offset, matrix, chosen, tuple(poses), report)


def fit_accelerometer(
    acc: ArrayLike,
    gyr: ArrayLike | None = None,
    *,
    rate_hz: float,
    model: str = "auto",
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
    limits: StillLimits | None = None,
    min_separation_rad: float = np.radians(5.0),
) -> AccelCalibration:
    """Six-position (or any-orientation) calibration of a recording of still poses.

    Detects the poses (:func:`detect_still_poses`) and fits them
    (:func:`fit_accelerometer_poses`). Parameters as there; ``acc`` (N, 3) m/s², ``gyr``
    (N, 3) rad/s, ``rate_hz`` Hz.
    """
    poses, rejected = _detect_poses(acc, gyr, rate_hz, limits, min_separation_rad)
    if not poses:
        report = QualityReport(
            "accel",
            model,
            False,
            "No still pose was found.",
            (
                "hold the device still in each of six positions (each axis up, then down), "
                "a few seconds each",
            ),
            {"n_poses": 0.0},
        )
        raise UnfitCaptureError(report)
    means = np.array([p.mean_acc_m_s2 for p in poses])
    cal = fit_accelerometer_poses(means, model=model, gravity_m_s2=gravity_m_s2, poses=tuple(poses))
    assert cal.report is not None  # a fit always reports
    cal.report.metrics["n_rejected_rows"] = float(rejected)
    return cal


def _missing_orientations(means: NDArray[np.float64]) -> list[str]:
    """Signed axes ("+X", "-Z") never within 45° of gravity ("up" = reading +g)."""
    u = means / np.linalg.norm(means, axis=1, keepdims=True)
    missing = []
    for k, axis in enumerate(AXES):
        if not np.any(u[:, k] > np.cos(np.radians(45.0))):
            missing.append(f"+{axis}")
        if not np.any(u[:, k] < -np.cos(np.radians(45.0))):
            missing.append(f"-{axis}")
    return missing


def _report(mu, offset, matrix, cond, model, g) -> QualityReport:
    k = mu.shape[0]
    cal_norm = np.linalg.norm((mu - offset) @ matrix.T, axis=1)
    resid = cal_norm - g
    metrics = {
        "n_poses": float(k),
        "n_params": float(N_PARAMS[model]),
        "residual_rms_m_s2": float(np.sqrt(np.mean(resid**2))),
        "residual_max_m_s2": float(np.max(np.abs(resid))),
        "norm_std_percent_before": float(
            100 * np.std(np.linalg.norm(mu, axis=1)) / np.mean(np.linalg.norm(mu, axis=1))
        ),
        "norm_std_percent": float(100 * np.std(cal_norm) / np.mean(cal_norm)),
        "condition_number": float(cond),
    }
    advice = []
    missing = _missing_orientations(mu)
    if k < N_PARAMS[model]:
        advice.append(
            f"{k} distinct still poses, the {model} model needs at least {N_PARAMS[model]}"
        )
    if missing:
        advice.append(
            "add still poses with these sensor axes pointing up (reading +g): " + ", ".join(missing)
        )
    elif not cond <= MAX_CONDITION:
        advice.append(f"the poses do not determine the fit (condition number {cond:.3g})")
    if metrics["residual_rms_m_s2"] > MAX_RESIDUAL_M_S2:
        advice.append(
            f"residual {metrics['residual_rms_m_s2']:.3f} m/s² RMS: hold each pose perfectly "
            "still, on a firm surface"
        )
    determined = k >= N_PARAMS[model] and cond <= MAX_CONDITION
    ok = determined and metrics["residual_rms_m_s2"] <= MAX_RESIDUAL_M_S2
    if ok:  # missing orientations do not spoil a well-conditioned fit
        verdict = (
            f"Good fit ({model}): {k} poses, residual {metrics['residual_rms_m_s2']:.4f} m/s² RMS."
        )
        return QualityReport("accel", model, True, verdict, (), metrics)
    if determined:
        verdict = "The calibration is doubtful."
    else:
        verdict = "The poses cannot determine the calibration."
    return QualityReport("accel", model, False, verdict, tuple(advice), metrics)
