r"""The paper's 3-axis test platform: scripted moves between protractor angles.

Rotations between protractor angles follow a rate profile with raised-cosine ramps of
``ramp_s`` and a plateau at the peak rate, so the angular rate and its derivative are
continuous; a move too short for a plateau is a single raised cosine
:math:`\dot a(τ) = \frac{Δ}{T}(1 - \cos 2πτ/T)` of duration :math:`T = 2|Δ|/\text{rate}`.

The trajectories are exact (:mod:`ahrskit.sim.euler_motion`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from ahrskit.conventions import DEG
from ahrskit.sim.euler_motion import Segment, Trajectory, time_grid, trajectory_from_euler
from ahrskit.validation import check_rate

__all__ = [
    "PAPER_ANGLES_DEG",
    "move_duration",
    "move_profile",
    "paper_scenario",
    "platform_script",
]

_AXES = {"roll": 0, "pitch": 1, "yaw": 2}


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
