r"""Random motions (band-limited random Euler angles), shakes added to a trajectory, and
rests before and after it; exact like every trajectory (:mod:`ahrskit.sim.euler_motion`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ahrskit.conventions import DEG
from ahrskit.sim.euler_motion import (
    Segment,
    Trajectory,
    body_rates_from_euler,
    time_grid,
    trajectory_from_euler,
)
from ahrskit.validation import check_rate

__all__ = ["add_shake", "random_motion", "with_rest"]


# --------------------------------------------------------------------------------------
# Random motion
# --------------------------------------------------------------------------------------


def _random_wave(t, rng, n_terms, f_lo, f_hi):
    """Sum of sinusoids with random frequencies in [f_lo, f_hi] Hz: values and d/dt."""
    freq = rng.uniform(f_lo, f_hi, n_terms)
    phase = rng.uniform(0.0, 2.0 * math.pi, n_terms)
    amp = rng.uniform(0.2, 1.0, n_terms)
    arg = 2.0 * math.pi * np.outer(t, freq) + phase
    value = np.sin(arg) @ amp
    slope = np.cos(arg) @ (amp * 2.0 * math.pi * freq)
    return value, slope


def _ramp_in(t, ramp_s):
    """Raised-cosine envelope 0 → 1 over ``ramp_s``, and its derivative."""
    if ramp_s <= 0.0:
        return np.ones_like(t), np.zeros_like(t)
    u = np.clip(t / ramp_s, 0.0, 1.0)
    env = 0.5 * (1.0 - np.cos(math.pi * u))
    d_env = np.where(t < ramp_s, 0.5 * math.pi / ramp_s * np.sin(math.pi * u), 0.0)
    return env, d_env


def random_motion(
    duration_s: float,
    rate_hz: float,
    rng: np.random.Generator,
    *,
    max_rate_rad_s: float = 3.0,
    bandwidth_hz: float = 0.5,
    max_tilt_deg: float = 60.0,
    full_range: bool = False,
    yaw_swing_deg: float = 180.0,
    start_yaw_deg: float | None = None,
    ramp_s: float = 1.0,
    n_terms: int = 6,
) -> Trajectory:
    """Smooth random 3-D rotation with band-limited rates, for filter tests.

    Each Euler angle is a sum of ``n_terms`` sinusoids with random frequencies in
    [bandwidth_hz / 10, bandwidth_hz], scaled so that its peak deviation is exactly
    ``max_tilt_deg`` (roll and pitch) or ``yaw_swing_deg`` (yaw, around ``start_yaw_deg``,
    random when None). With
    ``full_range`` roll swings ±200° and pitch ±120°, so the motion crosses roll ±180° and
    pitch ±90°. Time is then slowed uniformly until the peak |ω| is at most
    ``max_rate_rad_s``. The motion starts from rest (raised-cosine envelope over ``ramp_s``).

    Parameters
    ----------
    duration_s : float
        Length, s.
    rate_hz : float
        Sample rate, Hz.
    rng : numpy.random.Generator
        Source of randomness.
    max_rate_rad_s : float
        Upper bound of |ω|, rad/s.
    bandwidth_hz : float
        Highest frequency of the Euler-angle components before time scaling, Hz.
    max_tilt_deg : float
        Peak |roll| and |pitch| when not ``full_range``, degrees.
    full_range : bool
        Cross roll ±180° and pitch ±90°.
    yaw_swing_deg : float
        Peak yaw deviation from the start heading, degrees.
    start_yaw_deg : float, optional
        Start heading, degrees (drawn uniformly when None, before the waves).
    ramp_s : float
        Envelope ramp at the start, s.
    n_terms : int
        Sinusoids per angle.
    """
    rate_hz = check_rate(rate_hz)
    if not (duration_s > 0.0 and max_rate_rad_s > 0.0 and bandwidth_hz > 0.0 and n_terms >= 1):
        raise ValueError("duration_s, max_rate_rad_s, bandwidth_hz and n_terms must be positive")
    t = time_grid(duration_s, rate_hz)
    if not (math.isfinite(yaw_swing_deg) and yaw_swing_deg >= 0.0):
        raise ValueError(f"yaw_swing_deg must be finite and ≥ 0; got {yaw_swing_deg!r}")
    tilt = (200.0, 120.0) if full_range else (max_tilt_deg, max_tilt_deg)
    peaks = np.array([*tilt, yaw_swing_deg]) * DEG
    if start_yaw_deg is None:
        start_yaw = rng.uniform(-math.pi, math.pi)
    elif math.isfinite(start_yaw_deg):
        start_yaw = float(start_yaw_deg) * DEG
    else:
        raise ValueError(f"start_yaw_deg must be finite or None; got {start_yaw_deg!r}")
    center = np.array([0.0, 0.0, start_yaw])
    terms = [
        (
            rng.uniform(bandwidth_hz / 10.0, bandwidth_hz, n_terms),
            rng.uniform(0.0, 2.0 * math.pi, n_terms),
            rng.uniform(0.2, 1.0, n_terms),
        )
        for _ in range(3)
    ]
    scale = 1.0
    for _ in range(20):  # slow time down until the peak |ω| fits
        angles, rates = _scaled_angles(t, terms, peaks, center, scale, ramp_s)
        peak_rate = float(np.max(np.linalg.norm(body_rates_from_euler(angles, rates), axis=1)))
        if peak_rate <= max_rate_rad_s:
            break
        scale *= 0.98 * max_rate_rad_s / peak_rate
    else:
        raise ValueError(
            f"could not bound random motion to {max_rate_rad_s} rad/s; lower bandwidth_hz"
        )
    segments = (Segment("motion", 0.0, float(t[-1]), "random motion"),)
    return trajectory_from_euler(t, angles, rates, rate_hz, segments, "random-motion")


def _scaled_angles(t, terms, peaks, center, scale, ramp_s):
    """Euler angles and rates of the random waves with time scaled by ``scale`` (≤ 1)."""
    u = t * scale
    env, d_env = _ramp_in(t, ramp_s)
    angles = np.empty((t.size, 3))
    rates = np.empty((t.size, 3))
    for i, (freq, phase, amp) in enumerate(terms):
        arg = 2.0 * math.pi * np.outer(u, freq) + phase
        value = np.sin(arg) @ amp
        slope = (np.cos(arg) @ (amp * 2.0 * math.pi * freq)) * scale
        value0 = np.sin(phase) @ amp  # start from the centre: subtract the initial value
        shaped = env * (value - value0)
        d_shaped = d_env * (value - value0) + env * slope
        norm = peaks[i] / max(float(np.max(np.abs(shaped))), 1e-12)
        angles[:, i] = center[i] + norm * shaped
        rates[:, i] = norm * d_shaped
    return angles, rates


# --------------------------------------------------------------------------------------
# Shakes and rests
# --------------------------------------------------------------------------------------


def add_shake(
    traj: Trajectory,
    start_s: float,
    duration_s: float,
    rng: np.random.Generator,
    *,
    amplitude_m_s2: float = 5.0,
    band_hz: tuple[float, float] = (4.0, 12.0),
    n_terms: int = 8,
) -> Trajectory:
    """Add external acceleration (a hand shaking the device) over a time span.

    ``acc_free`` (ENU) gains, on each axis, a sum of sinusoids with frequencies in
    ``band_hz`` under a Hann window, scaled to a peak of ``amplitude_m_s2`` per axis. The
    orientation is unchanged. A ``"shake"`` segment is appended to the segments.
    """
    if not (duration_s > 0.0 and amplitude_m_s2 >= 0.0 and 0.0 < band_hz[0] <= band_hz[1]):
        raise ValueError("need duration_s > 0, amplitude_m_s2 ≥ 0 and 0 < band_hz[0] ≤ band_hz[1]")
    t = traj.t_s
    inside = (t >= start_s) & (t <= start_s + duration_s)
    if not inside.any():
        raise ValueError(f"shake {start_s}..{start_s + duration_s} s is outside the trajectory")
    tau = t[inside] - start_s
    window = 0.5 * (1.0 - np.cos(2.0 * math.pi * tau / duration_s))
    extra = np.zeros((t.size, 3))
    for axis in range(3):
        wave, _ = _random_wave(tau, rng, n_terms, band_hz[0], band_hz[1])
        wave *= window
        extra[inside, axis] = amplitude_m_s2 * wave / max(float(np.max(np.abs(wave))), 1e-12)
    seg = Segment("shake", float(start_s), float(start_s + duration_s), "shake")
    acc_free = traj.acc_free + extra  # type: ignore[operator]  # never None after __post_init__
    return replace(traj, acc_free=acc_free, segments=(*traj.segments, seg))


def with_rest(traj: Trajectory, before_s: float = 0.0, after_s: float = 0.0) -> Trajectory:
    """Prepend / append still periods holding the first / last orientation.

    The first and last samples should be at rest (every builder here starts and ends at
    rest); the added samples have zero rate and zero external acceleration.
    """
    if before_s < 0.0 or after_s < 0.0:
        raise ValueError("before_s and after_s must be ≥ 0 (s)")
    rate = traj.rate_hz
    n_before = round(before_s * rate)
    n_after = round(after_s * rate)
    n = len(traj) + n_before + n_after
    t = np.arange(n) / rate
    quat = np.concatenate(
        [np.repeat(traj.quat[:1], n_before, 0), traj.quat, np.repeat(traj.quat[-1:], n_after, 0)]
    )
    pad = (np.zeros((n_before, 3)), np.zeros((n_after, 3)))
    gyr = np.concatenate([pad[0], traj.gyr_true, pad[1]])
    acc = np.concatenate([pad[0], traj.acc_free, pad[1]])
    shift = n_before / rate
    segments = [
        replace(seg, start_s=seg.start_s + shift, stop_s=seg.stop_s + shift)
        for seg in traj.segments
    ]
    if n_before:
        segments.insert(0, Segment("hold", 0.0, shift, "rest"))
    if n_after:
        end = float(traj.t_s[-1]) + shift
        segments.append(Segment("hold", end + 1.0 / rate, float(t[-1]), "rest"))
    return Trajectory(t, quat, gyr, acc, rate, tuple(segments), traj.name)
