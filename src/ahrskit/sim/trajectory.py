r"""True motions: the paper's 3-axis test platform, random rotations, shakes and rests.

Every builder works from ZYX Euler angle functions :math:`φ(t), θ(t), ψ(t)` known in closed
form with their derivatives, so the quaternion and the body rates are both exact at each
sample (no numerical integration):

.. math::

    q &= q_z(ψ) \otimes q_y(θ) \otimes q_x(φ) \\
    ω_x &= \dot φ - \dot ψ \sin θ \\
    ω_y &= \dot θ \cos φ + \dot ψ \sin φ \cos θ \\
    ω_z &= -\dot θ \sin φ + \dot ψ \cos φ \cos θ

(the forward Euler-rate-to-body-rate map has no singularity: any angle, also θ beyond ±90°,
is fine). ``gyr_true[k]`` is the instantaneous body rate at ``t_s[k]``.

Rotations between protractor angles follow a rate profile with raised-cosine ramps of
``ramp_s`` and a plateau at the peak rate, so the angular rate and its derivative are
continuous; a move too short for a plateau is a single raised cosine
:math:`\dot a(τ) = \frac{Δ}{T}(1 - \cos 2πτ/T)` of duration :math:`T = 2|Δ|/\text{rate}`.

Past 400 lines because every builder shares the closed-form Euler machinery above; the
next split would put the platform schedule and the random motions in modules of their own.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ahrskit import quaternion
from ahrskit.conventions import DEG
from ahrskit.validation import check_rate

__all__ = [
    "Segment",
    "Trajectory",
    "add_shake",
    "body_rates_from_euler",
    "move_duration",
    "move_profile",
    "paper_scenario",
    "platform_script",
    "random_motion",
    "time_grid",
    "trajectory_from_euler",
    "with_rest",
]

_AXES = {"roll": 0, "pitch": 1, "yaw": 2}


@dataclass(frozen=True)
class Segment:
    """A labelled time span of a trajectory.

    Attributes
    ----------
    kind : str
        ``"hold"`` (still), ``"rotate"``, ``"motion"`` (random) or ``"shake"``.
    start_s, stop_s : float
        Span in s (start inclusive, stop exclusive except for the last segment).
    label : str
        Human-readable, e.g. ``"hold roll=15°"`` or ``"roll 15°→30°"``.
    target_deg : tuple of 3 float or None
        Protractor angles (roll, pitch, yaw) in degrees reached at the end of the segment.
    """

    kind: str
    start_s: float
    stop_s: float
    label: str = ""
    target_deg: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Trajectory(quaternion.EulerViews):
    """A true motion sampled at a uniform rate.

    Attributes
    ----------
    t_s : ndarray (N,)
        Sample times, s (``k / rate_hz``).
    quat : ndarray (N, 4)
        Orientation ``[w, x, y, z]``, sensor-to-ENU.
    gyr_true : ndarray (N, 3)
        Instantaneous angular rate, rad/s, sensor (body) frame.
    acc_free : ndarray (N, 3)
        External (non-gravity) acceleration, m/s², ENU frame (zeros when still).
    rate_hz : float
        Sample rate, Hz.
    segments : tuple of Segment
        What happens when.
    name : str
        Short description.
    """

    t_s: NDArray[np.float64]
    quat: NDArray[np.float64]
    gyr_true: NDArray[np.float64]
    acc_free: NDArray[np.float64] | None = None
    rate_hz: float = 100.0
    segments: tuple[Segment, ...] = ()
    name: str = ""

    def __post_init__(self) -> None:
        n = self.t_s.shape[0]
        if self.quat.shape != (n, 4) or self.gyr_true.shape != (n, 3):
            raise ValueError(
                f"trajectory arrays disagree: t_s {self.t_s.shape}, quat {self.quat.shape}, "
                f"gyr_true {self.gyr_true.shape}"
            )
        if self.acc_free is None:
            object.__setattr__(self, "acc_free", np.zeros((n, 3)))
        elif self.acc_free.shape != (n, 3):
            raise ValueError(f"acc_free must have shape ({n}, 3); got {self.acc_free.shape}")

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    @property
    def duration_s(self) -> float:
        """Time of the last sample, s."""
        return float(self.t_s[-1])

    def mask(self, kind: str) -> NDArray[np.bool_]:
        """Samples (N,) bool inside segments of ``kind`` (``"hold"``, ``"rotate"``, ...)."""
        out = np.zeros(len(self), dtype=bool)
        for seg in self.segments:
            if seg.kind == kind:
                out |= self._span(seg)
        return out

    def _span(self, seg: Segment) -> NDArray[np.bool_]:
        last = seg.stop_s >= self.t_s[-1] - 0.5 / self.rate_hz
        upper = self.t_s <= seg.stop_s + 1e-9 if last else self.t_s < seg.stop_s - 1e-9
        return (self.t_s >= seg.start_s - 1e-9) & upper


# --------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------


def body_rates_from_euler(
    angles: NDArray[np.float64], rates: NDArray[np.float64]
) -> NDArray[np.float64]:
    r"""Body angular rate (N, 3) rad/s from ZYX angles (N, 3) rad and their rates (N, 3) rad/s.

    Columns are (roll φ, pitch θ, yaw ψ); see the module docstring for the formula.
    """
    phi, theta = angles[:, 0], angles[:, 1]
    dphi, dtheta, dpsi = rates[:, 0], rates[:, 1], rates[:, 2]
    sphi, cphi = np.sin(phi), np.cos(phi)
    stheta, ctheta = np.sin(theta), np.cos(theta)
    return np.stack(
        [
            dphi - dpsi * stheta,
            dtheta * cphi + dpsi * sphi * ctheta,
            -dtheta * sphi + dpsi * cphi * ctheta,
        ],
        axis=-1,
    )


def trajectory_from_euler(
    t_s: NDArray[np.float64],
    angles: NDArray[np.float64],
    rates: NDArray[np.float64],
    rate_hz: float,
    segments: Sequence[Segment] = (),
    name: str = "",
) -> Trajectory:
    """A :class:`Trajectory` from sampled ZYX angles (N, 3) rad and their exact rates (N, 3) rad/s.

    Columns are (roll, pitch, yaw); quaternions get w ≥ 0; body rates follow
    :func:`body_rates_from_euler`. The caller guarantees that ``rates`` are the time
    derivatives of ``angles``.
    """
    quat = quaternion.from_euler(angles[:, 0], angles[:, 1], angles[:, 2])
    quat *= np.where(quat[:, :1] < 0.0, -1.0, 1.0)  # w ≥ 0 (same rotation, tidier output)
    gyr = body_rates_from_euler(angles, rates)
    return Trajectory(np.asarray(t_s, float), quat, gyr, None, rate_hz, tuple(segments), name)


def time_grid(duration_s: float, rate_hz: float) -> NDArray[np.float64]:
    """Sample times ``k / rate_hz`` from 0 to ``duration_s`` inclusive (s)."""
    n = math.floor(duration_s * rate_hz + 1e-9) + 1
    return np.arange(n) / rate_hz


# --------------------------------------------------------------------------------------
# Rate profiles
# --------------------------------------------------------------------------------------


def move_duration(delta: float, rate: float, ramp_s: float) -> float:
    """Duration (s) of a move of ``delta`` (rad) at peak ``rate`` (rad/s) with ramps."""
    if abs(delta) <= rate * ramp_s:
        return 2.0 * abs(delta) / rate
    return abs(delta) / rate + ramp_s


def move_profile(
    tau: NDArray[np.float64], delta: float, rate: float, ramp_s: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Angle offset (rad) and rate (rad/s) at times ``tau`` (s, 0..T) into a move of ``delta``."""
    sign = 1.0 if delta >= 0 else -1.0
    size = abs(delta)
    if size <= rate * ramp_s:  # single raised cosine, peak rate 2·size/T = rate
        period = 2.0 * size / rate
        if period == 0.0:
            return np.zeros_like(tau), np.zeros_like(tau)
        x = 2.0 * math.pi * tau / period
        angle = size * (tau / period - np.sin(x) / (2.0 * math.pi))
        speed = size / period * (1.0 - np.cos(x))
        return sign * angle, sign * speed
    total = size / rate + ramp_s
    ramp_angle = 0.5 * rate * ramp_s  # angle covered by one ramp

    def ramp(u):  # u in [0, ramp_s]: rate rises 0 -> rate
        angle = 0.5 * rate * (u - ramp_s / math.pi * np.sin(math.pi * u / ramp_s))
        return angle, 0.5 * rate * (1.0 - np.cos(math.pi * u / ramp_s))

    up_a, up_r = ramp(np.clip(tau, 0.0, ramp_s))
    down_a, down_r = ramp(np.clip(total - tau, 0.0, ramp_s))
    cruise = ramp_angle + rate * (tau - ramp_s)
    angle = np.where(tau < ramp_s, up_a, np.where(tau > total - ramp_s, size - down_a, cruise))
    speed = np.where(tau < ramp_s, up_r, np.where(tau > total - ramp_s, down_r, rate))
    return sign * angle, sign * speed


# --------------------------------------------------------------------------------------
# The test platform
# --------------------------------------------------------------------------------------


def _parse_step(step, default_rate_dps: float):
    if not isinstance(step, tuple | list) or len(step) not in (2, 3):
        raise ValueError(
            f"a platform step is ('hold', seconds) or (axis, target_deg[, rate_dps]); got {step!r}"
        )
    kind = str(step[0]).lower()
    if kind == "hold":
        seconds = float(step[1])
        if not seconds >= 0.0 or len(step) != 2:
            raise ValueError(f"('hold', seconds) needs seconds ≥ 0; got {step!r}")
        return kind, seconds, None
    if kind not in _AXES:
        raise ValueError(f"unknown platform step {step[0]!r}; expected hold, roll, pitch or yaw")
    rate_dps = float(step[2]) if len(step) == 3 else default_rate_dps
    if not (np.isfinite(rate_dps) and rate_dps > 0.0):
        raise ValueError(f"rotation rate must be positive (°/s); got {rate_dps!r}")
    target = float(step[1])
    if not np.isfinite(target):
        raise ValueError(f"target angle must be finite (degrees); got {step!r}")
    return kind, target, rate_dps


def _fmt(angles_deg: NDArray[np.float64]) -> str:
    return ", ".join(f"{n}={a:g}°" for n, a in zip(_AXES, angles_deg, strict=True))


def platform_script(
    steps: Sequence[tuple],
    rate_hz: float = 100.0,
    *,
    rate_dps: float = 30.0,
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ramp_s: float = 0.5,
    name: str = "platform",
) -> Trajectory:
    """A scripted run of the 3-axis test platform.

    Parameters
    ----------
    steps : sequence of tuples
        ``("hold", seconds)`` keeps the platform still; ``("roll" | "pitch" | "yaw",
        target_deg)`` or ``(axis, target_deg, rate_dps)`` turns that single gimbal to the
        absolute protractor angle ``target_deg`` (degrees) with a smooth rate profile.
    rate_hz : float
        Sample rate, Hz.
    rate_dps : float
        Peak rotation rate, °/s (default 30).
    start : (roll, pitch, yaw)
        Initial protractor angles, degrees.
    ramp_s : float
        Duration of each raised-cosine rate ramp, s.
    name : str
        Stored as :attr:`Trajectory.name`.

    Returns
    -------
    Trajectory
        The platform angles are the ZYX Euler angles of sensor-to-ENU; segments are
        ``"hold"`` and ``"rotate"``.
    """
    rate_hz = check_rate(rate_hz)
    if not ramp_s > 0.0:
        raise ValueError(f"ramp_s must be positive (s); got {ramp_s!r}")
    start_arr = np.asarray(start, dtype=np.float64)
    if start_arr.shape != (3,) or not np.all(np.isfinite(start_arr)):
        raise ValueError(f"start must be (roll, pitch, yaw) in degrees; got {start!r}")
    plan = []  # (kind, axis, t0, t1, from_rad, delta_rad, rate_rad_s)
    now = 0.0
    current = start_arr * DEG
    segments = []
    for step in steps:
        kind, value, step_rate = _parse_step(step, rate_dps)
        before = current.copy()
        if kind == "hold":
            plan.append(("hold", 0, now, now + value, before, 0.0, 0.0))
            segments.append(
                Segment("hold", now, now + value, f"hold {_fmt(before / DEG)}", tuple(before / DEG))
            )
            now += value
            continue
        axis = _AXES[kind]
        delta = value * DEG - current[axis]
        duration = move_duration(delta, step_rate * DEG, ramp_s)
        current = current.copy()
        current[axis] = value * DEG
        plan.append(("rotate", axis, now, now + duration, before, delta, step_rate * DEG))
        label = f"{kind} {before[axis] / DEG:g}°→{value:g}°"
        segments.append(Segment("rotate", now, now + duration, label, tuple(current / DEG)))
        now += duration
    t = time_grid(now, rate_hz)
    angles = np.tile(current, (t.size, 1))
    rates = np.zeros((t.size, 3))
    for kind, axis, t0, t1, before, delta, rate in reversed(plan):
        inside = t < t1 + 1e-12
        angles[inside] = before
        rates[inside] = 0.0
        if kind == "rotate":
            moving = inside & (t >= t0)
            offset, speed = move_profile(t[moving] - t0, delta, rate, ramp_s)
            angles[moving, axis] += offset
            rates[moving, axis] = speed
    return trajectory_from_euler(t, angles, rates, rate_hz, segments, name)


#: Protractor angles (degrees) of each test of the default paper scenario.
PAPER_ANGLES_DEG = (0.0, 15.0, 30.0, 45.0, 60.0, 45.0, 30.0, 15.0, 0.0)


def paper_scenario(
    rate_hz: float = 100.0,
    hold_s: float = 3.0,
    angles_deg: Sequence[float] = PAPER_ANGLES_DEG,
    *,
    yaw_offset_deg: float = 30.0,
    rate_dps: float = 30.0,
    ramp_s: float = 0.5,
) -> dict[str, Trajectory]:
    """The paper's platform tests (Fig. 9/10): one single-axis test per angle.

    Each test holds ``hold_s`` at every protractor angle of ``angles_deg`` (the first hold
    also lets a filter converge) and turns between them about one gimbal only, the other
    two at 0°. The yaw test's angles are offset by ``yaw_offset_deg`` (default 30°, so
    30…90°) to keep its mean far from zero (errors normalised by the mean then mean something).

    Returns
    -------
    dict
        ``{"roll": Trajectory, "pitch": Trajectory, "yaw": Trajectory}``.
    """
    angles = [float(a) for a in angles_deg]
    if not angles:
        raise ValueError("angles_deg must hold at least one protractor angle (degrees)")
    if not hold_s > 0.0:
        raise ValueError(f"hold_s must be positive (s); got {hold_s!r}")
    out = {}
    for axis in _AXES:
        offset = yaw_offset_deg if axis == "yaw" else 0.0
        targets = [a + offset for a in angles]
        start = [0.0, 0.0, 0.0]
        start[_AXES[axis]] = targets[0]
        steps: list[tuple] = [("hold", hold_s)]
        for target in targets[1:]:
            steps += [(axis, target), ("hold", hold_s)]
        out[axis] = platform_script(
            steps,
            rate_hz,
            rate_dps=rate_dps,
            start=(start[0], start[1], start[2]),
            ramp_s=ramp_s,
            name=f"paper-{axis}",
        )
    return out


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
