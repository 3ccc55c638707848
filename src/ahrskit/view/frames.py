r"""Display conventions of the view: ENU to the page's 3-D world, and the numbers it shows.

three.js draws in a right-handed, y-up world (x right, y up, z towards the viewer). The
page places the earth frame ENU in it as

.. math:: x_{3} = E, \quad y_{3} = U, \quad z_{3} = -N,

a proper rotation :math:`M = R_x(-90°)`, quaternion :math:`q_M = [\cos 45°, -\sin 45°, 0, 0]`.
The board model is drawn in its sensor frame (x forward, y left, z up), so its three.js
quaternion is :math:`q_3 = q_M \otimes q` for ahrskit's sensor-to-ENU :math:`q`, and the page
reads :math:`q = q_M^* \otimes q_3` back. ``static/app.js`` implements the same mapping; the
tests check both against each other.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit import quaternion

__all__ = ["Q_ENU_TO_THREE", "compass_heading_deg", "display_angles_deg", "enu_to_three"]

#: Quaternion ``[w, x, y, z]`` of the rotation taking ENU coordinates to three.js's world.
Q_ENU_TO_THREE = np.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0])


def enu_to_three(q: ArrayLike) -> NDArray[np.float64]:
    """three.js quaternions ``[w, x, y, z]`` of sensor-to-ENU quaternions ``q`` (..., 4)."""
    return quaternion.multiply(Q_ENU_TO_THREE, np.asarray(q, dtype=np.float64))


def compass_heading_deg(yaw_rad: ArrayLike) -> NDArray[np.float64]:
    r"""Compass heading of the sensor's x axis, degrees in [0, 360): 0 = north, clockwise.

    ENU yaw :math:`ψ` is counter-clockwise from east, so heading :math:`= (90° - ψ) \bmod 360°`.
    """
    return np.mod(90.0 - np.degrees(np.asarray(yaw_rad, dtype=np.float64)), 360.0)


def display_angles_deg(q: ArrayLike) -> NDArray[np.float64]:
    """Roll, pitch, yaw (ZYX, ENU) and compass heading in degrees, (..., 4), of ``q`` (..., 4)."""
    euler = quaternion.to_euler(np.asarray(q, dtype=np.float64))
    heading = compass_heading_deg(euler[..., 2])
    return np.concatenate([np.degrees(euler), heading[..., None]], axis=-1)
