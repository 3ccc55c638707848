"""x-io Technologies' Fusion AHRS (package ``imufusion``) as the ahrskit method ``imufusion``.

Conversions at the boundary: Fusion takes the gyro in °/s and the accelerometer in g
(the magnetometer in any unit); it is set to its ENU convention, in which its quaternion
is ``[w, x, y, z]`` sensor-to-ENU like ahrskit's. Two traps of imufusion 1.3.3 are
avoided: ``AhrsSettings(convention=...)`` ignores the keyword (the attribute is set
afterwards), and the sample rate defaults to 100 Hz (the recording's rate and period are
passed). Fusion uses one sample period, the median of the recording's. A magnetometer sample
not to fuse (NaN from the API) gets ``update_no_magnetometer``; when the first usable one
comes after a start without any, Fusion is restarted there (its start-up ramp then aligns the
heading as at the start of a recording).

Diagnostics: ``acc_error_deg`` (N,) and ``mag_error_deg`` (N,) — Fusion's internal
correction errors, °; ``startup`` (N,) bool (Fusion still in its start-up ramp).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ahrskit.conventions import STANDARD_GRAVITY_M_S2
from ahrskit.filters.base import MethodSpec, register
from ahrskit.peers import import_peer, mag_or_none

imufusion = import_peer(__name__)

__all__ = ["FusionParams"]


@dataclass(frozen=True)
class FusionParams:
    """Fusion's ``AhrsSettings`` with imufusion 1.3.3's defaults (0 disables a feature).

    Attributes
    ----------
    gain : float
        Complementary-filter gain (1).
    gyroscope_range_dps : float
        Gyro range, °/s, for the angular-rate recovery (0: off).
    acceleration_rejection_deg : float
        Accelerometer rejection threshold, ° (0: off).
    magnetic_rejection_deg : float
        Magnetometer rejection threshold, ° (0: off).
    rejection_timeout : int
        Rejection timeout in samples (0: off).
    """

    gain: float = 0.5
    gyroscope_range_dps: float = 0.0
    acceleration_rejection_deg: float = 0.0
    magnetic_rejection_deg: float = 0.0
    rejection_timeout: int = 0

    def validate(self) -> None:
        """Raise ``ValueError`` for negative settings."""
        for name, value in vars(self).items():
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"imufusion parameter {name} must be >= 0; got {value!r}")


def _settings(params: FusionParams, dt_s: float):
    s = imufusion.AhrsSettings()
    s.convention = imufusion.CONVENTION_ENU  # the constructor keyword is ignored in 1.3.3
    s.gain = params.gain
    s.gyroscope_range = params.gyroscope_range_dps
    s.acceleration_rejection = params.acceleration_rejection_deg
    s.magnetic_rejection = params.magnetic_rejection_deg
    s.rejection_timeout = int(params.rejection_timeout)
    s.sample_rate = 1.0 / dt_s
    return s


class FusionStream:
    """Fusion, one sample per :meth:`update` (its period may change per sample)."""

    #: Fusion exposes its quaternion only: an Estimator of it cannot be copied or pickled.
    restorable = False

    def __init__(self, params: FusionParams, dt_s: float) -> None:
        self._ahrs = imufusion.Ahrs()
        self._ahrs.set_settings(_settings(params, dt_s))
        self._ahrs.set_sample_period(float(dt_s))
        self._dt = float(dt_s)
        self._heading_from_mag = self._without_mag = False

    def update(self, gyr, acc, mag, dt_s: float) -> NDArray[np.float64]:
        """One sample (rad/s, m/s², µT or None); returns ``[w, x, y, z]`` sensor-to-ENU."""
        if dt_s != self._dt:
            self._ahrs.set_sample_period(float(dt_s))
            self._dt = float(dt_s)
        g = np.degrees(np.asarray(gyr, dtype=np.float64))
        a = np.asarray(acc, dtype=np.float64) / STANDARD_GRAVITY_M_S2
        mag = mag_or_none(mag)
        if mag is None:
            self._ahrs.update_no_magnetometer(g, a)
            self._without_mag = True
            return np.asarray(self._ahrs.get_quaternion(), dtype=np.float64)
        if self._without_mag and not self._heading_from_mag:
            self._ahrs.restart()  # the first usable field after a start without: begin again
        self._heading_from_mag = True
        self._ahrs.update(g, a, np.asarray(mag, dtype=np.float64))
        return np.asarray(self._ahrs.get_quaternion(), dtype=np.float64)

    def internal(self) -> tuple[float, float, bool]:
        """(acceleration error °, magnetic error °, start-up flag)."""
        st = self._ahrs.get_internal_states()
        flags = self._ahrs.get_flags()
        return float(st.acceleration_error), float(st.magnetic_error), bool(flags.startup)

    def get_state(self) -> NDArray[np.float64]:
        """The quaternion only (Fusion does not expose the rest of its state)."""
        return np.asarray(self._ahrs.get_quaternion(), dtype=np.float64).copy()

    def set_state(self, state: NDArray[np.float64]) -> None:
        """Set the quaternion (Fusion's other internal states are kept)."""
        self._ahrs.set_quaternion(np.asarray(state, dtype=np.float64))


def _batch(gyr, acc, mag, dt_s, params: FusionParams):
    n = gyr.shape[0]
    stream = FusionStream(params, float(dt_s[0]))
    quat = np.empty((n, 4))
    acc_err = np.empty(n)
    mag_err = np.empty(n)
    init = np.empty(n, dtype=bool)
    for k in range(n):
        quat[k] = stream.update(gyr[k], acc[k], None if mag is None else mag[k], float(dt_s[k]))
        acc_err[k], mag_err[k], init[k] = stream.internal()
    return quat, {"acc_error_deg": acc_err, "mag_error_deg": mag_err, "startup": init}


register(
    MethodSpec(
        name="imufusion",
        summary="x-io Fusion AHRS (Madgwick-type complementary filter), package imufusion",
        params_type=FusionParams,
        presets={"default": FusionParams()},
        batch=_batch,
        stream=FusionStream,
        uses_mag=True,
        diagnostics=("acc_error_deg", "mag_error_deg", "startup"),
    )
)
