r"""Quaternion helpers: vectorised over ``(..., 4)`` for users, scalar kernels for filters.

Quaternions are Hamilton, ``[w, x, y, z]``, sensor-to-earth (see :mod:`ahrskit.conventions`).
Euler angles are intrinsic ZYX and ordered ``(roll φ, pitch θ, yaw ψ)`` in rad:

.. math:: q = q_z(ψ) \otimes q_y(θ) \otimes q_x(φ)

SciPy's :class:`~scipy.spatial.transform.Rotation` is scalar-last; :func:`to_scipy` and
:func:`from_scipy` convert explicitly at that boundary.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit._jit import njit
from ahrskit.conventions import EarthFrame, output_matrix

__all__ = [
    "EulerViews",
    "conjugate",
    "from_euler",
    "from_scipy",
    "heading_deg",
    "multiply",
    "normalize",
    "rotate",
    "to_euler",
    "to_frame",
    "to_scipy",
]


def _as_quat(q: ArrayLike, name: str = "q") -> NDArray[np.float64]:
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 4:
        raise ValueError(f"{name} must have shape (..., 4) [w, x, y, z]; got {arr.shape}")
    return arr


def multiply(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product ``p ⊗ q`` (broadcast over leading axes)."""
    p, q = _as_quat(p, "p"), _as_quat(q, "q")
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """Conjugate ``[w, -x, -y, -z]`` (the inverse of a unit quaternion)."""
    return _as_quat(q) * np.array([1.0, -1.0, -1.0, -1.0])


def normalize(q: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion ``q / |q|``; raises ``ValueError`` for a zero quaternion."""
    q = _as_quat(q)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise ValueError("cannot normalise a zero quaternion")
    return q / n


def rotate(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    r"""Rotate vectors ``v`` (..., 3) by unit quaternions ``q``: :math:`q \otimes v \otimes q^*`."""
    q = _as_quat(q)
    v = np.asarray(v, dtype=np.float64)
    if v.shape[-1] != 3:
        raise ValueError(f"v must have shape (..., 3); got {v.shape}")
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def from_euler(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> NDArray[np.float64]:
    r"""Quaternion of ZYX Euler angles in rad: :math:`q_z(ψ) \otimes q_y(θ) \otimes q_x(φ)`."""
    hr, hp, hy = (np.asarray(a, dtype=np.float64) / 2.0 for a in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack(
        [
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        ],
        axis=-1,
    )


def to_euler(q: ArrayLike) -> NDArray[np.float64]:
    """ZYX Euler angles ``(..., 3)`` = (roll, pitch, yaw) in rad of unit quaternions ``q``.

    Pitch is in [-π/2, π/2]; at the gimbal lock (|pitch| = π/2) roll and yaw are not
    separable and the split returned is the one that keeps the quaternion.
    """
    q = _as_quat(q)
    w, x, y, z = np.moveaxis(q, -1, 0)
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


class EulerViews:
    """Mixin for objects with a ``quat`` (N, 4) attribute: their Euler angles on demand."""

    quat: NDArray[np.float64]

    @property
    def euler(self) -> NDArray[np.float64]:
        """ZYX Euler angles (N, 3) of :attr:`quat`: roll, pitch, yaw in rad."""
        return to_euler(self.quat)

    @property
    def euler_deg(self) -> NDArray[np.float64]:
        """:attr:`euler` in degrees (for display)."""
        return np.degrees(self.euler)


def to_scipy(q: ArrayLike):  # -> scipy.spatial.transform.Rotation
    """SciPy ``Rotation`` of ``[w, x, y, z]`` quaternions (SciPy itself is scalar-last)."""
    from scipy.spatial.transform import Rotation

    q = _as_quat(q)
    return Rotation.from_quat(q[..., [1, 2, 3, 0]])


def from_scipy(rotation) -> NDArray[np.float64]:
    """``[w, x, y, z]`` quaternions of a SciPy ``Rotation``."""
    return np.asarray(rotation.as_quat())[..., [3, 0, 1, 2]]


def to_frame(q_enu: ArrayLike, frame: str | EarthFrame,
             declination_rad: float = 0.0) -> NDArray[np.float64]:
    r"""Express sensor-to-ENU quaternions in ``frame`` (see :mod:`ahrskit.conventions`).

    :math:`q_{ENU} = q_z(-D) \otimes q` and
    :math:`q_{NED} = q_{ENU\to NED} \otimes q_z(-D) \otimes q \otimes q_x(π)` (body x forward,
    y right, z down), with the declination :math:`D` in rad (east positive; 0 keeps
    magnetic north).
    """
    frame = EarthFrame.parse(frame)
    q_enu = _as_quat(q_enu)
    return q_enu @ output_matrix(frame, declination_rad).T


def heading_deg(q: ArrayLike, frame: str | EarthFrame = "ENU") -> NDArray[np.float64]:
    r"""Compass heading (...,) in degrees of body-to-``frame`` quaternions ``q``.

    The direction of the body x axis over the ground, 0° = north, clockwise, in [0, 360):
    :math:`H = \operatorname{atan2}(x_{east}, x_{north})` of the first column of the rotation
    matrix (:math:`90° - ψ_{ENU}`, :math:`ψ_{NED}`).
    """
    frame = EarthFrame.parse(frame)
    w, x, y, z = np.moveaxis(_as_quat(q), -1, 0)
    first = 1.0 - 2.0 * (y * y + z * z)  # x-axis component on earth x
    second = 2.0 * (x * y + w * z)  # on earth y
    east, north = (first, second) if frame is EarthFrame.ENU else (second, first)
    return np.degrees(np.arctan2(east, north)) % 360.0


# --------------------------------------------------------------------------------------
# Scalar kernels for compiled filters: write into preallocated outputs, never allocate
# in the hot loop. Arrays are float64 of length 4 (quaternions) or 3 (vectors).
# --------------------------------------------------------------------------------------


@njit
def qmul_into(p, q, out):
    """``out = p ⊗ q`` (out may not alias p or q)."""
    out[0] = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    out[1] = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    out[2] = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    out[3] = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]


@njit
def qnormalize_inplace(q):
    """Normalise ``q`` in place (leaves a zero quaternion as identity)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if n > 0.0:
        q[0] /= n
        q[1] /= n
        q[2] /= n
        q[3] /= n
    else:
        q[0] = 1.0
        q[1] = 0.0
        q[2] = 0.0
        q[3] = 0.0


@njit
def qrotate_into(q, v, out):
    r"""``out = q ⊗ v ⊗ q*`` for a unit quaternion ``q`` and a 3-vector ``v``."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    out[0] = v[0] + w * tx + (y * tz - z * ty)
    out[1] = v[1] + w * ty + (z * tx - x * tz)
    out[2] = v[2] + w * tz + (x * ty - y * tx)


@njit
def qrotate_inverse_into(q, v, out):
    r"""``out = q* ⊗ v ⊗ q`` (earth-to-sensor for a sensor-to-earth ``q``)."""
    w, x, y, z = q[0], -q[1], -q[2], -q[3]
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    out[0] = v[0] + w * tx + (y * tz - z * ty)
    out[1] = v[1] + w * ty + (z * tx - x * tz)
    out[2] = v[2] + w * tz + (x * ty - y * tx)


@njit
def qfrom_euler_into(roll, pitch, yaw, out):
    """ZYX Euler angles (rad) to ``[w, x, y, z]`` into ``out``."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    out[0] = cy * cp * cr + sy * sp * sr
    out[1] = cy * cp * sr - sy * sp * cr
    out[2] = cy * sp * cr + sy * cp * sr
    out[3] = sy * cp * cr - cy * sp * sr


@njit
def qfrom_rotvec_into(rx, ry, rz, out):
    r"""Quaternion of the rotation vector ``r`` (rad): :math:`[\cos(|r|/2), \sin(|r|/2)\,r/|r|]`."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < 1e-12:
        out[0] = 1.0
        out[1] = 0.5 * rx
        out[2] = 0.5 * ry
        out[3] = 0.5 * rz
        return
    s = math.sin(0.5 * angle) / angle
    out[0] = math.cos(0.5 * angle)
    out[1] = s * rx
    out[2] = s * ry
    out[3] = s * rz


@njit
def wrap_angle(a):
    """Wrap an angle in rad to [-π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
