"""A recording: IMU samples with optional reference, in SI units."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.validation import as_samples


@dataclass
class Recording:
    """IMU samples of one trial or capture.

    Attributes
    ----------
    gyr : ndarray (N, 3)
        Angular rate, rad/s, sensor frame.
    acc : ndarray (N, 3)
        Specific force, m/s², sensor frame.
    mag : ndarray (N, 3) or None
        Magnetic field, µT, sensor (accel/gyro) frame.
    rate_hz : float or None
        Nominal sample rate in Hz (None when only timestamps are known).
    t_s : ndarray (N,) or None
        Per-sample timestamps in s (None for a uniform ``rate_hz``).
    quat_ref : ndarray (N, 4) or None
        Reference orientation ``[w, x, y, z]``, sensor-to-ENU; NaN where unknown.
    movement : ndarray (N,) bool or None
        Samples over which errors are evaluated (BROAD's ``movement``).
    name : str
        Trial name (the file stem for files).
    meta : dict
        Anything else: device, ranges, source file, firmware hello frame, counters, and
        ``meta["load_report"]`` (:class:`ahrskit.io.report.LoadReport`) for a loaded file.
    mag_valid : ndarray (N,) bool or None
        False where the magnetometer sample holds no measurement (e.g. the device's
        ``MAG_OVERFLOW`` status bit); None when unknown.
    """

    gyr: NDArray[np.float64]
    acc: NDArray[np.float64]
    mag: NDArray[np.float64] | None = None
    rate_hz: float | None = None
    t_s: NDArray[np.float64] | None = None
    quat_ref: NDArray[np.float64] | None = None
    movement: NDArray[np.bool_] | None = None
    name: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    mag_valid: NDArray[np.bool_] | None = None

    def __post_init__(self) -> None:
        self.gyr = as_samples(self.gyr, "gyr")
        n = self.gyr.shape[0]
        self.acc = as_samples(self.acc, "acc", n)
        if self.mag is not None:
            self.mag = as_samples(self.mag, "mag", n)
        if self.rate_hz is None and self.t_s is None:
            raise ValueError("a Recording needs rate_hz or t_s")
        if self.t_s is not None:
            self.t_s = np.asarray(self.t_s, dtype=np.float64)
            if self.t_s.shape != (n,):
                raise ValueError(f"t_s must have shape ({n},); got {self.t_s.shape}")
        if self.quat_ref is not None:
            self.quat_ref = np.asarray(self.quat_ref, dtype=np.float64)
            if self.quat_ref.shape != (n, 4):
                raise ValueError(f"quat_ref must have shape ({n}, 4); got {self.quat_ref.shape}")
        if self.movement is not None:
            self.movement = np.asarray(self.movement).astype(bool).reshape(-1)
            if self.movement.shape != (n,):
                raise ValueError(f"movement must have shape ({n},); got {self.movement.shape}")

        if self.mag_valid is not None:
            self.mag_valid = np.asarray(self.mag_valid).astype(bool).reshape(-1)
            if self.mag_valid.shape != (n,):
                raise ValueError(f"mag_valid must have shape ({n},); got {self.mag_valid.shape}")

    def __len__(self) -> int:
        return int(self.gyr.shape[0])

    @property
    def time_s(self) -> NDArray[np.float64]:
        """Timestamps in s (from ``t_s``, or ``k / rate_hz``)."""
        if self.t_s is not None:
            return self.t_s
        assert self.rate_hz is not None
        return np.arange(len(self)) / self.rate_hz

    def timing(self) -> dict[str, Any]:
        """Keyword arguments for :func:`ahrskit.estimate`: ``rate_hz`` or ``t_s``."""
        if self.t_s is not None:
            return {"t_s": self.t_s}
        return {"rate_hz": self.rate_hz}


def mag_valid_from_status(status: NDArray[np.integer]) -> NDArray[np.bool_]:
    """Magnetometer samples that hold a measurement: neither the device's ``MAG_OVERFLOW``
    bit nor the host's ``MAG_ABSENT`` (a board back from a reset without its magnetometer)."""
    from ahrskit.devices.protocol import STATUS_MAG_INVALID

    return (np.asarray(status, dtype=np.int64) & STATUS_MAG_INVALID) == 0
