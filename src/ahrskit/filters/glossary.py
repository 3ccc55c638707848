"""The one list of diagnostic names: every method and peer wrapper names its signals here.

``Estimate.diagnostics`` and ``Estimator.diagnostics`` use these keys; the same quantity
has the same name (and unit) whichever method reports it. A method's per-sample value has
the shape given (N first in ``Estimate.diagnostics``, without it for one sample).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["GLOSSARY", "Term"]


class Term(NamedTuple):
    """One diagnostic: unit (``"bool"`` for a flag), shape of one sample, meaning."""

    unit: str
    shape: tuple[int, ...]
    meaning: str


GLOSSARY: dict[str, Term] = {
    "acc_roll": Term("rad", (), "roll of the accelerometer alone (paper eq. 4)"),
    "acc_pitch": Term("rad", (), "pitch of the accelerometer alone (paper eq. 5)"),
    "mag_yaw": Term("rad", (), "tilt-compensated magnetic heading (eq. 6–8), NaN without mag"),
    "sigma_att": Term("rad", (3,), "1-σ of the attitude error from the filter's covariance"),
    "gyr_bias": Term("rad/s", (3,), "estimated gyro bias, sensor frame"),
    "gyr_bias_sigma": Term("rad/s", (), "1-σ of the gyro bias estimate"),
    "rest": Term("bool", (), "rest detected"),
    "acc_rejected": Term("bool", (), "accelerometer down-weighted (external acceleration)"),
    "mag_disturbed": Term("bool", (), "magnetic disturbance detected"),
    "velocity": Term("m/s", (2,), "horizontal pseudo-velocity (east, north)"),
    "innov_mag": Term("rad", (), "heading innovation of the magnetometer (NaN when not used)"),
    "mag_ref": Term("µT, rad", (2,), "reference field norm and dip"),
    "mag_offset": Term("µT", (3,), "hard-iron offset subtracted from the magnetometer"),
    "mag_offset_sigma": Term("µT", (), "largest 1-σ of the online hard-iron estimate"),
    "delta": Term("rad", (), "heading offset between the 9-D and the 6-D estimate (vqf)"),
    "acc_error_deg": Term("deg", (), "angle between measured and predicted gravity (Fusion)"),
    "mag_error_deg": Term("deg", (), "angle between measured and predicted field (Fusion)"),
    "startup": Term("bool", (), "initialisation phase (Fusion)"),
    "smooth_consistency": Term("1", (), "smoothed − forward heading, squared, over the variance "
                               "of that difference: χ²(1) when the model holds (mekf-smoother)"),
    "smooth_guarded": Term("bool", (), "heading correction limited by the smoother's "
                           "consistency guard"),
}
