r"""Coloured sensor noises with a known Allan deviation: bias instability and rate random walk.

**Bias instability** (flicker noise, flat Allan deviation) is approximated by a sum of
independent first-order Gauss-Markov (AR(1)) processes with log-spaced correlation times
:math:`T_j` (``correlation_s``, default 3 per decade from half a sample to 10⁵ s), each of
stationary variance :math:`s_j^2`:

.. math:: b_{j,k} = φ_j b_{j,k-1} + s_j\sqrt{1-φ_j^2}\,w_{j,k}, \qquad φ_j = e^{-Δt/T_j}

(the initial state is drawn from the stationary law). The Allan variance of one unit AR(1)
process at :math:`m` samples is exactly

.. math:: A_j(m) = \frac{1}{m^2}\left[m + \frac{2φ(m(1-φ) - 1 + φ^m)}{(1-φ)^2}
          - \frac{φ(1-φ^m)^2}{(1-φ)^2}\right]

and the variances :math:`s_j^2 ≥ 0` are chosen by non-negative least squares so that
:math:`\sum_j s_j^2 A_j(m)` equals the IEEE 952 flicker floor

.. math:: σ^2(τ) = \frac{2 \ln 2}{π} B^2 \quad (σ ≈ 0.664\,B)

of the bias instability coefficient :math:`B` for :math:`1 ≤ m ≤ f_s T_{max}/10`. With
the defaults σ is within ±1 % of the floor over that band (``tests/test_noise_sim.py``)
and falls below it beyond (the process is white beyond its longest correlation time).
:func:`bias_instability_avar` gives the exact Allan variance of the simulated process.

**Rate random walk** of density :math:`K` (unit/√s): :math:`β_k = β_{k-1} + K\sqrt{Δt}\,w_k`,
Allan variance :math:`K^2 τ / 3`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit._jit import njit

__all__ = [
    "FLICKER_FLOOR",
    "FLICKER_MAX_CORRELATION_S",
    "bias_instability",
    "bias_instability_avar",
    "flicker_correlation_s",
    "random_walk",
]

#: Longest default correlation time of the processes approximating flicker noise, s.
FLICKER_MAX_CORRELATION_S = 1e5
#: Allan deviation of flicker noise over its coefficient B: √(2 ln 2 / π) ≈ 0.664.
FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)


def flicker_correlation_s(rate_hz: float) -> NDArray[np.float64]:
    """Default correlation times, s: 3 per decade from half a sample to 10⁵ s."""
    lo = math.ceil(3.0 * math.log10(0.5 / rate_hz) - 1e-9) / 3.0
    return 10.0 ** np.arange(lo, math.log10(FLICKER_MAX_CORRELATION_S) + 1e-9, 1.0 / 3.0)


@njit
def _gauss_markov(drive: NDArray[np.float64], phi: float, x0: NDArray[np.float64]):
    """x[0] = x0, x[k] = φ x[k−1] + drive[k], per column of ``drive`` (n, axes)."""
    out = np.empty_like(drive)
    out[0] = x0
    for k in range(1, drive.shape[0]):
        for c in range(drive.shape[1]):
            out[k, c] = phi * out[k - 1, c] + drive[k, c]
    return out


def _ar1_avar(factors: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Allan variance (len(factors), len(phi)) of unit-variance AR(1) processes, exact."""
    m = np.asarray(factors, dtype=np.float64)[:, None]
    p = np.asarray(phi, dtype=np.float64)[None, :]
    q = 1.0 - p
    var_mean = m + 2.0 * p * (m * q - 1.0 + p**m) / q**2
    cov_next = p * (1.0 - p**m) ** 2 / q**2
    return (var_mean - cov_next) / m**2


def _check_correlation(correlation_s, rate_hz: float) -> NDArray[np.float64]:
    if correlation_s is None:
        return flicker_correlation_s(rate_hz)
    t = np.asarray(correlation_s, dtype=np.float64).reshape(-1)
    if t.size < 2 or not np.all(np.isfinite(t) & (t > 0)):
        raise ValueError(f"correlation_s must hold at least 2 positive times, s; got {t!r}")
    return np.sort(t)


def _flicker_design(rate_hz: float, correlation_s) -> tuple[NDArray, NDArray]:
    """φ_j and the variances s_j² giving the floor (2 ln2/π) per unit B² (module docstring)."""
    from scipy.optimize import nnls

    t = _check_correlation(correlation_s, rate_hz)
    phi = np.exp(-1.0 / (rate_hz * t))
    top = max(t.max() * rate_hz / 10.0, 2.0)
    grid = np.unique(np.round(np.geomspace(1.0, top, 300))).astype(np.float64, copy=False)
    weights, _ = nnls(_ar1_avar(grid, phi), np.ones(grid.size), maxiter=10 * t.size)
    return phi, weights * FLICKER_FLOOR**2


def bias_instability_avar(
    taus_s: ArrayLike, coefficient: float, rate_hz: float, correlation_s=None
) -> NDArray[np.float64]:
    """Exact Allan variance of :func:`bias_instability`'s process at ``taus_s`` (unit²).

    ``coefficient`` is B (rad/s or m/s²); ``rate_hz`` and ``correlation_s`` as given to
    :func:`bias_instability`; τ is rounded to whole samples.
    """
    phi, var = _flicker_design(rate_hz, correlation_s)
    factors = np.maximum(np.round(np.asarray(taus_s, dtype=np.float64) * rate_hz), 1.0)
    return coefficient**2 * (_ar1_avar(factors.reshape(-1), phi) @ var).reshape(factors.shape)


def bias_instability(
    n: int,
    rate_hz: float,
    coefficient: float,
    rng: np.random.Generator,
    *,
    axes: int = 3,
    correlation_s=None,
) -> NDArray[np.float64]:
    """Flicker-like bias (n, axes) of instability coefficient ``coefficient`` (B, signal unit).

    ``correlation_s``: the processes' correlation times, s (default
    :func:`flicker_correlation_s`). Draws, per process in order of increasing correlation
    time, its initial state (axes,) then its driving noise (n, axes).
    """
    phis, variances = _flicker_design(rate_hz, correlation_s)
    out = np.zeros((n, axes))
    for phi, var in zip(phis, variances, strict=True):
        s = coefficient * math.sqrt(var)
        x0 = s * rng.standard_normal(axes)
        drive = s * math.sqrt(1.0 - phi * phi) * rng.standard_normal((n, axes))
        out += _gauss_markov(drive, float(phi), x0)
    return out


def random_walk(
    n: int, rate_hz: float, density: float, rng: np.random.Generator, *, axes: int = 3
) -> NDArray[np.float64]:
    """Random walk (n, axes) from 0 of density ``density`` (unit/√s): Allan variance K²τ/3."""
    steps = rng.standard_normal((n, axes)) * density / math.sqrt(rate_hz)
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)
