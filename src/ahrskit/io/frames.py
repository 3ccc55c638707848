r"""Frames of the field formats → ahrskit's: sensor x-forward, y-left, z-up (FLU), earth ENU.

PX4 and ArduPilot log a body frame x-forward, y-right, z-down (FRD) against an earth frame
north-east-down (NED). A vector turns with :math:`v_{FLU} = \mathrm{diag}(1, -1, -1)\,
v_{FRD}` (a rotation by 180° about x), an orientation with

.. math:: q_{ENU \leftarrow FLU} = q_{NED \to ENU} \otimes q_{NED \leftarrow FRD}
          \otimes q_{FRD \leftarrow FLU},

:math:`q_{FRD \leftarrow FLU} = [0, 1, 0, 0]`. ROS (REP 103) already uses FLU and ENU.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit.conventions import Q_ENU_TO_NED
from ahrskit.quaternion import conjugate, multiply

__all__ = ["FRD_TO_FLU", "flu_enu_to_frd_ned", "frd_ned_to_flu_enu"]

#: Vector from FRD to FLU (its own inverse).
FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])
#: Rotation by 180° about x: FLU ↔ FRD.
_Q_X180 = np.array([0.0, 1.0, 0.0, 0.0])


def _positive_w(q: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.where(q[..., :1] < 0, -q, q)


def frd_ned_to_flu_enu(q_ned_frd: ArrayLike) -> NDArray[np.float64]:
    """Sensor-to-ENU quaternions ``[w, x, y, z]`` of FLU from FRD-to-NED ones."""
    q = np.asarray(q_ned_frd, dtype=np.float64)
    return _positive_w(multiply(conjugate(Q_ENU_TO_NED), multiply(q, _Q_X180)))


def flu_enu_to_frd_ned(q_enu_flu: ArrayLike) -> NDArray[np.float64]:
    """The inverse of :func:`frd_ned_to_flu_enu` (used to write test fixtures)."""
    q = np.asarray(q_enu_flu, dtype=np.float64)
    return _positive_w(multiply(Q_ENU_TO_NED, multiply(q, conjugate(_Q_X180))))
