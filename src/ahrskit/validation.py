"""Checks at the public boundary: shapes, finiteness, units, time.

Kernels trust their inputs; everything a user hands to ahrskit passes through here first
and fails with a ``ValueError`` that names the argument and what is wrong.

Past 400 lines: the unit checks from the physics (gyro against gravity) sit beside the
magnitude checks they complete; the next split would move them to a module of their own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit._jit import njit
from ahrskit.conventions import STANDARD_GRAVITY_M_S2
from ahrskit.sample_validity import gyro_clipped, mag_validity

__all__ = [
    "as_samples",
    "check_acc_units",
    "check_positive",
    "check_rate",
    "check_units",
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


def as_samples(x: ArrayLike, name: str, n: int | None = None) -> NDArray[np.float64]:
    """Return ``x`` as a C-contiguous float64 array of shape (N, 3), or raise ``ValueError``.

    Real numbers only: complex and boolean input are refused (not silently cast).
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
    if not math.isfinite(_sum(arr.reshape(-1))):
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


#: The unit checks of acc and mag look at the norms of at most this many evenly spaced samples
#: (the bands are an order of magnitude wide, a subsample decides as well as all the data).
UNIT_CHECK_SAMPLES = 4096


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


def _subsample_step(n: int) -> int:
    return max(1, n // UNIT_CHECK_SAMPLES)


def _median_norm(x: NDArray[np.float64]) -> float:
    sub = x[:: _subsample_step(x.shape[0])]
    return float(np.median(np.sqrt(np.einsum("ij,ij->i", sub, sub))))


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


# --- the gyro's unit from the physics ---------------------------------------------------------
#: Window of the comparison, s (two blocks of half of it, each of :data:`MOTION_BLOCK_SAMPLES`
#: samples at least and at most); at most :data:`MOTION_MAX_WINDOWS` windows, evenly spread.
MOTION_WINDOW_S = 0.4
MOTION_BLOCK_SAMPLES = (16, 256)
MOTION_MAX_WINDOWS = 256
#: A turning window: gravity turned by at least 1° while |acc| stayed within 10 % of its
#: median (slow motion: gravity dominates the specific force).
MOTION_MIN_TILT_RAD = math.radians(1.0)
MOTION_SLOW_ACC_FRACTION = 0.1
#: A still window: gravity turned by less than 1° and every acc axis has a standard
#: deviation below this, m/s² (5× the MPU's noise at 300 Hz).
MOTION_STILL_ACC_STD_M_S2 = 0.25
#: Fewest windows of a kind for a verdict.
MOTION_MIN_WINDOWS = 5
#: Turning windows: the gyro's unit is wrong when the median ratio exceeds this (a ratio
#: below 1 is not judged: a linear acceleration tilts the specific force without rotation).
MOTION_MAX_RATIO = 8.0
#: Still windows: a °/s gyro read as rad/s is 57× noisier and 57× more biased than it is.
#: Both at once: noisier than any MEMS gyro of this class (0.1 °/s/√Hz; MPU6050 0.005,
#: MPU9250 0.01) and turning faster than 0.15 rad/s (8.6 °/s) across gravity while gravity
#: stays within 1°.
MAX_GYRO_NOISE_RAD_S_SQRT_HZ = math.radians(0.1)
MAX_STILL_DRIFT_RAD_S = 0.15
_DEG_PER_RAD = 180.0 / math.pi


@dataclass(frozen=True)
class GravityComparison:
    """What :func:`compare_gyro_with_gravity` found (NaN where no window decides).

    ``ratio``: median gyro rotation / gravity rotation over ``n_turning`` windows;
    ``still_noise_rad_s_sqrt_hz``: median gyro white-noise density and ``still_drift_rad_s``
    median mean rate across gravity over ``n_still`` windows in which the accelerometer
    shows the device still.
    """

    ratio: float
    n_turning: int
    still_noise_rad_s_sqrt_hz: float
    n_still: int
    still_drift_rad_s: float = math.nan


def compare_gyro_with_gravity(
    gyr: NDArray[np.float64], acc: NDArray[np.float64], dt_s: float | NDArray[np.float64]
) -> GravityComparison:
    r"""Compare the gyro with the accelerometer's gravity direction in short windows.

    A window is two consecutive blocks. Gravity's direction :math:`u = \bar a/|\bar a|`
    (block means, blocks of 0.2 s, 16–256 samples) turns by
    :math:`\theta_a = \angle(u_1, u_2)`; the gyro predicts
    :math:`\theta_g = |\varphi \times u_1|`, :math:`\varphi = \sum \omega\,\Delta t`
    from the middle of block 1 to the middle of block 2 (a turn about gravity leaves
    :math:`u` alone). Turning windows (:math:`\theta_a \ge 1°`, |acc| within 10 % of its
    median) give the ratio :math:`\theta_g/\theta_a`: ~1 in rad/s with the right periods,
    ~57.3 for °/s. Still windows (gravity turned < 1°, every acc axis steadier than
    0.25 m/s²) give the gyro's noise density
    :math:`\operatorname{std}(\Delta\omega)/\sqrt 2 \cdot \sqrt{\Delta t}` and its mean
    rate across gravity :math:`|\bar\omega \times u_1|`.
    """
    n = gyr.shape[0]
    dt = np.asarray(dt_s, dtype=np.float64).reshape(-1)
    if dt.shape[0] not in (1, n):
        raise ValueError(f"dt_s must be a scalar or have shape ({n},); got {np.shape(dt_s)}")
    median_dt = float(np.median(dt[:: _subsample_step(dt.shape[0])]))
    block = int(np.clip(round(0.5 * MOTION_WINDOW_S / median_dt), *MOTION_BLOCK_SAMPLES))
    if n < 2 * block:
        return GravityComparison(math.nan, 0, math.nan, 0)
    starts = _window_rows(n, block)
    stats = np.empty((starts.shape[0], 6))
    _window_stats(gyr, acc, dt, starts, block, _median_norm(acc), stats)
    tilt, turn, slow, acc_std, noise, drift = stats.T
    turning = (slow > 0) & (tilt >= MOTION_MIN_TILT_RAD)
    still = (acc_std < MOTION_STILL_ACC_STD_M_S2) & (tilt < MOTION_MIN_TILT_RAD)
    return GravityComparison(
        float(np.median(turn[turning] / tilt[turning])) if turning.any() else math.nan,
        int(turning.sum()),
        float(np.median(noise[still]) * math.sqrt(median_dt)) if still.any() else math.nan,
        int(still.sum()),
        float(np.median(drift[still])) if still.any() else math.nan,
    )


@njit(error_model="numpy")
def _window_stats(gyr, acc, dt, starts, block, g, out):
    """Per window (rows of ``out``): gravity's turn θ_a (rad), the gyro's turn θ_g (rad),
    1.0 when every |acc| is within 10 % of ``g``, the largest acc axis std (m/s²), the
    median over axes of std(Δω)/√2 (rad/s) and the mean rate across gravity (rad/s)."""
    one_dt = dt.shape[0] == 1
    for w in range(starts.shape[0]):
        s = starts[w]
        u1 = np.zeros(3)
        u2 = np.zeros(3)
        s1 = np.zeros(3)
        s2 = np.zeros(3)
        slow = 1.0
        for k in range(2 * block):
            norm = 0.0
            for i in range(3):
                x = acc[s + k, i]
                norm += x * x
                s1[i] += x
                s2[i] += x * x
                if k < block:
                    u1[i] += x
                else:
                    u2[i] += x
            if abs(math.sqrt(norm) - g) >= MOTION_SLOW_ACC_FRACTION * g:
                slow = 0.0
        n1 = math.sqrt(u1[0] ** 2 + u1[1] ** 2 + u1[2] ** 2)
        n2 = math.sqrt(u2[0] ** 2 + u2[1] ** 2 + u2[2] ** 2)
        dot = (u1[0] * u2[0] + u1[1] * u2[1] + u1[2] * u2[2]) / (n1 * n2)
        out[w, 0] = math.acos(min(1.0, max(-1.0, dot)))
        phi = np.zeros(3)
        for k in range(s + block // 2, s + block // 2 + block):
            step = dt[0] if one_dt else dt[k]
            for i in range(3):
                phi[i] += gyr[k, i] * step
        cx = (phi[1] * u1[2] - phi[2] * u1[1]) / n1
        cy = (phi[2] * u1[0] - phi[0] * u1[2]) / n1
        cz = (phi[0] * u1[1] - phi[1] * u1[0]) / n1
        out[w, 1] = math.sqrt(cx * cx + cy * cy + cz * cz)
        out[w, 2] = slow
        m = 2.0 * block
        out[w, 3] = max([math.sqrt(max(0.0, s2[i] / m - (s1[i] / m) ** 2)) for i in range(3)])
        out[w, 4] = _median3(_diff_std(gyr, s, 2 * block)) / math.sqrt(2.0)
        mean = np.zeros(3)
        for k in range(s, s + 2 * block):
            for i in range(3):
                mean[i] += gyr[k, i] / m
        ax = (mean[1] * u1[2] - mean[2] * u1[1]) / n1
        ay = (mean[2] * u1[0] - mean[0] * u1[2]) / n1
        az = (mean[0] * u1[1] - mean[1] * u1[0]) / n1
        out[w, 5] = math.sqrt(ax * ax + ay * ay + az * az)


@njit(error_model="numpy")
def _diff_std(x, start, length):
    """Per-axis standard deviation (3,) of the first differences of ``x[start:start+length]``."""
    s1 = np.zeros(3)
    s2 = np.zeros(3)
    m = length - 1
    for k in range(start + 1, start + length):
        for i in range(3):
            d = x[k, i] - x[k - 1, i]
            s1[i] += d
            s2[i] += d * d
    out = np.zeros(3)
    for i in range(3):
        out[i] = math.sqrt(max(0.0, s2[i] / m - (s1[i] / m) ** 2))
    return out


@njit(error_model="numpy")
def _median3(v):
    return max(min(v[0], v[1]), min(max(v[0], v[1]), v[2]))


def _window_rows(n: int, block: int) -> NDArray[np.int64]:
    """First sample of each window (two blocks): every block with the next one, or at most
    :data:`MOTION_MAX_WINDOWS` such pairs evenly spread over a long recording."""
    if n // block - 1 <= MOTION_MAX_WINDOWS:
        return np.arange(0, n - 2 * block + 1, block)
    return np.linspace(0, n - 2 * block, MOTION_MAX_WINDOWS).astype(np.int64)


def check_gyro_against_gravity(
    gyr: NDArray[np.float64], acc: NDArray[np.float64], dt_s: float | NDArray[np.float64]
) -> None:
    """Raise ``ValueError`` when the gyro disagrees with the accelerometer
    (:func:`compare_gyro_with_gravity`): °/s named with its factor, other ratios as a unit
    or rate slip."""
    c = compare_gyro_with_gravity(gyr, acc, dt_s)
    if c.n_turning >= MOTION_MIN_WINDOWS:
        _check_ratio(c.ratio)
    noisy = c.still_noise_rad_s_sqrt_hz > MAX_GYRO_NOISE_RAD_S_SQRT_HZ
    if c.n_still >= MOTION_MIN_WINDOWS and noisy and c.still_drift_rad_s > MAX_STILL_DRIFT_RAD_S:
        noise_dps = c.still_noise_rad_s_sqrt_hz * _DEG_PER_RAD
        raise ValueError(
            f"gyr looks like °/s (read as rad/s, it turns {c.still_drift_rad_s:.3g} rad/s across "
            f"gravity and is {noise_dps:.3g} °/s/√Hz noisy while the accelerometer shows the "
            "device still; MEMS gyros: ≤ 0.1 °/s/√Hz): multiply by π/180"
        )


def _check_ratio(ratio: float) -> None:
    if not ratio > MOTION_MAX_RATIO:
        return
    seen = f"rotation {ratio:.3g}× the accelerometer's"
    if _DEG_PER_RAD / 3 <= ratio <= _DEG_PER_RAD * 3:
        raise ValueError(f"gyr looks like °/s ({seen}): multiply by π/180")
    raise ValueError(
        f"gyr is not in rad/s, or the sample periods are {ratio:.3g}× too long ({seen}): "
        "convert the gyro to rad/s, check rate_hz / t_s"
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
