r"""Simulated calibration captures, following the paper's procedure.

1. **Still capture**: the device lies flat, face up (z up), not moving; ``n`` samples
   (default 100 at 100 Hz) give the gyro bias and the accelerometer's level reading.
2. **Z rotation**: flat on the table, one full turn (360°) about the vertical z axis over
   ``seconds`` (default 20 s): the magnetometer's x–y readings trace an ellipse.
3. **Y rotation**: one full turn about the device's y axis, held horizontal along
   east–west (x points north at the start), so the x and z field components are swept
   through the whole field vector (magnitude B, not just its horizontal part).

Each rotation follows a smooth rate profile (1 s raised-cosine ramps, constant rate in
between; the device starts and ends at rest). Variants that a calibration should reject:
``turns < 1`` (e.g. 0.3: too little of the ellipse) and ``moved=True`` (still capture: the
device is picked up and jiggled, ±8° wobble and ±3 m/s² shake; rotation: ±20° wobble off
the rotation axis and a shake, as a rotation by hand would be).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ahrskit.conventions import DEG
from ahrskit.sensors import DeviceConfig
from ahrskit.sim.field import MagneticField
from ahrskit.sim.imu import ImuErrors, SimCapture, simulate_imu
from ahrskit.sim.trajectory import (
    Segment,
    Trajectory,
    add_shake,
    move_profile,
    time_grid,
    trajectory_from_euler,
)
from ahrskit.validation import check_rate

__all__ = ["calibration_captures", "rotation_capture", "rotation_trajectory", "still_capture"]

#: Rotation axis -> (Euler column turned, default start heading in degrees). The heading puts
#: the two swept sensor axes in the plane of the field vector (north–up).
_ROTATION_AXES = {"x": (0, 0.0), "y": (1, 90.0), "z": (2, 0.0)}


def _wobble(
    t: NDArray[np.float64], rng: np.random.Generator, amplitude_deg: float, axes: list[int]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Smooth random wobble (angles, rates) on Euler columns ``axes``, zero at both ends."""
    angles = np.zeros((t.size, 3))
    rates = np.zeros((t.size, 3))
    length = max(float(t[-1]), 1e-9)
    for axis in axes:
        freq = rng.uniform(0.3, 0.8)
        phase = rng.uniform(0.0, 2.0 * math.pi)
        env = np.sin(math.pi * t / length) ** 2  # zero value and slope at both ends
        d_env = math.pi / length * np.sin(2.0 * math.pi * t / length)
        wave = np.sin(2.0 * math.pi * freq * t + phase)
        d_wave = 2.0 * math.pi * freq * np.cos(2.0 * math.pi * freq * t + phase)
        amp = amplitude_deg * DEG
        angles[:, axis] = amp * env * wave
        rates[:, axis] = amp * (d_env * wave + env * d_wave)
    return angles, rates


def still_capture(
    cfg: DeviceConfig,
    errors: ImuErrors,
    field: MagneticField | None,
    rng: np.random.Generator,
    n: int = 100,
    rate_hz: float = 100.0,
    *,
    yaw_deg: float = 0.0,
    moved: bool = False,
) -> SimCapture:
    """``n`` samples of the device flat, face up, heading ``yaw_deg`` (degrees), not moving.

    With ``moved=True`` the device is jiggled (±8° wobble about all axes and a ±3 m/s²
    shake), which a calibration should flag as not still.
    """
    rate_hz = check_rate(rate_hz)
    if int(n) != n or n < 2:
        raise ValueError(f"n must be an integer ≥ 2 (samples); got {n!r}")
    t = np.arange(int(n)) / rate_hz
    angles = np.zeros((t.size, 3))
    rates = np.zeros((t.size, 3))
    angles[:, 2] = yaw_deg * DEG
    kind = "hold"
    if moved:
        wobble, d_wobble = _wobble(t, rng, 8.0, [0, 1, 2])
        angles += wobble
        rates += d_wobble
        kind = "motion"
    seg = Segment(kind, 0.0, float(t[-1]), "still" if not moved else "moved", (0.0, 0.0, yaw_deg))
    traj = trajectory_from_euler(t, angles, rates, rate_hz, [seg], "still")
    if moved:
        traj = add_shake(traj, 0.0, float(t[-1]), rng, amplitude_m_s2=3.0)
    return simulate_imu(traj, cfg, errors, field, rng, name="still" + ("-moved" if moved else ""))


def rotation_trajectory(
    axis: str = "z",
    seconds: float = 20.0,
    turns: float = 1.0,
    rate_hz: float = 100.0,
    *,
    rng: np.random.Generator | None = None,
    moved: bool = False,
    yaw_deg: float | None = None,
    ramp_s: float = 1.0,
) -> Trajectory:
    """The motion of :func:`rotation_capture` (``rng`` needed only when ``moved``)."""
    rate_hz = check_rate(rate_hz)
    if axis not in _ROTATION_AXES:
        raise ValueError(f"unknown rotation axis {axis!r}; expected one of x, y, z")
    if not (seconds > 0.0 and np.isfinite(turns) and turns != 0.0):
        raise ValueError("need seconds > 0 and a non-zero number of turns")
    column, default_yaw = _ROTATION_AXES[axis]
    heading = (default_yaw if yaw_deg is None else yaw_deg) * DEG
    ramp = min(ramp_s, seconds / 4.0)
    delta = 2.0 * math.pi * turns
    peak_rate = abs(delta) / (seconds - ramp)  # move length = |Δ|/rate + ramp = seconds
    t = time_grid(seconds, rate_hz)
    angles = np.zeros((t.size, 3))
    rates = np.zeros((t.size, 3))
    angles[:, 2] = heading
    offset, speed = move_profile(np.minimum(t, seconds), delta, peak_rate, ramp)
    angles[:, column] += offset
    rates[:, column] = speed
    if moved:
        if rng is None:
            raise ValueError("a moved rotation capture needs rng")
        others = [c for c in range(3) if c != column]
        wobble, d_wobble = _wobble(t, rng, 20.0, others)
        angles += wobble
        rates += d_wobble
    label = f"{turns:g} turn(s) about {axis}" + (" with wobble" if moved else "")
    seg = Segment("rotate", 0.0, float(t[-1]), label)
    traj = trajectory_from_euler(t, angles, rates, rate_hz, [seg], f"rotation-{axis}")
    if moved:
        traj = add_shake(traj, 0.0, float(t[-1]), rng,  # type: ignore[arg-type]  # given when moved
                         amplitude_m_s2=3.0)
    return traj


def rotation_capture(
    cfg: DeviceConfig,
    errors: ImuErrors,
    field: MagneticField | None,
    rng: np.random.Generator,
    axis: str = "z",
    seconds: float = 20.0,
    turns: float = 1.0,
    rate_hz: float = 100.0,
    *,
    moved: bool = False,
    yaw_deg: float | None = None,
) -> SimCapture:
    """A rotation of ``turns`` × 360° about the sensor's ``axis`` over ``seconds``.

    ``"z"``: flat, face up, heading ``yaw_deg`` (default 0°) at the start. ``"y"``: the y axis
    horizontal, heading ``yaw_deg`` (default 90°: x north, y west), so the rotation sweeps x
    and z through the plane containing the field vector. ``"x"`` (heading 0°: y north) is
    also available. ``moved=True`` adds a ±20° wobble about the other axes and a shake.
    """
    traj = rotation_trajectory(axis, seconds, turns, rate_hz, rng=rng, moved=moved, yaw_deg=yaw_deg)
    name = f"rotation-{axis}" + ("-moved" if moved else "")
    return simulate_imu(traj, cfg, errors, field, rng, name=name)


def calibration_captures(
    cfg: DeviceConfig,
    errors: ImuErrors,
    field: MagneticField | None,
    rng: np.random.Generator,
    rate_hz: float = 100.0,
) -> dict[str, SimCapture]:
    """The paper's full procedure: ``{"still": ..., "z": ..., "y": ...}`` (same chip errors).

    For an MPU6050 pass ``field=None``; the rotations are then still useful for gyro
    scale checks.
    """
    return {
        "still": still_capture(cfg, errors, field, rng, 100, rate_hz),
        "z": rotation_capture(cfg, errors, field, rng, "z", rate_hz=rate_hz),
        "y": rotation_capture(cfg, errors, field, rng, "y", rate_hz=rate_hz),
    }
