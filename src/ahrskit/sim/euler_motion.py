r"""Trajectories from closed-form ZYX Euler angles: :class:`Trajectory`, :class:`Segment`.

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

The builders are :mod:`ahrskit.sim.platform` (the paper's 3-axis test platform) and
:mod:`ahrskit.sim.random_motions` (random rotations, shakes, rests).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ahrskit import quaternion

__all__ = ["Segment", "Trajectory", "body_rates_from_euler", "time_grid", "trajectory_from_euler"]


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
