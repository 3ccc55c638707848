"""Streams of different sensors onto one time base (the gyro's): linear interpolation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ahrskit.io._common import fail
from ahrskit.io.recording import Recording
from ahrskit.io.report import LoadReport

__all__ = ["interp_quat", "interp_vectors", "merged_recording", "overlap"]


def interp_vectors(t: NDArray, t_src: NDArray, v: NDArray) -> NDArray[np.float64]:
    """Each column of ``v`` (sampled at ``t_src``) linearly interpolated at ``t``."""
    v = np.asarray(v, dtype=np.float64)
    return np.column_stack([np.interp(t, t_src, v[:, k]) for k in range(v.shape[1])])


def interp_quat(t: NDArray, t_src: NDArray, q: NDArray) -> NDArray[np.float64]:
    """Quaternions at ``t`` (normalised linear interpolation; NaN outside ``t_src``)."""
    q = np.array(q, dtype=np.float64)
    flip = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0))
    q[1:] *= flip[:, None]  # one hemisphere, so that neighbours interpolate the short way
    out = interp_vectors(t, t_src, q)
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out[(t < t_src[0]) | (t > t_src[-1])] = np.nan
    return out


def overlap(path, t: NDArray, spans: list[tuple[float, float]], report: LoadReport,
            names: str) -> NDArray[np.bool_]:
    """Mask of the samples of ``t`` inside every span; the rest counted in the report."""
    inside = np.ones(t.shape[0], dtype=bool)
    for lo, hi in spans:
        inside &= (t >= lo) & (t <= hi)
    if not inside.any():
        raise fail(path, f"the gyroscope's samples do not overlap the {names} in time")
    note = f"{names} interpolated linearly onto the gyroscope's {int(inside.sum())} timestamps"
    if (~inside).any():
        note += f"; {int((~inside).sum())} gyro samples outside their time span left out"
    report.assumed.append(note)
    return inside


def merged_recording(
    path: Path, fmt: str, report: LoadReport, t: NDArray, gyr: NDArray,
    acc: tuple[NDArray, NDArray], mag: tuple[NDArray, NDArray] | None = None,
    ref: tuple[NDArray, NDArray] | None = None,
) -> Recording:
    """A :class:`Recording` on the gyro's times ``t`` (s) from streams ``(t_x, x)`` (SI).

    The accelerometer and magnetometer are interpolated linearly (gyro samples outside their
    span left out and counted), the reference quaternion by normalised interpolation (NaN
    outside its span).
    """
    spans = [(acc[0][0], acc[0][-1])] + ([(mag[0][0], mag[0][-1])] if mag is not None else [])
    names = "accelerometer" + (" and magnetometer" if mag is not None else "")
    inside = overlap(path, t, spans, report, names) if not _same_times(t, acc, mag) else (
        np.ones(t.shape[0], dtype=bool))
    tt = t[inside]
    mag_v = None if mag is None else interp_vectors(tt, *mag)
    quat = None if ref is None else interp_quat(tt, *ref)
    report.samples = int(tt.size)
    report.count_magnetometer(mag_v, None)
    return Recording(gyr=gyr[inside], acc=interp_vectors(tt, *acc), mag=mag_v, t_s=tt,
                     quat_ref=quat, name=path.stem,
                     meta={"source": str(path), "format": fmt, "device": None,
                           "load_report": report})


def _same_times(t: NDArray, acc: tuple, mag: tuple | None) -> bool:
    streams = [acc] + ([mag] if mag is not None else [])
    return all(s[0].shape == t.shape and np.array_equal(s[0], t) for s in streams)
