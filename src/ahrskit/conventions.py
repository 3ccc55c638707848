r"""Conventions used everywhere in ahrskit, stated once, and the one place they are applied.

* Units inside the library are SI: angular rate in rad/s, specific force in m/s², magnetic
  field in µT, time in s, rate in Hz. Degrees appear only at the edges (CLI, reports) and
  are named so (``roll_deg``).
* Quaternions are Hamilton, scalar first ``[w, x, y, z]``, and rotate vectors from the
  body frame to the earth frame: :math:`v_E = q \otimes v_B \otimes q^*`.
* The sensor frame is the accelerometer/gyroscope frame of the MPU: the accelerometer reads
  about +g on z when the chip lies flat, face up. ``sensor_axes`` (a signed permutation such
  as ``"x,-y,-z"`` or a 3×3 matrix :math:`M`) maps it to the body frame, :math:`v_B = M v_S`,
  for a board mounted another way.
* Earth and body frames come in pairs:

  ===== ========================= =====================================================
  frame earth axes                body axes (flat, face up, x forward: identity)
  ===== ========================= =====================================================
  ENU   x east, y north, z up     x forward, y left, z up (the sensor frame)
  NED   x north, y east, z down   x forward, y right, z down (sensor turned 180° about x)
  ===== ========================= =====================================================

  so that :math:`q_{NED} = q_{ENU\to NED} \otimes q_{ENU} \otimes q_x(π)`.
* The filters' north is magnetic north. With a declination :math:`D` (rad, east of true
  north positive) the earth frame is turned to true north:
  :math:`q = q_z(-D) \otimes q_{mag}`, true heading = magnetic heading + D.
* Euler angles are intrinsic ZYX (yaw ψ about z, then pitch θ about the new y, then roll φ
  about the newest x), returned in the order ``(roll, pitch, yaw)`` in rad. ENU yaw 0 is
  east, counter-clockwise; NED yaw 0 is north, clockwise.
* The compass heading is the direction of the body x axis over the ground, 0° = north,
  clockwise, in [0°, 360°): :math:`H = 90° - ψ_{ENU} = ψ_{NED}`.
"""

from __future__ import annotations

import enum
import math
import re
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Standard gravity, m/s² (the unit "g" of the datasheets).
STANDARD_GRAVITY_M_S2 = 9.80665

DEG = math.pi / 180.0
"""One degree in rad; multiply a value in degrees by it to get rad."""


class EarthFrame(enum.Enum):
    """Earth-frame convention of output quaternions and Euler angles."""

    ENU = "ENU"
    NED = "NED"

    @classmethod
    def parse(cls, value: str | EarthFrame) -> EarthFrame:
        """Return the frame named by ``value`` (case-insensitive), or raise ``ValueError``."""
        if isinstance(value, EarthFrame):
            return value
        try:
            return cls(str(value).upper())
        except ValueError:
            names = ", ".join(f.value for f in cls)
            raise ValueError(f"unknown earth frame {value!r}; expected one of {names}") from None


#: The rotation taking ENU coordinates to NED coordinates, as a quaternion [w, x, y, z]:
#: a rotation of 180° about the axis (1, 1, 0)/√2 (swaps x and y, flips z).
Q_ENU_TO_NED = np.array([0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0])
#: Body x-forward/y-right/z-down to x-forward/y-left/z-up: 180° about x.
Q_FRD_TO_FLU = np.array([0.0, 1.0, 0.0, 0.0])


def _left(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix L(p) with p ⊗ q = L(p) q."""
    w, x, y, z = p
    return np.array([[w, -x, -y, -z], [x, w, -z, y], [y, z, w, -x], [z, -y, x, w]])


def _right(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Matrix R(r) with q ⊗ r = R(r) q."""
    w, x, y, z = r
    return np.array([[w, -x, -y, -z], [x, w, z, -y], [y, -z, w, x], [z, y, -x, w]])


def output_matrix(frame: str | EarthFrame, declination_rad: float = 0.0) -> NDArray[np.float64]:
    r"""The 4×4 matrix :math:`A` with :math:`q_{out} = A\,q_{ENU,mag}` (column quaternions).

    ENU: :math:`A = L(q_z(-D))`; NED: :math:`A = L(q_{ENU\to NED} \otimes q_z(-D))\,R(q_x(π))`.
    """
    frame = EarthFrame.parse(frame)
    half = -0.5 * float(declination_rad)
    q_decl = np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
    a = _left(q_decl)
    if frame is EarthFrame.NED:
        a = _left(Q_ENU_TO_NED) @ a @ _right(Q_FRD_TO_FLU)
    return a


_AXIS = re.compile(r"^\s*([+-]?)\s*([xyz])\s*$", re.IGNORECASE)


def sensor_axes_matrix(axes: str | ArrayLike) -> NDArray[np.float64]:
    """The matrix M (3×3) of ``sensor_axes``: body vector = M @ sensor vector.

    ``axes`` is a signed permutation, the sensor axis along each body axis x, y, z in turn
    (``"x,-y,-z"``: body y is the sensor's −y), or the matrix itself. It must be a proper
    rotation (orthonormal, det +1): a mirrored frame would reverse the gyro's sense.
    """
    if isinstance(axes, str):
        parts = axes.split(",")
        if len(parts) != 3 or not all(_AXIS.match(p) for p in parts):
            raise ValueError(
                f"sensor_axes {axes!r}: expected three signed axes such as 'x,-y,-z'"
            )
        m = np.zeros((3, 3))
        for row, part in enumerate(parts):
            sign, name = _AXIS.match(part).groups()  # type: ignore[union-attr]
            m[row, "xyz".index(name.lower())] = -1.0 if sign == "-" else 1.0
    else:
        try:
            m = np.asarray(axes, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"sensor_axes must be 'x,y,z'-like text or a 3×3 matrix; "
                             f"got {axes!r}") from None
        if m.shape != (3, 3):
            raise ValueError(f"sensor_axes must be a 3×3 matrix; got shape {m.shape}")
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-6):
        raise ValueError(f"sensor_axes {axes!r} is not a rotation (each axis exactly once)")
    if np.linalg.det(m) < 0:
        raise ValueError(
            f"sensor_axes {axes!r} is a mirror image (det −1): negate one more axis, or swap two"
        )
    return m


@dataclass(frozen=True)
class Conventions:
    """The user's conventions, applied at the boundary for every method alike.

    Parameters
    ----------
    frame : EarthFrame
        Output earth frame (with its body frame, see the module table).
    declination_rad : float
        Magnetic declination, rad, east positive (0: magnetic north).
    axes : ndarray (3, 3) or None
        Sensor-to-body axes matrix M (None: identity).
    """

    frame: EarthFrame = EarthFrame.ENU
    declination_rad: float = 0.0
    axes: NDArray[np.float64] | None = None

    @classmethod
    def make(cls, frame: str | EarthFrame = "ENU", declination_rad: float = 0.0,
             sensor_axes: str | ArrayLike | None = None) -> Conventions:
        """Parse and check the user's options (``ValueError`` on bad ones)."""
        try:
            decl = float(declination_rad)
        except (TypeError, ValueError):
            raise ValueError(f"declination_rad must be a number (rad, east positive); "
                             f"got {declination_rad!r}") from None
        if not abs(decl) <= math.pi:
            raise ValueError(f"declination_rad must lie in [-π, π] rad; got {declination_rad!r}"
                             " (degrees? multiply by π/180)")
        axes = None if sensor_axes is None else sensor_axes_matrix(sensor_axes)
        if axes is not None and np.array_equal(axes, np.eye(3)):
            axes = None
        return cls(EarthFrame.parse(frame), decl, axes)

    @property
    def identity_output(self) -> bool:
        """True when the filters' ENU quaternion is the output as is."""
        return self.frame is EarthFrame.ENU and self.declination_rad == 0.0

    def inputs(self, *samples: NDArray[np.float64] | None):
        """The samples (each (N, 3), (3,) or None) in body axes: rows ``v @ M.T``."""
        if self.axes is None:
            return samples
        m_t = self.axes.T
        return tuple(None if s is None else np.ascontiguousarray(s @ m_t) for s in samples)

    def output(self, q_enu: NDArray[np.float64]) -> NDArray[np.float64]:
        """Quaternions (..., 4) of the filters (sensor-to-ENU, magnetic) in these conventions."""
        if self.identity_output:
            return q_enu
        return q_enu @ self._output_t

    @cached_property
    def _output_t(self) -> NDArray[np.float64]:
        return output_matrix(self.frame, self.declination_rad).T
