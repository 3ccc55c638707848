r"""Robust axis-aligned ellipsoid fit ``|diag(s) (m − h)| = 1``: the magnetometer's default.

Six parameters (centre :math:`h`, scales :math:`s`) with the residual, trimming and
conditioning of :func:`ahrskit.calibration.ellipsoid.fit_ellipsoid`; started from a linear
algebraic fit (or min/max) and refined by bounded least squares.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

from ahrskit.calibration.ellipsoid import (
    TRIM_FLOOR,
    EllipsoidFit,
    initial_inliers,
    jacobian_stats,
    robust_sigma,
    thin_mask,
)

__all__ = ["fit_axis_aligned"]


def fit_axis_aligned(
    samples: NDArray[np.float64],
    *,
    trim_sigma: float = 3.5,
    max_iter: int = 5,
    max_per_cell: int = 3,
) -> EllipsoidFit:
    r"""Fit an axis-aligned ellipsoid ``|diag(s) (m − h)| = 1`` (6 parameters), robustly.

    Starts from the min/max centre and half-ranges and minimises the same residual as
    :func:`fit_ellipsoid` with a diagonal matrix, trimming outliers. Unlike min/max it does not
    need each axis to have pointed along the field: two full turns in two planes (the paper's
    Z and Y rotations) determine it. ``max_per_cell`` as in :func:`fit_ellipsoid`.
    """
    x_all = np.asarray(samples, dtype=np.float64)
    x = x_all[thin_mask(x_all, max_per_cell)]
    if x.shape[0] < 6:
        raise ValueError(f"an axis-aligned fit needs at least 6 samples; got {x.shape[0]}")
    offset = np.median(x, axis=0)
    unit = float(np.median(np.linalg.norm(x - offset, axis=1)))
    if not unit > 0:
        raise ValueError("the samples are all (nearly) equal; nothing to fit")
    xn = (x - offset) / unit
    inliers = initial_inliers(xn, trim_sigma)
    center, scale = _axis_aligned_start(xn[inliers])
    # Bounds keep the solver out of the degenerate valley (a scale -> 0 with its centre -> ∞,
    # a cylinder) that a capture short of one axis opens: ±3 radii, scales ×/÷ 5 of the start.
    bounds = (
        np.concatenate([center - 3.0 / scale, scale / 5.0]),
        np.concatenate([center + 3.0 / scale, scale * 5.0]),
    )
    cond, center_std = float("inf"), np.full(3, np.inf)
    for _ in range(max_iter):
        center, scale, cond, center_std = _axis_aligned_refine(xn[inliers], center, scale, bounds)
        if not cond < 1e6:
            break  # undetermined: the report will say so; trimming cannot help
        e = np.linalg.norm((xn - center) * scale, axis=1) - 1.0
        new = np.abs(e) <= max(trim_sigma * robust_sigma(e[inliers]), TRIM_FLOOR)
        if np.array_equal(new, inliers) or new.sum() < 6:
            break
        inliers = new
    e_fit = np.linalg.norm((xn[inliers] - center) * scale, axis=1) - 1.0
    threshold = max(trim_sigma * robust_sigma(e_fit), TRIM_FLOOR)
    e = np.linalg.norm(((x_all - offset) / unit - center) * scale, axis=1) - 1.0
    return EllipsoidFit(
        center * unit + offset,
        np.diag(scale / unit),
        np.abs(e) <= threshold,
        e,
        cond,
        center_std * unit,
    )


def _axis_aligned_start(x: NDArray[np.float64]):
    """Linear algebraic fit of ``A x² + B y² + C z² + D x + E y + F z = 1`` (centre, scales);
    the min/max centre and half-ranges when that is not an ellipsoid."""
    design = np.hstack([x * x, x])
    coef, *_ = np.linalg.lstsq(design, np.ones(x.shape[0]), rcond=None)
    quad, lin = coef[:3], coef[3:]
    if np.all(quad > 0):
        center = -lin / (2 * quad)
        level = 1.0 + np.sum(quad * center**2)
        if level > 0:
            return center, np.sqrt(quad / level)
    lo, hi = np.percentile(x, [0.5, 99.5], axis=0)
    if not np.all(hi - lo > 0):
        raise ValueError("an axis was not swept at all (zero range); nothing to fit")
    return 0.5 * (hi + lo), 2.0 / (hi - lo)


def _axis_aligned_refine(x, center, scale, bounds):
    def residual(p):
        return np.linalg.norm((x - p[:3]) * p[3:], axis=1) - 1.0

    def jacobian(p):
        y = x - p[:3]
        z = y * p[3:]
        u = z / np.linalg.norm(z, axis=1, keepdims=True)
        return np.hstack([-u * p[3:], u * y])

    p0 = np.clip(np.concatenate([center, scale]), bounds[0], bounds[1])
    res = optimize.least_squares(
        residual,
        p0,
        jac=jacobian,
        bounds=bounds,
        method="trf",
        x_scale="jac",
        xtol=1e-10,
        ftol=1e-10,
        max_nfev=100,
    )
    center, scale = res.x[:3], res.x[3:]
    # dimensionless columns: centre in units of the radius, scales relative
    jac = res.jac * np.concatenate([np.full(3, 1.0 / np.mean(scale)), scale])[None, :]
    cond, center_std = jacobian_stats(jac, res.fun)
    return center, scale, cond, center_std / np.mean(scale)
