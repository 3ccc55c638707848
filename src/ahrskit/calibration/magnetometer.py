r"""Magnetometer calibration: hard iron :math:`h` and soft iron :math:`S`.

The model (accel/gyro sensor frame, µT):

.. math:: m_c = S\,(m - h)

:math:`m` the measured field, :math:`h` (3,) the hard-iron offset in µT, :math:`S` (3, 3) the
dimensionless soft-iron matrix, :math:`m_c` the calibrated field whose norm is constant
(``field_ut``) in a clean environment.

The model and its exports are :mod:`ahrskit.calibration.mag_calibration`
(:class:`MagCalibration`); the fits (``"minmax"``, ``"diagonal"``, ``"ellipsoid"``) and the
quality report are :mod:`ahrskit.calibration.mag_fit` (:func:`fit_magnetometer`,
:func:`assess_magnetometer`). This module gathers both under the name they always had.
"""

from __future__ import annotations

from ahrskit.calibration.mag_calibration import MagCalibration, apply_to_samples
from ahrskit.calibration.mag_fit import MAG_METHODS, assess_magnetometer, fit_magnetometer

__all__ = [
    "MAG_METHODS",
    "MagCalibration",
    "apply_to_samples",
    "assess_magnetometer",
    "fit_magnetometer",
]
