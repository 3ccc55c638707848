"""One calibration of one sensor from a :class:`~ahrskit.io.Recording` (used by the CLI)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ahrskit.calibration.accelerometer import fit_accelerometer
from ahrskit.calibration.gyroscope import fit_gyro_bias
from ahrskit.calibration.imu import ImuCalibration
from ahrskit.calibration.magnetometer import fit_magnetometer
from ahrskit.calibration.paper import accel_offset, check_still_capture

__all__ = ["DEFAULT_METHODS", "KIND_METHODS", "calibrate_recording", "recording_rate_hz"]

#: Methods accepted for each kind; the first is the default.
KIND_METHODS = {
    "mag": ("ellipsoid", "minmax", "diagonal"),
    "accel": ("ellipsoid", "minmax", "mean"),
    "gyro": ("mean", "minmax"),
}
DEFAULT_METHODS = {kind: methods[0] for kind, methods in KIND_METHODS.items()}


def recording_rate_hz(rec: Any) -> float:
    """The sample rate of a recording, Hz (nominal, or from the median timestamp step)."""
    if rec.rate_hz is not None:
        return float(rec.rate_hz)
    t = np.asarray(rec.t_s, dtype=np.float64)
    if t.size < 2:
        raise ValueError("a recording of one sample has no rate")
    return float(1.0 / np.median(np.diff(t)))


def _device_of(rec: Any) -> Any:
    device = rec.meta.get("device") if isinstance(rec.meta, dict) else None
    return device if isinstance(device, dict) and "name" in device else None


def calibrate_recording(
    rec: Any,
    kind: str,
    method: str | None = None,
    *,
    expected_field_ut: float | None = None,
) -> ImuCalibration:
    """Calibrate one sensor from a recording.

    Parameters
    ----------
    rec : Recording
        SI samples (``ahrskit.io.load(path)``).
    kind : {"mag", "accel", "gyro"}
        The sensor.
    method : str, optional
        ``mag``: ``"ellipsoid"`` (default), ``"minmax"`` or ``"diagonal"``; ``accel``:
        ``"ellipsoid"`` (default; six-position / any-orientation still poses), or the
        paper's flat still offsets ``"minmax"`` / ``"mean"`` (eq. 11–12, device flat face
        up); ``gyro``:
        ``"mean"`` (default) or ``"minmax"`` over the detected still segments.
    expected_field_ut : float, optional
        ``mag`` only: local field magnitude, µT.

    Returns
    -------
    ImuCalibration
        Only that sensor corrected; its report in ``quality[kind]``; the recording's device
        configuration when its ``meta["device"]`` holds one.

    Raises
    ------
    UnfitCaptureError
        When the recording cannot determine the fit (the report says why and what to do).
    ValueError
        Unknown kind or method, or no magnetometer data for ``kind="mag"``.
    """
    if kind not in KIND_METHODS:
        raise ValueError(f"unknown calibration kind {kind!r}; expected one of {list(KIND_METHODS)}")
    chosen = DEFAULT_METHODS[kind] if method is None else method
    if chosen not in KIND_METHODS[kind]:
        raise ValueError(
            f"method {chosen!r} does not apply to kind {kind!r}; "
            f"expected one of {KIND_METHODS[kind]}"
        )
    meta = {"source": getattr(rec, "name", ""), "kind": kind, "method": chosen}
    device = _device_of(rec)
    if kind == "mag":
        if rec.mag is None:
            raise ValueError("the recording has no magnetometer data (an MPU6050?)")
        mag = fit_magnetometer(rec.mag, chosen, expected_field_ut=expected_field_ut)
        return ImuCalibration.from_parts(mag=mag, device=device, meta=meta)
    rate = recording_rate_hz(rec)
    if kind == "gyro":
        temps = rec.meta.get("temperature_c") if isinstance(rec.meta, dict) else None
        gyro = fit_gyro_bias(rec.gyr, rec.acc, rate_hz=rate, method=chosen, temperature_c=temps)
        return ImuCalibration.from_parts(gyro=gyro, device=device, meta=meta)
    if chosen == "ellipsoid":
        accel = fit_accelerometer(rec.acc, rec.gyr, rate_hz=rate)
        return ImuCalibration.from_parts(accel=accel, device=device, meta=meta)
    report = check_still_capture(rec.gyr, rec.acc)
    return ImuCalibration(
        accel_offset_m_s2=accel_offset(rec.acc, chosen),
        device=device,
        quality={"accel": report},
        meta=meta,
    )
