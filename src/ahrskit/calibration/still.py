r"""Detection of still segments in a recording, from the gyro and accelerometer variance.

A sample is *still* when, over a centred window of ``window_s`` seconds,

* every gyro axis has a standard deviation below ``max_gyr_std_rad_s``,
* every accelerometer axis has a standard deviation below ``max_acc_std_m_s2`` (when ``acc`` is
  given; this also catches slow rotations that tilt the device),
* the window's mean rate differs from the median rate of the still candidates by less than
  ``max_rate_rad_s`` (this catches a slow constant rotation about the vertical, which leaves
  both variances small; a rotation slower than that threshold cannot be told from a gyro bias
  without another sensor),

and the run of such samples lasts at least ``min_duration_s``. Spike rows (a corrupt sample
far from its neighbours, :mod:`ahrskit.calibration.robust`) are left out of the windows and
of the mask, without breaking the run around them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ahrskit.calibration.robust import spike_rows

__all__ = ["StillLimits", "detect_still", "detect_still_rows", "moving_std", "runs"]


@dataclass(frozen=True)
class StillLimits:
    """Thresholds of :func:`detect_still`.

    Attributes
    ----------
    window_s : float
        Length of the centred window, s (default 0.5 s).
    max_gyr_std_rad_s : float
        Per-axis gyro standard deviation in the window, rad/s (default 0.01 rad/s ≈ 0.57 °/s,
        ~8× the MPU9250's noise at 100 Hz).
    max_acc_std_m_s2 : float
        Per-axis accelerometer standard deviation in the window, m/s² (default 0.1 m/s²).
    max_rate_rad_s : float
        Largest departure of the window's mean rate from the median still rate, rad/s
        (default 0.05 rad/s ≈ 2.9 °/s).
    min_duration_s : float
        Shortest still run kept, s (default 1 s).
    """

    window_s: float = 0.5
    max_gyr_std_rad_s: float = 0.01
    max_acc_std_m_s2: float = 0.1
    max_rate_rad_s: float = 0.05
    min_duration_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("window_s", "max_gyr_std_rad_s", "max_acc_std_m_s2", "max_rate_rad_s"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"StillLimits.{name} must be positive; got {v!r}")
        if not (np.isfinite(self.min_duration_s) and self.min_duration_s >= 0):
            raise ValueError(f"StillLimits.min_duration_s must be ≥ 0 s; got {self.min_duration_s}")


def moving_mean_std(
    x: NDArray[np.float64], width: int, keep: NDArray[np.bool_] | None = None
) -> tuple[NDArray, NDArray]:
    """Centred moving mean and standard deviation (N, k) of ``x`` (N, k) over ``width`` samples.

    Only the rows where ``keep`` (N,) is True count (all by default); a window without any
    gives NaN. Near the ends the window is truncated. Computed from cumulative sums.
    """
    n = x.shape[0]
    w = np.ones(n) if keep is None else np.asarray(keep, np.float64)
    half = width // 2
    lo = np.clip(np.arange(n) - half, 0, n)
    hi = np.clip(np.arange(n) + (width - half), 0, n)
    mu0 = x[w > 0].mean(axis=0) if w.any() else np.zeros(x.shape[1])
    xc = (x - mu0) * w[:, None]  # centring keeps the cumulative sums well conditioned
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(xc, axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(xc * (x - mu0), axis=0)])
    cw = np.concatenate([[0.0], np.cumsum(w)])
    with np.errstate(invalid="ignore", divide="ignore"):
        count = (cw[hi] - cw[lo])[:, None]
        mean = (c1[hi] - c1[lo]) / count
        var = np.clip((c2[hi] - c2[lo]) / count - mean * mean, 0.0, None)
    return mean + mu0, np.sqrt(var)


def moving_std(
    x: NDArray[np.float64], width: int, keep: NDArray[np.bool_] | None = None
) -> NDArray[np.float64]:
    """Centred moving standard deviation (N, k) of ``x`` (N, k) over ``width`` samples."""
    return moving_mean_std(x, width, keep)[1]


def runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``[(start, stop), ...]`` of the runs of True in ``mask`` (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def detect_still(
    gyr: NDArray[np.float64],
    acc: NDArray[np.float64] | None,
    rate_hz: float,
    limits: StillLimits | None = None,
) -> NDArray[np.bool_]:
    """Mask (N,) of still samples; see the module docstring. Spike rows
    (:func:`~ahrskit.calibration.robust.spike_rows`) are never still and do not break a
    still run.

    Parameters
    ----------
    gyr : ndarray (N, 3)
        Angular rate, rad/s.
    acc : ndarray (N, 3) or None
        Specific force, m/s² (recommended).
    rate_hz : float
        Sample rate, Hz.
    limits : StillLimits, optional
        Thresholds.
    """
    return detect_still_rows(gyr, acc, rate_hz, limits)[0]


def detect_still_rows(
    gyr: NDArray[np.float64],
    acc: NDArray[np.float64] | None,
    rate_hz: float,
    limits: StillLimits | None = None,
) -> tuple[NDArray[np.bool_], int]:
    """:func:`detect_still`'s mask and the number of spike rows rejected inside still runs."""
    lim = limits if limits is not None else StillLimits()
    width = max(round(lim.window_s * rate_hz), 2)
    spikes = spike_rows(gyr) if acc is None else spike_rows(gyr, acc)
    keep = ~spikes
    g_mean, g_std = moving_mean_std(gyr, width, keep)
    still = np.all(g_std < lim.max_gyr_std_rad_s, axis=1)
    if acc is not None:
        still &= np.all(moving_std(acc, width, keep) < lim.max_acc_std_m_s2, axis=1)
    if (still & keep).any():
        rate0 = np.median(gyr[still & keep], axis=0)
        still &= np.linalg.norm(g_mean - rate0, axis=1) < lim.max_rate_rad_s
    min_len = int(np.ceil(lim.min_duration_s * rate_hz))
    out = np.zeros_like(still)
    for a, b in runs(still):
        if b - a >= max(min_len, 1):
            out[a:b] = True
    rejected = int(np.count_nonzero(out & spikes))
    return out & keep, rejected
