"""Checks at the public boundary: shapes, finiteness, units, time.

Kernels trust their inputs; everything a user hands to ahrskit passes through here first
and fails with a ``ValueError`` that names the argument and what is wrong.

The unit checks from the physics (gyro against gravity) are in :mod:`ahrskit.unit_physics`;
their names stay importable from here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit._jit import njit
from ahrskit.conventions import STANDARD_GRAVITY_M_S2
from ahrskit.sample_validity import gyro_clipped, mag_validity
from ahrskit.unit_physics import (  # noqa: F401  (public names of this module before the split)
    MAX_GYRO_NOISE_RAD_S_SQRT_HZ,
    MAX_STILL_DRIFT_RAD_S,
    MOTION_MAX_RATIO,
    MOTION_MIN_WINDOWS,
    UNIT_CHECK_SAMPLES,
    GravityComparison,
    check_gyro_against_gravity,
    compare_gyro_with_gravity,
)
from ahrskit.unit_physics import median_norm as _median_norm
from ahrskit.unit_physics import subsample_step as _subsample_step

__all__ = [
    "as_samples",
    "check_acc_units",
    "check_gyro_against_gravity",
    "check_positive",
    "check_rate",
    "check_units",
    "compare_gyro_with_gravity",
    "gyro_clipped",
    "mag_validity",
    "sample_periods",
]

#: No MEMS gyro of this class measures beyond ±2000 °/s = 34.9 rad/s; a larger value means °/s.
MAX_GYRO_RAD_S = 35.0
#: Median |acc| must lie in this band (m/s²); ~1 means the data are in g.
ACC_NORM_BAND_M_S2 = (2.0, 40.0)
#: Median |mag| must lie in this band (µT): the Earth's field is 22–67 µT, plus a board's hard
#: iron; gauss gives ~0.5, mG 220–670, AK8963 counts 150–450 (16 bit), nT tens of thousands.
MAG_NORM_BAND_UT = (2.0, 200.0)


def as_samples(
    x: ArrayLike, name: str, n: int | None = None, missing_ok: bool = False
) -> NDArray[np.float64]:
    """Return ``x`` as a C-contiguous float64 array of shape (N, 3), or raise ``ValueError``.

    Real numbers only: complex and boolean input are refused (not silently cast). NaN/inf
    raise unless ``missing_ok`` (magnetometer rows: a NaN row is a sample not to fuse).
    """
    _refuse_complex_or_bool(x, name)
    try:
        arr = np.ascontiguousarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be numeric with shape (N, 3): {exc}") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3); got {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} is empty; need at least one sample")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name} has {arr.shape[0]} samples but gyr has {n}; lengths must match")
    # one pass without a temporary: the sum is finite unless some element is NaN/inf (or the
    # sum overflows, in which case the exact test below decides)
    if not missing_ok and not math.isfinite(_sum(arr.reshape(-1))):
        bad = ~np.isfinite(arr)
        if bad.any():
            row = int(np.argwhere(bad)[0, 0])
            raise ValueError(f"{name} contains NaN or inf (first at sample {row})")
    return arr


def _refuse_complex_or_bool(x: ArrayLike, name: str) -> None:
    kind = x.dtype.kind if isinstance(x, np.ndarray) else np.asarray(x).dtype.kind
    if kind == "c":
        raise ValueError(f"{name} is complex; samples must be real numbers (take .real?)")
    if kind == "b":
        raise ValueError(f"{name} is boolean; samples must be numbers in SI units")


@njit(error_model="numpy", fastmath={"reassoc"})
def _sum(values):
    """Sum of a 1-D array in any order (vectorised): finite unless a value is NaN/inf."""
    total = 0.0
    for i in range(values.shape[0]):
        total += values[i]
    return total


@njit(error_model="numpy", fastmath={"reassoc"})
def _count_beyond(values, limit):
    """How many values of a 1-D array have |v| > ``limit`` (vectorised; NaN counts not)."""
    count = 0
    for i in range(values.shape[0]):
        count += abs(values[i]) > limit
    return count


@njit(error_model="numpy")
def _norm_band_counts(x, step, low, high):
    """(rows seen, rows with |x| < ``low``, rows with |x| > ``high``) over ``x[::step]``."""
    below = above = 0
    for i in range(0, x.shape[0], step):
        norm2 = x[i, 0] * x[i, 0] + x[i, 1] * x[i, 1] + x[i, 2] * x[i, 2]
        below += norm2 < low * low
        above += norm2 > high * high
    return (x.shape[0] + step - 1) // step, below, above


def _median_norm_in(x: NDArray[np.float64], band: tuple[float, float]) -> bool:
    """Whether the median norm of the subsample lies in ``band``: no more than half of the
    norms below it and no more than half above (counts, no sort)."""
    seen, below, above = _norm_band_counts(x, _subsample_step(x.shape[0]), *band)
    return 2 * below <= seen and 2 * above <= seen


def check_units(
    gyr: NDArray[np.float64],
    acc: NDArray[np.float64],
    mag: NDArray[np.float64] | None,
    dt_s: float | NDArray[np.float64] | None = None,
) -> None:
    """Raise ``ValueError`` when a signal is plainly not in rad/s, m/s² or µT.

    Peak |gyr| over all samples; median norms of acc and mag over at most
    :data:`UNIT_CHECK_SAMPLES` evenly spaced samples (cost ~0.3 ns/sample in all). The
    median is tested against its band by counting (median < lo when more than half of the
    norms are below lo); the median itself is computed only for the error message. With the
    sample periods ``dt_s`` (s, scalar or (N,)), a gyro whose rotation disagrees with the
    accelerometer's change of gravity direction is caught too
    (:func:`check_gyro_against_gravity`): °/s on slow motion.
    """
    check_acc_units(acc)
    if dt_s is not None:
        check_gyro_against_gravity(gyr, acc, dt_s)
    if _count_beyond(gyr.reshape(-1), MAX_GYRO_RAD_S):
        peak = float(np.max(np.abs(gyr)))
        raise ValueError(
            f"gyr reaches {_beyond(peak, MAX_GYRO_RAD_S)}, beyond any MEMS gyro range in rad/s "
            f"({MAX_GYRO_RAD_S:g} rad/s ≈ 2000 °/s): is it in °/s? multiply by π/180"
        )
    if mag is not None and not _median_norm_in(mag, MAG_NORM_BAND_UT):
        raise ValueError(mag_unit_message(_median_norm(mag)))


def check_acc_units(acc: NDArray[np.float64], name: str = "acc") -> None:
    """Raise ``ValueError`` when the median norm of ``acc`` (N, 3) is not about g in m/s²."""
    if not _median_norm_in(acc, ACC_NORM_BAND_M_S2):
        acc_norm = _median_norm(acc)
        hint = " (looks like g: multiply by 9.80665)" if 0.2 < acc_norm < 4 else ""
        raise ValueError(
            f"{name} has median norm {acc_norm:.3g}, expected about {STANDARD_GRAVITY_M_S2} "
            f"m/s²{hint}"
        )


def _beyond(value: float, limit: float) -> str:
    """``value`` with as many digits as it takes to read larger than ``limit``."""
    for digits in range(1, 16):
        text = f"{value:.{digits}f}"
        if float(text) > limit:
            return text
    return repr(value)


def mag_unit_message(norm: float) -> str:
    """What a magnetometer median norm outside :data:`MAG_NORM_BAND_UT` says about its unit."""
    if norm < MAG_NORM_BAND_UT[0]:
        guess = "gauss? multiply by 100 (1 G = 100 µT)"
    elif norm <= 700.0:
        guess = (
            "mG? divide by 10 (1 mG = 0.1 µT); or raw AK8963 counts? convert with "
            "ahrskit.sensors.counts_to_si (0.15 µT per count at 16 bit)"
        )
    elif norm <= 10_000.0:
        guess = "raw counts? convert with ahrskit.sensors.counts_to_si (0.15 or 0.6 µT per count)"
    else:
        guess = "nT? divide by 1000 (1 nT = 0.001 µT)"
    return (
        f"mag has median norm {norm:.3g}, expected the Earth's field in µT (22–67, up to "
        f"{MAG_NORM_BAND_UT[1]:g} with hard iron): {guess}"
    )


#: A median sample step above this (s) is taken for timestamps in another unit (< 2 Hz).
MAX_MEDIAN_STEP_S = 0.5
#: (smallest median step, unit, divisor to seconds) of the units a step of seconds is not in.
_TIME_UNITS = ((1e6, "nanoseconds", "1e9"), (1e3, "microseconds", "1e6"),
               (MAX_MEDIAN_STEP_S, "milliseconds", "1000"))


def timestamps_s(t_s: ArrayLike, n: int | None = None) -> NDArray[np.float64]:
    """``t_s`` as float64 seconds: datetime64 and timedelta64 become seconds since the first
    sample; ``ValueError`` for a wrong shape or non-numeric values."""
    t = np.asarray(t_s)
    if t.dtype.kind in "mM":
        if t.size == 0:
            return np.zeros(0)
        if np.any(np.isnat(t)):
            raise ValueError("t_s contains NaT (a missing timestamp)")
        t = (t - t.reshape(-1)[0]) / np.timedelta64(1, "ns") * 1e-9
    try:
        t = np.asarray(t, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"t_s must be numbers in s or datetime64; got dtype {t.dtype}") from None
    if n is not None and t.shape != (n,):
        raise ValueError(f"t_s must have shape ({n},) like the samples; got {t.shape}")
    return t


def sample_periods(n: int, rate_hz: float | None, t_s: ArrayLike | None) -> NDArray[np.float64]:
    """Per-sample periods ``dt`` (s, shape (N,)) from a rate or from timestamps.

    ``dt[0]`` is the nominal period (the first sample has no predecessor). Timestamps in
    datetime64 are converted; a median step above :data:`MAX_MEDIAN_STEP_S` is rejected as
    timestamps in ms, µs or ns (the message names the fix; pass ``rate_hz`` for slower data).
    """
    if (rate_hz is None) == (t_s is None):
        raise ValueError("give exactly one of rate_hz (Hz) or t_s (timestamps in s)")
    if rate_hz is not None:
        rate = check_rate(rate_hz)
        return np.full(n, 1.0 / rate)
    t = timestamps_s(t_s, n)  # type: ignore[arg-type]  # t_s given: checked above
    if not np.all(np.isfinite(t)):
        raise ValueError("t_s contains NaN or inf")
    dt = np.diff(t)
    if n > 1 and np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise ValueError(
            f"t_s must increase strictly; t_s[{k + 1}] = {t[k + 1]} follows t_s[{k}] = {t[k]}"
        )
    first = float(np.median(dt)) if n > 1 else 0.01
    for limit, unit, divisor in _TIME_UNITS:
        if first > limit:
            raise ValueError(
                f"t_s must be in seconds; median step {round(first, 6)!r}: {unit}? "
                f"divide by {divisor} (or pass rate_hz for data sampled below 2 Hz)"
            )
    return np.concatenate([[first], dt])


#: Sample rates an IMU can produce, Hz (a slow logger to a fast MEMS output).
RATE_BOUNDS_HZ = (0.1, 100_000.0)


def check_rate(rate_hz: float) -> float:
    """Return ``rate_hz`` as a float in :data:`RATE_BOUNDS_HZ`, or raise ``ValueError``."""
    if not _is_real_number(rate_hz):
        raise ValueError(f"rate_hz must be a number in Hz; got {rate_hz!r}")
    rate = float(rate_hz)
    if not np.isfinite(rate) or rate <= 0:
        raise ValueError(f"rate_hz must be positive and finite (Hz); got {rate_hz!r}")
    lo, hi = RATE_BOUNDS_HZ
    if rate < lo:
        raise ValueError(
            f"rate_hz = {rate:g} Hz is below any IMU's rate ({lo:g} Hz): is it a period in s? "
            f"give rate_hz = 1 / period (or t_s)"
        )
    if rate > hi:
        raise ValueError(
            f"rate_hz = {rate:g} Hz is beyond any IMU's rate ({hi:g} Hz): is it in mHz or the "
            "sample count? give the rate in Hz (or t_s in s)"
        )
    return rate


def _is_real_number(value: object) -> bool:
    """A Python or numpy integer or float (bool and complex are not)."""
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return value.dtype.kind in "iuf"
    return isinstance(value, int | float | np.integer | np.floating)


#: Parameters beyond this magnitude are refused: no physical setting of a filter is this
#: large, and the kernels' coefficients (squares, exponentials) overflow on such numbers.
MAX_PARAMETER = 1e100


def check_positive(values: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` naming the first value that is not a positive finite number.

    For the parameter dataclasses' ``validate()``: ``values`` maps parameter names (with
    their units in the name) to values; booleans are not numbers here, numpy scalars are.
    Values beyond :data:`MAX_PARAMETER` are refused (they overflow the kernels).
    """
    for name, value in values.items():
        if not (_is_real_number(value) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number; got {value!r}")
        if float(value) > MAX_PARAMETER:
            raise ValueError(
                f"{name} = {value!r} is beyond any physical setting (> {MAX_PARAMETER:g}): "
                "check its unit"
            )
