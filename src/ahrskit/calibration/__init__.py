r"""Calibration of the IMU: offsets, scales, hard and soft iron, with quality reports.

The model (sensor/accel frame, SI units), stated once:

.. math::

    \omega_c = \omega - b_g, \qquad a_c = M_a\,(a - b_a), \qquad m_c = S\,(m - h)

with :math:`b_g` the gyro offset (rad/s), :math:`b_a` the accelerometer offset (m/s²),
:math:`M_a` its scale/misalignment matrix, :math:`h` the hard iron (µT) and :math:`S` the soft
iron (dimensionless). See docs/calibration.md.

Entry points: :func:`calibrate_paper` (the COBEM 2017 procedure, eq. 9–13),
:func:`fit_magnetometer` (min/max or robust ellipsoid), :func:`fit_accelerometer`
(six-position), :func:`fit_gyro_bias` (still segments), :func:`calibrate_recording` (one of
them on a recording), :class:`ImuCalibration` (apply, save, load) and :func:`as_calibration`.
"""

from ahrskit.calibration.accelerometer import (
    AccelCalibration,
    StillPose,
    detect_still_poses,
    fit_accelerometer,
    fit_accelerometer_poses,
)
from ahrskit.calibration.allan import AllanResult, allan
from ahrskit.calibration.ellipsoid import EllipsoidFit, fit_ellipsoid
from ahrskit.calibration.gyroscope import GyroCalibration, fit_gyro_bias
from ahrskit.calibration.imu import ImuCalibration, as_calibration
from ahrskit.calibration.magnetometer import MagCalibration, assess_magnetometer, fit_magnetometer
from ahrskit.calibration.noise_model import NoiseFigure, NoiseModel, fit_noise_model
from ahrskit.calibration.paper import (
    CaptureLimits,
    accel_offset,
    calibrate_paper,
    check_rotation_capture,
    check_still_capture,
    gyro_offset,
)
from ahrskit.calibration.plot import plot_coverage, plot_magnetometer
from ahrskit.calibration.quality import (
    CaptureWarning,
    MagLimits,
    QualityReport,
    UnfitCaptureError,
    sphere_coverage,
)
from ahrskit.calibration.recording import calibrate_recording
from ahrskit.calibration.still import StillLimits, detect_still

__all__ = [
    "AccelCalibration",
    "AllanResult",
    "CaptureLimits",
    "CaptureWarning",
    "EllipsoidFit",
    "GyroCalibration",
    "ImuCalibration",
    "MagCalibration",
    "MagLimits",
    "NoiseFigure",
    "NoiseModel",
    "QualityReport",
    "StillLimits",
    "StillPose",
    "UnfitCaptureError",
    "accel_offset",
    "allan",
    "as_calibration",
    "assess_magnetometer",
    "calibrate_paper",
    "calibrate_recording",
    "check_rotation_capture",
    "check_still_capture",
    "detect_still",
    "detect_still_poses",
    "fit_accelerometer",
    "fit_accelerometer_poses",
    "fit_ellipsoid",
    "fit_gyro_bias",
    "fit_magnetometer",
    "fit_noise_model",
    "gyro_offset",
    "plot_coverage",
    "plot_magnetometer",
    "sphere_coverage",
]
