"""PX4 ULog (``.ulg``) via ``pyulog`` (extra ``ulog``).

Read: ``sensor_combined`` (``gyro_rad`` rad/s, ``accelerometer_m_s2`` m/s², ``timestamp``
µs), the magnetometer from ``vehicle_magnetometer.magnetometer_ga`` (else
``sensor_mag.x/y/z``), in gauss → µT, and ``vehicle_attitude.q`` as the reference. PX4's
body frame is FRD and its earth frame NED; both are turned into ahrskit's FLU and ENU
(:mod:`ahrskit.io.frames`). The magnetometer and the reference are interpolated onto the
gyro's timestamps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ahrskit.io._common import LoadOptions, fail
from ahrskit.io._merge import merged_recording
from ahrskit.io.frames import FRD_TO_FLU, frd_ned_to_flu_enu
from ahrskit.io.recording import Recording
from ahrskit.io.report import LoadReport

__all__ = ["read"]

GAUSS_TO_UT = 100.0
_MAG_TOPICS = (("vehicle_magnetometer", "magnetometer_ga[{}]"), ("sensor_mag", "{}"))


def _topic(ulog: Any, name: str) -> dict[str, np.ndarray] | None:
    for data in ulog.data_list:
        if data.name == name and data.multi_id == 0:
            return data.data
    return None


def _vectors(data: dict[str, np.ndarray], pattern: str, parts) -> np.ndarray:
    return np.column_stack([data[pattern.format(p)] for p in parts]).astype(np.float64)


def read(path: Path, options: LoadOptions) -> Recording:
    """Read gyro, accelerometer, magnetometer and attitude of a ULog file."""
    from pyulog import ULog

    try:
        with open(path, "rb") as fh:
            ulog = ULog(fh)
    except Exception as exc:  # pyulog raises bare exceptions for damaged files
        raise fail(path, f"not a readable ULog file ({type(exc).__name__}: {exc})") from None
    combined = _topic(ulog, "sensor_combined")
    if combined is None:
        raise fail(path, "no sensor_combined topic (gyro and accelerometer); topics: "
                   f"{', '.join(sorted({d.name for d in ulog.data_list}))}")
    report = LoadReport(str(path), "ulog")
    t = combined["timestamp"] * 1e-6
    gyr = _vectors(combined, "gyro_rad[{}]", range(3)) @ FRD_TO_FLU.T
    acc = _vectors(combined, "accelerometer_m_s2[{}]", range(3)) @ FRD_TO_FLU.T
    report.read = {"gyr": "sensor_combined.gyro_rad [rad/s]",
                   "acc": "sensor_combined.accelerometer_m_s2 [m/s²]"}
    used = {"sensor_combined"}
    mag = None
    for topic, pattern in _MAG_TOPICS:
        data = _topic(ulog, topic)
        if data is not None:
            parts = range(3) if "[" in pattern else "xyz"
            mag = (data["timestamp"] * 1e-6,
                   _vectors(data, pattern, parts) @ FRD_TO_FLU.T * GAUSS_TO_UT)
            report.read["mag"] = f"{topic} [gauss]"
            used.add(topic)
            break
    ref = None
    att = _topic(ulog, "vehicle_attitude")
    if att is not None:
        ref = (att["timestamp"] * 1e-6, frd_ned_to_flu_enu(_vectors(att, "q[{}]", range(4))))
        report.read["quat_ref"] = "vehicle_attitude.q"
        used.add("vehicle_attitude")
    report.assumed.append("PX4 frames FRD/NED turned into ahrskit's FLU/ENU")
    report.ignored = sorted({d.name for d in ulog.data_list} - used)
    return merged_recording(path, "ulog", report, t, gyr, (t, acc), mag, ref)
