r"""Robust ellipsoid fitting: the mathematics shared by the magnetometer and accelerometer fits.

The model: samples :math:`m_k` (N, 3) lie near an ellipsoid

.. math:: \lVert S\,(m_k - h) \rVert = 1,

with centre :math:`h` (3,) and a symmetric positive-definite matrix :math:`S` (3, 3). An ellipsoid
fixes only :math:`W = S^\top S`; every :math:`R\,S` with :math:`R` a rotation maps it onto the same
unit sphere. We choose the **symmetric square root** :math:`S = W^{1/2}` (eigen-decomposition
:math:`W = V \Lambda V^\top`, :math:`S = V \Lambda^{1/2} V^\top`): it is unique, it introduces no
rotation of its own, and when the true distortion :math:`D` (:math:`m = D\,u + h`) is symmetric
it is exactly :math:`D^{-1}`. For a general :math:`D` the calibrated vector is
:math:`S\,(m - h) = U^\top u`, where :math:`D^{-1} = U P` is the polar decomposition
(:math:`U` orthogonal, :math:`P = S` symmetric): the rotation :math:`U^\top` is what the
model cannot see.

Steps of :func:`fit_ellipsoid`:

1. Li & Griffiths (2004) constrained algebraic fit of the quadric
   :math:`a x^2 + b y^2 + c z^2 + 2 f y z + 2 g x z + 2 h x y + 2 p x + 2 q y + 2 r z + d = 0`
   under :math:`4J - I^2 = 1` (:math:`I = a+b+c`, :math:`J = ab+bc+ca-f^2-g^2-h^2`), which
   guarantees an ellipsoid; solved as a generalised eigenproblem on normalised data.
2. Robustness by iterative trimming: the residual :math:`e_k = \lVert S(m_k-h)\rVert - 1` of
   every sample; samples beyond ``trim_sigma`` robust standard deviations (1.4826 × MAD) are
   dropped and the fit repeated until the inlier set no longer changes.
3. Refinement: nonlinear least squares (:func:`scipy.optimize.least_squares`) of the same
   residual :math:`e_k` over :math:`(h, S)` on the inliers. :math:`e_k` is the relative error of
   the calibrated norm, close to the geometric distance for a mild distortion.

Reference: Q. Li, J. G. Griffiths, "Least squares ellipsoid specific fitting", Proc. Geometric
Modeling and Processing, 2004, pp. 335–340.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import optimize

__all__ = [
    "EllipsoidFit",
    "fit_ellipsoid",
    "initial_inliers",
    "jacobian_stats",
    "li_griffiths",
    "robust_sigma",
    "symmetric_sqrt",
    "upper_to_symmetric",
]

#: Below this many samples an ellipsoid (9 parameters) is not determined.
MIN_SAMPLES = 10
#: Noise floor of the trimming threshold (relative norm error): never trim inside ±0.5 %.
TRIM_FLOOR = 0.005
#: Thinning grid: cells of (typical radius / CELLS_PER_RADIUS) per side.
CELLS_PER_RADIUS = 25


def thin_mask(x: NDArray[np.float64], max_per_cell: int) -> NDArray[np.bool_]:
    """Keep at most ``max_per_cell`` samples (the first ones) per cell of a cubic grid.

    A capture that rests in one pose for a long time piles thousands of equal samples in one
    spot; unthinned, they dominate the least squares and shrink the robust residual scale until
    the trimming discards the moving samples. The grid's cells are 1/25 of the radius the
    samples span (half the 2.5–97.5 percentile range, averaged over the axes): about 4 % of
    the field for a full tumble.
    """
    lo, hi = np.percentile(x, [2.5, 97.5], axis=0)  # a radius no rest cluster can shrink
    size = float(np.mean(hi - lo)) / 2.0 / CELLS_PER_RADIUS
    if not size > 0:
        return np.ones(x.shape[0], bool)
    keys = np.floor((x - lo) / size).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    sorted_keys = inverse[order]
    starts = np.flatnonzero(np.r_[True, np.diff(sorted_keys) != 0])
    first = np.repeat(starts, np.diff(np.r_[starts, sorted_keys.size]))
    keep = np.zeros(x.shape[0], bool)
    keep[order] = (np.arange(sorted_keys.size) - first) < max_per_cell
    return keep


@dataclass(frozen=True)
class EllipsoidFit:
    """Result of :func:`fit_ellipsoid` (unit-sphere normalisation: ``|S (m − h)| ≈ 1``).

    Attributes
    ----------
    center : ndarray (3,)
        :math:`h`, in the units of the data.
    matrix : ndarray (3, 3)
        :math:`S`, symmetric positive definite, in 1/(units of the data).
    inliers : ndarray (N,) bool
        Samples kept by the trimming.
    residual : ndarray (N,)
        :math:`\\lVert S(m_k - h)\\rVert - 1` for every sample (dimensionless).
    condition_number : float
        Condition number of the refinement's Jacobian (9 columns, normalised data): large
        values (≳ 1e3) mean the samples do not determine all nine parameters (e.g. one plane).
    center_std : ndarray (3,)
        Standard error of :attr:`center` (units of the data) from the Jacobian and the residual
        scatter of the inliers (:math:`\\sigma^2 (J^\\top J)^{-1}`).
    """

    center: NDArray[np.float64]
    matrix: NDArray[np.float64]
    inliers: NDArray[np.bool_]
    residual: NDArray[np.float64]
    condition_number: float
    center_std: NDArray[np.float64]


def symmetric_sqrt(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Symmetric square root of a symmetric positive-definite matrix (3, 3)."""
    vals, vecs = np.linalg.eigh(0.5 * (w + w.T))
    if vals[0] <= 0:
        raise ValueError("matrix is not positive definite; the quadric is not an ellipsoid")
    return (vecs * np.sqrt(vals)) @ vecs.T


def upper_to_symmetric(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Symmetric (3, 3) matrix from its upper triangle ``[s00, s01, s02, s11, s12, s22]``."""
    return np.array(
        [
            [p[0], p[1], p[2]],
            [p[1], p[3], p[4]],
            [p[2], p[4], p[5]],
        ]
    )


def _design(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Li–Griffiths design matrix (10, N) of normalised samples (N, 3)."""
    px, py, pz = x.T
    return np.stack(
        [
            px * px,
            py * py,
            pz * pz,
            2 * py * pz,
            2 * px * pz,
            2 * px * py,
            2 * px,
            2 * py,
            2 * pz,
            np.ones_like(px),
        ]
    )


_C1 = np.zeros((6, 6))
_C1[:3, :3] = np.array([[-1.0, 1.0, 1.0], [1.0, -1.0, 1.0], [1.0, 1.0, -1.0]])
_C1[3:, 3:] = -4.0 * np.eye(3)


def li_griffiths(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Constrained algebraic ellipsoid fit (Li & Griffiths 2004, :math:`k = 4`).

    Parameters
    ----------
    x : ndarray (N, 3)
        Samples, preferably centred and scaled to about unit size (N ≥ 10).

    Returns
    -------
    center : ndarray (3,)
    w : ndarray (3, 3)
        Symmetric positive definite, such that :math:`(x-c)^\top W (x-c) = 1` on the ellipsoid.

    Raises
    ------
    ValueError
        When the samples admit no ellipsoid (degenerate or too few).
    """
    if x.shape[0] < MIN_SAMPLES:
        raise ValueError(f"an ellipsoid fit needs at least {MIN_SAMPLES} samples; got {x.shape[0]}")
    d = _design(x)
    s = d @ d.T
    s11, s12, s22 = s[:6, :6], s[:6, 6:], s[6:, 6:]
    try:
        s22_inv_s21 = np.linalg.solve(s22, s12.T)
    except np.linalg.LinAlgError:
        raise ValueError("the samples are degenerate (all in one point or line)") from None
    m = np.linalg.solve(_C1, s11 - s12 @ s22_inv_s21)
    vals, vecs = np.linalg.eig(m)
    vals, vecs = np.real(vals), np.real(vecs)
    # The solution satisfies the constraint v^T C1 v = 4J - I^2 > 0; its eigenvalue is the
    # (non-negative) residual, zero for exact data, so pick by the constraint, not the sign.
    constraint = np.einsum("ik,ij,jk->k", vecs, _C1, vecs)
    candidates = np.flatnonzero(constraint > 0)
    if candidates.size == 0:
        raise ValueError("no ellipsoid fits these samples")
    k = int(candidates[np.argmax(vals[candidates])])
    v1 = vecs[:, k]
    v2 = -s22_inv_s21 @ v1
    a, b, c, f, g, h = v1
    quad = np.array([[a, h, g], [h, b, f], [g, f, c]])
    lin = v2[:3]
    const = v2[3]
    try:
        center = -np.linalg.solve(quad, lin)
    except np.linalg.LinAlgError:
        raise ValueError("the fitted quadric has no centre (not an ellipsoid)") from None
    level = center @ quad @ center - const
    w = quad / level
    if np.linalg.eigvalsh(0.5 * (w + w.T))[0] <= 0:
        w = -w
    if np.linalg.eigvalsh(0.5 * (w + w.T))[0] <= 0:
        raise ValueError("the fitted quadric is not an ellipsoid")
    return center, 0.5 * (w + w.T)


def _unit_residual(x: NDArray[np.float64], center, matrix) -> NDArray[np.float64]:
    return np.linalg.norm((x - center) @ matrix.T, axis=1) - 1.0


def robust_sigma(e: NDArray[np.float64]) -> float:
    return float(1.4826 * np.median(np.abs(e - np.median(e))))


def initial_inliers(x: NDArray[np.float64], trim_sigma: float) -> NDArray[np.bool_]:
    """Drop wild samples by their distance from the median before any fit."""
    r = np.linalg.norm(x - np.median(x, axis=0), axis=1)
    scale = np.median(r)
    e = r / scale - 1.0
    # Loose: the distortion itself makes |x - median| vary by tens of %.
    return np.abs(e - np.median(e)) <= max(2.0 * trim_sigma * robust_sigma(e), 0.5)


def _algebraic_trimmed(x, trim_sigma: float, max_iter: int):
    inliers = initial_inliers(x, trim_sigma)
    center = matrix = None
    for _ in range(max_iter):
        center, w = li_griffiths(x[inliers])
        matrix = symmetric_sqrt(w)
        e = _unit_residual(x, center, matrix)
        threshold = max(trim_sigma * robust_sigma(e[inliers]), TRIM_FLOOR)
        new = np.abs(e) <= threshold
        if new.sum() < MIN_SAMPLES:
            break
        if np.array_equal(new, inliers):
            break
        inliers = new
    return center, matrix, inliers


def jacobian_stats(jac, residual) -> tuple[float, NDArray[np.float64]]:
    """Condition number of ``jac`` and the standard errors of its first three parameters."""
    _, sv, vt = np.linalg.svd(jac, full_matrices=False)
    if not sv[-1] > 0:
        return float("inf"), np.full(3, np.inf)
    dof = max(jac.shape[0] - jac.shape[1], 1)
    sigma2 = float(residual @ residual) / dof
    cov = (vt.T / sv**2) @ vt * sigma2
    return float(sv[0] / sv[-1]), np.sqrt(np.diag(cov)[:3])


def _refine(x, center, matrix):
    tri = np.triu_indices(3)

    rows, cols = tri

    def residual(p):
        return _unit_residual(x, p[:3], upper_to_symmetric(p[3:]))

    def jacobian(p):
        s = upper_to_symmetric(p[3:])
        y = x - p[:3]
        z = y @ s.T
        unit = z / np.linalg.norm(z, axis=1, keepdims=True)
        d_center = -unit @ s  # d|S y|/dh = -(z/|z|)^T S
        d_matrix = unit[:, rows] * y[:, cols] + unit[:, cols] * y[:, rows] * (rows != cols)
        return np.hstack([d_center, d_matrix])

    p0 = np.concatenate([center, matrix[tri]])
    res = optimize.least_squares(
        residual, p0, jac=jacobian, method="lm", xtol=1e-12, ftol=1e-12, max_nfev=200
    )
    cond, center_std = jacobian_stats(res.jac, res.fun)
    return res.x[:3], upper_to_symmetric(res.x[3:]), cond, center_std


def fit_ellipsoid(
    samples: NDArray[np.float64],
    *,
    trim_sigma: float = 3.5,
    max_iter: int = 20,
    max_per_cell: int = 3,
) -> EllipsoidFit:
    """Fit ``|S (m − h)| = 1`` robustly to samples (N, 3); see the module docstring.

    Parameters
    ----------
    samples : ndarray (N, 3)
        Points on (or near) an ellipsoid, any unit.
    trim_sigma : float
        Samples whose residual exceeds this many robust standard deviations are outliers.
    max_iter : int
        Maximum number of trim-and-refit rounds.
    max_per_cell : int
        The fit uses at most this many samples per small cell of space (:func:`thin_mask`), so
        that long rests in one pose do not outweigh the motion; the residuals, inliers and
        reports cover all samples.

    Raises
    ------
    ValueError
        Too few samples, or samples that admit no ellipsoid.
    """
    x_all = np.asarray(samples, dtype=np.float64)
    x = x_all[thin_mask(x_all, max_per_cell)]
    if x.shape[0] < MIN_SAMPLES:
        raise ValueError(f"an ellipsoid fit needs at least {MIN_SAMPLES} samples; got {x.shape[0]}")
    offset = np.median(x, axis=0)
    scale = float(np.median(np.linalg.norm(x - offset, axis=1)))
    if not scale > 0:
        raise ValueError("the samples are all (nearly) equal; nothing to fit")
    xn = (x - offset) / scale
    center, matrix, inliers = _algebraic_trimmed(xn, trim_sigma, max_iter)
    for _ in range(3):
        center, matrix, cond, center_std = _refine(xn[inliers], center, matrix)
        matrix = symmetric_sqrt(matrix @ matrix)  # keep it symmetric positive definite
        e = _unit_residual(xn, center, matrix)
        threshold = max(trim_sigma * robust_sigma(e[inliers]), TRIM_FLOOR)
        new = np.abs(e) <= threshold
        if np.array_equal(new, inliers) or new.sum() < MIN_SAMPLES:
            break
        inliers = new
    threshold = max(
        trim_sigma * robust_sigma(_unit_residual(xn[inliers], center, matrix)), TRIM_FLOOR
    )
    e = _unit_residual((x_all - offset) / scale, center, matrix)
    return EllipsoidFit(
        center=center * scale + offset,
        matrix=matrix / scale,
        inliers=np.abs(e) <= threshold,
        residual=e,
        condition_number=cond,
        center_std=center_std * scale,
    )
