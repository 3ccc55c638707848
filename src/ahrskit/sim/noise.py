r"""Coloured sensor noises with a known Allan deviation: bias instability and rate random walk.

**Bias instability** (flicker noise, flat Allan deviation) is approximated by a sum of
independent first-order Gauss-Markov processes with log-spaced correlation times
:math:`T_j` (``correlation_s``), each of stationary variance :math:`s^2`:

.. math:: b_{j,k} = φ_j b_{j,k-1} + s\sqrt{1-φ_j^2}\,w_{j,k}, \qquad φ_j = e^{-Δt/T_j}

(exact discretisation; the initial state is drawn from the stationary law). One process has
the Allan variance (continuous averages; Tehrani 1983)

.. math:: σ_j^2(τ) = \frac{2 s^2 T_j}{τ}\left[1 - \frac{T_j}{2τ}
          \left(3 - 4e^{-τ/T_j} + e^{-2τ/T_j}\right)\right],

the sum has the sum of them (:func:`bias_instability_avar`), and :math:`s` is set so that its
geometric mean over :math:`10T_{min} ≤ τ ≤ T_{max}/10` is the IEEE 952 flicker floor

.. math:: σ^2(τ) = \frac{2 \ln 2}{π} B^2 \quad (σ ≈ 0.664\,B)

of the bias instability coefficient :math:`B`. The default correlation times run from 2
samples to 10⁵ s, 3 per decade (:func:`flicker_correlation_s`); σ is then within −4 %/+1 %
of the floor for :math:`10T_{min} ≤ τ ≤ T_{max}/10` (``tests/test_noise_sim.py``) and falls
below it outside (the process is a random walk below its shortest correlation time and white
beyond its longest).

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
    """Default correlation times, s: 3 per decade from 2 samples to 10⁵ s."""
    lo = math.ceil(3.0 * math.log10(2.0 / rate_hz) - 1e-9) / 3.0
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


def _gauss_markov_avar(taus: NDArray[np.float64], corr_s: float) -> NDArray[np.float64]:
    """Allan variance of one Gauss-Markov process of unit variance and correlation ``corr_s``."""
    a = taus / corr_s
    return 2.0 * corr_s / taus * (1.0 - (3.0 - 4.0 * np.exp(-a) + np.exp(-2.0 * a)) / (2.0 * a))


def _unit_flicker_avar(taus: NDArray[np.float64], correlation_s) -> NDArray[np.float64]:
    return sum(_gauss_markov_avar(taus, t) for t in correlation_s)


def _process_variance(coefficient: float, correlation_s) -> float:
    """Stationary variance s² of each process giving the floor (2 ln2/π) B²."""
    t = np.asarray(correlation_s, dtype=np.float64)
    band = np.geomspace(10.0 * t.min(), t.max() / 10.0, 64)
    geo_mean = math.exp(float(np.mean(np.log(_unit_flicker_avar(band, t)))))
    return FLICKER_FLOOR**2 * coefficient**2 / geo_mean


def _check_correlation(correlation_s, rate_hz: float) -> NDArray[np.float64]:
    if correlation_s is None:
        return flicker_correlation_s(rate_hz)
    t = np.asarray(correlation_s, dtype=np.float64).reshape(-1)
    if t.size < 2 or not np.all(np.isfinite(t)) or t.min() < 2.0 / rate_hz:
        raise ValueError(
            "correlation_s must hold at least 2 correlation times of ≥ 2 sample intervals "
            f"({2.0 / rate_hz:g} s); got {correlation_s!r}"
        )
    return np.sort(t)


def bias_instability_avar(
    taus_s: ArrayLike, coefficient: float, rate_hz: float, correlation_s=None
) -> NDArray[np.float64]:
    """Allan variance of :func:`bias_instability`'s process at ``taus_s`` (unit²).

    ``coefficient`` is B (rad/s or m/s²); ``rate_hz`` and ``correlation_s`` as given to
    :func:`bias_instability`. Continuous-time averages: exact for τ ≫ 1/f_s.
    """
    taus = np.asarray(taus_s, dtype=np.float64)
    t = _check_correlation(correlation_s, rate_hz)
    return _process_variance(coefficient, t) * _unit_flicker_avar(taus, t)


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
    t = _check_correlation(correlation_s, rate_hz)
    s = math.sqrt(_process_variance(coefficient, t))
    out = np.zeros((n, axes))
    for corr in t:
        phi = math.exp(-1.0 / (rate_hz * corr))
        x0 = s * rng.standard_normal(axes)
        drive = s * math.sqrt(1.0 - phi * phi) * rng.standard_normal((n, axes))
        out += _gauss_markov(drive, phi, x0)
    return out


def random_walk(
    n: int, rate_hz: float, density: float, rng: np.random.Generator, *, axes: int = 3
) -> NDArray[np.float64]:
    """Random walk (n, axes) from 0 of density ``density`` (unit/√s): Allan variance K²τ/3."""
    steps = rng.standard_normal((n, axes)) * density / math.sqrt(rate_hz)
    steps[0] = 0.0
    return np.cumsum(steps, axis=0)
