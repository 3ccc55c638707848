r"""Overlapping Allan deviation of rate samples, with chi-squared confidence intervals.

For rate samples :math:`y_k` (rad/s or m/s²) at interval :math:`τ_0 = 1/f_s`, the integrated
signal :math:`x_i = τ_0 \sum_{k<i} y_k` (:math:`i = 0..N`, so :math:`N_x = N + 1` points) gives,
for an averaging time :math:`τ = m τ_0`,

.. math::

    σ^2(τ) = \frac{1}{2 τ^2 (N_x - 2m)} \sum_{i=0}^{N_x - 2m - 1}
             \left(x_{i+2m} - 2 x_{i+m} + x_i\right)^2

(IEEE Std 952-1997 annex C; the estimator of ``allantools.oadev``). One pass over the
cumulative sum for all τ (block by block of samples): linear in :math:`N` for each τ.

Confidence intervals: :math:`\hat σ^2\,ν/σ^2 \sim χ^2_ν`, so the interval at ``confidence``
:math:`c` is :math:`[\hat σ \sqrt{ν/χ^2_{ν,(1+c)/2}},\ \hat σ \sqrt{ν/χ^2_{ν,(1-c)/2}}]`
with :math:`ν` the equivalent degrees of freedom of the overlapping estimator for the noise
dominating at that τ (Howe, Allan & Barnes 1981, the approximations used by IEEE 952 and
allantools' ``edf_simple``), :math:`N_x` points, :math:`m` the averaging factor:

- white rate noise (angle random walk, slope −½):
  :math:`ν = \left(\frac{3(N_x-1)}{2m} - \frac{2(N_x-2)}{N_x}\right)\frac{4m^2}{4m^2+5}`
- flicker rate noise (bias instability, slope 0):
  :math:`ν = \frac{5 N_x^2}{4m(N_x+3m)}` (:math:`m>1`),
  :math:`\frac{2(N_x-2)}{2.3 N_x - 4.9}` (:math:`m=1`)
- random-walk rate noise (rate random walk, slope +½):
  :math:`ν = \frac{N_x-2}{m}\,\frac{(N_x-1)^2 - 3m(N_x-1) + 4m^2}{(N_x-3)^2}`

The dominating noise is read from the local log-log slope of :math:`σ` (nearest of −½, 0, +½),
or given as ``slope``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit._jit import njit
from ahrskit.validation import check_rate

__all__ = ["AllanResult", "allan", "edf", "octave_factors"]


@dataclass(frozen=True)
class AllanResult:
    """Output of :func:`allan`.

    Attributes
    ----------
    taus_s : ndarray (T,)
        Averaging times τ, s.
    factors : ndarray (T,) int
        Averaging factors m = τ f_s.
    adev : ndarray (T,) or (T, k)
        Overlapping Allan deviation, the signal's unit (rad/s, m/s²).
    lo, hi : ndarray like ``adev``
        Lower and upper confidence bounds of ``adev``.
    edf : ndarray like ``adev``
        Equivalent degrees of freedom ν used for the bounds.
    confidence : float
        Two-sided confidence level of ``lo``/``hi`` (0.683 = 1 σ).
    rate_hz : float
        Sample rate, Hz.
    n_samples : int
        Number of rate samples N.
    """

    taus_s: NDArray[np.float64]
    factors: NDArray[np.int64]
    adev: NDArray[np.float64]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]
    edf: NDArray[np.float64]
    confidence: float
    rate_hz: float
    n_samples: int

    @property
    def avar(self) -> NDArray[np.float64]:
        """Allan variance σ², the signal's unit squared."""
        return self.adev**2


def octave_factors(n_samples: int) -> NDArray[np.int64]:
    """Averaging factors 1, 2, 4, … up to the largest valid one, (N_x − 1) // 2 = N // 2."""
    top = int(n_samples) // 2
    if top < 1:
        raise ValueError(f"the Allan deviation needs at least 2 samples; got {n_samples}")
    return 2 ** np.arange(int(np.floor(np.log2(top))) + 1, dtype=np.int64)


def _factors_from_taus(taus: ArrayLike, rate_hz: float, n_samples: int) -> NDArray[np.int64]:
    taus = np.atleast_1d(np.asarray(taus, dtype=np.float64))
    if taus.ndim != 1 or taus.size == 0 or not np.all(np.isfinite(taus)) or np.any(taus <= 0):
        raise ValueError(f"taus must be positive finite averaging times in s; got {taus!r}")
    m = np.unique(np.round(taus * rate_hz).astype(np.int64))
    m = m[(m >= 1) & (m <= n_samples // 2)]
    if m.size == 0:
        raise ValueError(
            f"no τ in taus lies between 1/rate_hz = {1 / rate_hz:g} s and half the "
            f"recording ({n_samples / 2 / rate_hz:g} s)"
        )
    return m


@njit
def _integrate(y: NDArray[np.float64], rate_hz: float) -> NDArray[np.float64]:
    """x (k, N + 1): x[:, 0] = 0, x[:, i + 1] = x[:, i] + (y[i] − ȳ) / f_s (mean removed)."""
    n, k = y.shape
    x = np.zeros((k, n + 1))
    for c in range(k):
        mean = 0.0
        for i in range(n):
            mean += y[i, c]
        mean /= n
        acc = 0.0
        for i in range(n):
            acc += (y[i, c] - mean) / rate_hz
            x[c, i + 1] = acc
    return x


#: Samples per block of :func:`_avar_sums`: the block's stretches of ``x`` at every offset
#: (0, m, 2m for each factor) stay in the core's cache while all factors walk through it.
BLOCK = 2048


@njit(inline="always")
def _chain(row: NDArray[np.float64], m: int, acc: float, lo: int, hi: int) -> float:
    """``acc`` plus Σ_{lo ≤ i < hi} (x[i+2m] − 2 x[i+m] + x[i])², summed in order of i."""
    ahead, middle = row[2 * m :], row[m:]
    for i in range(np.uint64(lo), np.uint64(hi)):  # unsigned: no negative-index wrap test
        d = ahead[i] - 2.0 * middle[i] + row[i]
        acc += d * d
    return acc


@njit(inline="always")
def _chain_to(
    row: NDArray[np.float64],
    factors: NDArray[np.int64],
    acc: NDArray[np.float64],
    j: int,
    lo: int,
    end: int,
    count: NDArray[np.int64],
) -> None:
    """``acc[j]`` continued from i = ``lo`` to the end of the block or of its terms."""
    acc[j] = _chain(row, factors[j], acc[j], lo, max(lo, min(end, count[j])))


@njit
def _chain4(
    row: NDArray[np.float64],
    factors: NDArray[np.int64],
    acc: NDArray[np.float64],
    g: int,
    lo: int,
    hi: int,
) -> None:
    """:func:`_chain` for factors g..g+3 at once (four independent sums in registers)."""
    m0, m1, m2, m3 = factors[g], factors[g + 1], factors[g + 2], factors[g + 3]
    p0, q0, p1, q1 = row[m0:], row[2 * m0 :], row[m1:], row[2 * m1 :]
    p2, q2, p3, q3 = row[m2:], row[2 * m2 :], row[m3:], row[2 * m3 :]
    a0, a1, a2, a3 = acc[g], acc[g + 1], acc[g + 2], acc[g + 3]
    for i in range(np.uint64(lo), np.uint64(hi)):
        x0 = row[i]
        d0 = q0[i] - 2.0 * p0[i] + x0
        d1 = q1[i] - 2.0 * p1[i] + x0
        d2 = q2[i] - 2.0 * p2[i] + x0
        d3 = q3[i] - 2.0 * p3[i] + x0
        a0 += d0 * d0
        a1 += d1 * d1
        a2 += d2 * d2
        a3 += d3 * d3
    acc[g], acc[g + 1], acc[g + 2], acc[g + 3] = a0, a1, a2, a3


@njit
def _avar_sums(
    x: NDArray[np.float64], factors: NDArray[np.int64], block: int = BLOCK
) -> NDArray[np.float64]:
    """Mean of (x[i+2m] − 2 x[i+m] + x[i])² per m (T, k), for each row of ``x`` (k, N_x).

    One pass over ``x`` for all factors: block by block of i, every factor's sum continues
    through the block, four factors at a time. Each sum still adds its terms in order of i,
    so the result does not depend on ``block``.
    """
    k, n = x.shape
    t = factors.size
    count = n - 2 * factors
    out = np.zeros((t, k))
    for c in range(k):
        row = x[c]
        acc = np.zeros(t)
        for start in range(0, count.max(), block):
            end = start + block
            g = 0
            while g + 4 <= t:
                shared = max(start, min(end, count[g : g + 4].min()))
                _chain4(row, factors, acc, g, start, shared)
                for j in range(g, g + 4):  # the group's longer sums finish the block alone
                    _chain_to(row, factors, acc, j, shared, end, count)
                g += 4
            for j in range(g, t):
                _chain_to(row, factors, acc, j, start, end, count)
        for j in range(t):
            out[j, c] = acc[j] / count[j]
    return out


def _sums_in_threads(
    x: NDArray[np.float64], factors: NDArray[np.int64], threads: int
) -> NDArray[np.float64]:
    """:func:`_avar_sums` split over ``threads`` Python threads (the kernel releases the GIL).

    Each job is one column and a contiguous run of factors; every factor's sum is computed
    whole by one job exactly as in one call, so the result is the same to the bit. The
    threads are joined before returning, so a later ``fork`` (``ahrskit.parallel``) sees no
    other thread.
    """
    from concurrent.futures import ThreadPoolExecutor

    k = x.shape[0]
    per_column = min(factors.size, -(-threads // k))  # ceil: enough jobs for the threads
    runs = [r for r in np.array_split(np.arange(factors.size), per_column) if r.size]
    jobs = [(c, run) for c in range(k) for run in runs]
    out = np.empty((factors.size, k))
    with ThreadPoolExecutor(max_workers=threads) as pool:
        parts = pool.map(lambda job: _avar_sums(x[job[0] : job[0] + 1], factors[job[1]]), jobs)
        for (c, run), part in zip(jobs, parts, strict=True):
            out[run, c] = part[:, 0]
    return out


def edf(n_points: int, factors: ArrayLike, slope: ArrayLike) -> NDArray[np.float64]:
    """Equivalent degrees of freedom of the overlapping Allan variance (module docstring).

    Parameters
    ----------
    n_points : int
        Points of the integrated signal, N_x = N + 1.
    factors : array of int
        Averaging factors m.
    slope : array of float
        Log-log slope of σ(τ) per factor, rounded to the nearest of −½ (white rate noise),
        0 (flicker) and +½ (random walk); steeper slopes are clipped to the nearest end.
    """
    n = float(n_points)
    m = np.asarray(factors, dtype=np.float64)
    s = np.broadcast_to(np.clip(np.round(2.0 * np.asarray(slope)) / 2.0, -0.5, 0.5), m.shape)
    white = (3.0 * (n - 1.0) / (2.0 * m) - 2.0 * (n - 2.0) / n) * 4.0 * m**2 / (4.0 * m**2 + 5.0)
    flicker = np.where(
        m > 1, 5.0 * n**2 / (4.0 * m * (n + 3.0 * m)), 2.0 * (n - 2.0) / (2.3 * n - 4.9)
    )
    walk = (n - 2.0) / m * ((n - 1.0) ** 2 - 3.0 * m * (n - 1.0) + 4.0 * m**2) / (n - 3.0) ** 2
    out = np.select([s < 0, s == 0], [white, flicker], walk)
    return np.maximum(out, 1.0)


def local_slope(taus: NDArray[np.float64], adev: NDArray[np.float64]) -> NDArray[np.float64]:
    """d log σ / d log τ per τ (central differences; one-sided at the ends), (T,) or (T, k)."""
    if taus.size < 2:
        return np.full(adev.shape, -0.5)
    log_t = np.log(taus)
    log_a = np.log(np.maximum(adev, np.finfo(float).tiny))
    return np.gradient(log_a, log_t, axis=0)


def allan(
    signal: ArrayLike,
    rate_hz: float,
    taus: ArrayLike | None = None,
    *,
    confidence: float = 0.683,
    slope: float | None = None,
    threads: int = 1,
) -> AllanResult:
    """Overlapping Allan deviation of ``signal`` with confidence intervals.

    Parameters
    ----------
    signal : array (N,) or (N, k)
        Rate samples (gyro rad/s, accelerometer m/s²), one column per axis.
    rate_hz : float
        Sample rate f_s, Hz.
    taus : array of float, optional
        Averaging times, s; rounded to multiples of 1/f_s, duplicates and those beyond N/2
        samples dropped. Default: octaves 1/f_s, 2/f_s, 4/f_s, ….
    confidence : float
        Two-sided confidence level of the bounds (default 0.683, i.e. ±1 σ).
    slope : float, optional
        Noise type for the degrees of freedom (−½, 0, +½) at every τ; default: the local slope.
    threads : int
        Threads computing the sums (default 1); the result does not depend on it.

    Returns
    -------
    AllanResult
    """
    from scipy.stats import chi2

    rate_hz = check_rate(rate_hz)
    y = np.asarray(signal, dtype=np.float64)
    if y.ndim not in (1, 2) or y.shape[0] < 2:
        raise ValueError(f"signal must be (N,) or (N, k) with N ≥ 2 samples; got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        bad = int(np.count_nonzero(~np.isfinite(y)))
        raise ValueError(f"signal has {bad} non-finite values; drop or interpolate them first")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1); got {confidence!r}")
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 1:
        raise ValueError(f"threads must be a positive integer; got {threads!r}")
    column = y.ndim == 1
    y2 = y.reshape(y.shape[0], -1)
    n = y2.shape[0]
    factors = octave_factors(n) if taus is None else _factors_from_taus(taus, rate_hz, n)
    # removing the mean leaves σ unchanged and keeps the cumulative sum small
    x = _integrate(y2, rate_hz)
    tau = factors / rate_hz
    sums = _avar_sums(x, factors) if threads == 1 else _sums_in_threads(x, factors, threads)
    adev = np.sqrt(sums / (2.0 * tau[:, None] ** 2))
    slopes = local_slope(tau, adev) if slope is None else np.full(adev.shape, float(slope))
    nu = np.stack([edf(n + 1, factors, slopes[:, c]) for c in range(adev.shape[1])], axis=1)
    lo = adev * np.sqrt(nu / chi2.ppf(0.5 + confidence / 2.0, nu))
    hi = adev * np.sqrt(nu / chi2.ppf(0.5 - confidence / 2.0, nu))
    if column:
        adev, lo, hi, nu = adev[:, 0], lo[:, 0], hi[:, 0], nu[:, 0]
    return AllanResult(tau, factors, adev, lo, hi, nu, confidence, rate_hz, n)
