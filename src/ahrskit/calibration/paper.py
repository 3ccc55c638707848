r"""The paper's calibration procedure (COBEM 2017, eq. 9–13), with checks of each capture.

Captures: a **still** capture (the paper: 100 samples, device flat, face up, not moving), then
two **rotation** captures for the magnetometer: 20 s of a full turn about the sensor Z axis,
then 20 s about Y.

* Gyro offset, eq. 11: :math:`b_{g,i} = (\max_i + \min_i)/2` over the still samples.
* Accelerometer offset, eq. 11–12: the same, except that z keeps its +1 g:
  :math:`b_{a,z} = (\max_z + \min_z)/2 - g` (device flat face up).
* Magnetometer, eq. 9: hard iron :math:`h_i = (\max_i + \min_i)/2` over both rotations
  concatenated; eq. 10: half-ranges :math:`r_i = (\max_i - \min_i)/2`.
* Eq. 13 as printed multiplies the centred reading by :math:`r_i`, which does not normalise
  the axes (it scales them by the very spread it should remove). **Erratum**: we use the usual
  min/max soft-iron scale :math:`s_i = \bar r / r_i` with :math:`\bar r = (r_x + r_y + r_z)/3`,
  so that every axis spans the same range :math:`\pm\bar r`.

``method="mean"`` replaces (max + min)/2 of the still capture by the mean (the paper's choice
is the default). Either way spike rows (a corrupt sample far from its neighbours,
:mod:`ahrskit.calibration.robust`) are left out first and counted in the still report's
``n_rejected_rows``.

Checks (each issues a :class:`CaptureWarning`, thresholds in :class:`CaptureLimits`): the device
moved during the still capture (gyro or accelerometer-norm spread), it was not flat face up, a
rotation swept too little of the circle (azimuth of the field in the rotation plane, and the
gyro-integrated angle when the rate is known).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.calibration.imu import ImuCalibration
from ahrskit.calibration.magnetometer import fit_magnetometer
from ahrskit.calibration.quality import CaptureWarning, MagLimits, QualityReport
from ahrskit.calibration.robust import spike_rows
from ahrskit.conventions import STANDARD_GRAVITY_M_S2
from ahrskit.validation import as_samples, check_rate

__all__ = [
    "OFFSET_METHODS",
    "Capture",
    "CaptureLimits",
    "accel_offset",
    "azimuth_coverage_rad",
    "calibrate_paper",
    "check_rotation_capture",
    "check_still_capture",
    "gyro_offset",
]

OFFSET_METHODS = ("minmax", "mean")
#: Norm residual (std, % of the field) beyond which the paper's magnetometer fit is doubtful.
PAPER_MAX_NORM_STD_PERCENT = 5.0
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class CaptureLimits:
    """Thresholds of the capture checks.

    Attributes
    ----------
    max_gyr_std_rad_s : float
        Still capture: per-axis gyro standard deviation beyond which the device moved
        (default 0.02 rad/s ≈ 1.1 °/s).
    max_acc_norm_std_m_s2 : float
        Still capture: standard deviation of the norm of the specific force beyond which
        the device moved (default 0.1 m/s²).
    max_tilt_rad : float
        Still capture: angle between the mean specific force and +z beyond which the device is
        not flat face up (default 10° = 0.175 rad; eq. 12 assumes flat).
    min_azimuth_coverage_rad : float
        Rotation: least arc of the field's azimuth in the rotation plane (default 300°).
    min_gyro_angle_rad : float
        Rotation: least gyro-integrated angle about the rotation axis (default 330°).
    """

    max_gyr_std_rad_s: float = 0.02
    max_acc_norm_std_m_s2: float = 0.1
    max_tilt_rad: float = float(np.radians(10.0))
    min_azimuth_coverage_rad: float = float(np.radians(300.0))
    min_gyro_angle_rad: float = float(np.radians(330.0))


@dataclass(frozen=True)
class Capture:
    """SI samples of one capture: gyr (N, 3) rad/s, acc (N, 3) m/s², mag (N, 3) µT or None,
    and the rate in Hz when known."""

    gyr: NDArray[np.float64]
    acc: NDArray[np.float64]
    mag: NDArray[np.float64] | None
    rate_hz: float | None

    @classmethod
    def of(cls, obj: Any, name: str, rate_hz: float | None = None) -> Capture:
        """From a Recording, SiSamples, SimCapture (its ``.si()``), a dict or a (gyr, acc, mag)
        tuple."""
        if hasattr(obj, "si") and callable(obj.si) and not hasattr(obj, "gyr"):
            rate = rate_hz if rate_hz is not None else _rate_of(obj)
            return cls.of(obj.si(), name, rate)
        if isinstance(obj, dict):
            gyr, acc, mag = obj.get("gyr"), obj.get("acc"), obj.get("mag")
            rate = rate_hz if rate_hz is not None else obj.get("rate_hz")
        elif isinstance(obj, tuple | list):
            if len(obj) not in (2, 3):
                raise ValueError(f"{name}: a tuple capture is (gyr, acc) or (gyr, acc, mag)")
            gyr, acc, mag = (*obj, None)[:3]
            rate = rate_hz
        else:
            gyr, acc, mag = getattr(obj, "gyr", None), getattr(obj, "acc", None), None
            mag = getattr(obj, "mag", None)
            rate = rate_hz if rate_hz is not None else _rate_of(obj)
        if gyr is None or acc is None:
            raise ValueError(f"{name} needs gyr (rad/s) and acc (m/s²) samples")
        g = as_samples(gyr, f"{name}.gyr")
        a = as_samples(acc, f"{name}.acc", g.shape[0])
        m = None if mag is None else as_samples(mag, f"{name}.mag", g.shape[0])
        return cls(g, a, m, None if rate is None else check_rate(rate))


def _rate_of(obj: Any) -> float | None:
    rate = getattr(obj, "rate_hz", None)
    if rate is not None:
        return float(rate)
    t = getattr(obj, "t_s", None)
    if t is not None and len(t) > 1:
        return float(1.0 / np.median(np.diff(np.asarray(t, dtype=np.float64))))
    return None


def _offset(x: NDArray[np.float64], method: str) -> NDArray[np.float64]:
    if method not in OFFSET_METHODS:
        raise ValueError(f"unknown offset method {method!r}; expected one of {OFFSET_METHODS}")
    x = x[~spike_rows(x)]  # a corrupt row moves a min, a max and a mean
    if method == "mean":
        return x.mean(axis=0)
    return 0.5 * (x.max(axis=0) + x.min(axis=0))


def gyro_offset(gyr: Any, method: str = "minmax") -> NDArray[np.float64]:
    """Eq. 11: gyro offset (3,) rad/s from still samples (N, 3) rad/s."""
    return _offset(as_samples(gyr, "gyr"), method)


def accel_offset(
    acc: Any, method: str = "minmax", gravity_m_s2: float = STANDARD_GRAVITY_M_S2
) -> NDArray[np.float64]:
    """Eq. 11–12: accelerometer offset (3,) m/s² from still samples, device flat face up."""
    off = _offset(as_samples(acc, "acc"), method)
    off[2] -= gravity_m_s2
    return off


def check_still_capture(gyr: Any, acc: Any, limits: CaptureLimits | None = None) -> QualityReport:
    """Check a still capture; a :class:`CaptureWarning` for each problem found."""
    lim = limits if limits is not None else CaptureLimits()
    g = as_samples(gyr, "gyr")
    a = as_samples(acc, "acc", g.shape[0])
    spikes = spike_rows(g, a)
    g, a = g[~spikes], a[~spikes]
    gyr_std = float(np.max(np.std(g, axis=0)))
    norm = np.linalg.norm(a, axis=1)
    acc_std = float(np.std(norm))
    mean = a.mean(axis=0)
    tilt = float(np.arccos(np.clip(mean[2] / np.linalg.norm(mean), -1.0, 1.0)))
    metrics = {
        "n_samples": float(g.shape[0] + spikes.sum()),
        "n_rejected_rows": float(spikes.sum()),
        "gyr_std_rad_s": gyr_std,
        "acc_norm_std_m_s2": acc_std,
        "tilt_rad": tilt,
    }
    advice = []
    if gyr_std > lim.max_gyr_std_rad_s:
        advice.append(
            f"the device moved during the still capture (gyro std {gyr_std:.3g} rad/s > "
            f"{lim.max_gyr_std_rad_s:.3g} rad/s): put it on a table and do not touch it"
        )
    if acc_std > lim.max_acc_norm_std_m_s2:
        advice.append(
            f"the device moved during the still capture (|acc| std {acc_std:.3g} m/s² > "
            f"{lim.max_acc_norm_std_m_s2:.3g} m/s²): avoid vibration and touching"
        )
    if tilt > lim.max_tilt_rad:
        advice.append(
            f"the device is tilted {np.degrees(tilt):.0f}° from flat face up; eq. 12 assumes "
            "z up: lay it flat, face up"
        )
    return _finish("still", metrics, advice, "The still capture is good.")


def azimuth_coverage_rad(mag: NDArray[np.float64], axis: str, center: NDArray[np.float64]) -> float:
    """Arc (rad, 0..2π) swept by the field's azimuth in the plane normal to sensor ``axis``.

    The arc is 2π minus the largest gap between the sorted azimuths of ``mag − center``.
    """
    k = _AXIS_INDEX[axis]
    i, j = [c for c in range(3) if c != k]
    v = mag - center
    az = np.sort(np.arctan2(v[:, j], v[:, i]))
    if az.size < 2:
        return 0.0
    gaps = np.diff(np.concatenate([az, [az[0] + 2 * np.pi]]))
    return float(2 * np.pi - np.max(gaps))


def check_rotation_capture(
    mag: Any,
    axis: str,
    *,
    center_ut: NDArray[np.float64],
    gyr: Any = None,
    rate_hz: float | None = None,
    gyro_offset_rad_s: NDArray[np.float64] | None = None,
    limits: CaptureLimits | None = None,
) -> QualityReport:
    """Check a rotation capture about sensor ``axis`` ("z" or "y"); warns when it is short."""
    lim = limits if limits is not None else CaptureLimits()
    axis = str(axis).lower()
    if axis not in _AXIS_INDEX:
        raise ValueError(f"axis must be 'x', 'y' or 'z'; got {axis!r}")
    m = as_samples(mag, "mag")
    arc = azimuth_coverage_rad(m, axis, np.asarray(center_ut, dtype=np.float64))
    metrics = {"n_samples": float(m.shape[0]), "azimuth_coverage_rad": arc}
    advice = []
    if arc < lim.min_azimuth_coverage_rad:
        advice.append(
            f"the field swept only {np.degrees(arc):.0f}° about {axis.upper()} (need "
            f"{np.degrees(lim.min_azimuth_coverage_rad):.0f}°): make a full turn about "
            f"{axis.upper()}"
        )
    if gyr is not None and rate_hz is not None:
        g = as_samples(gyr, "gyr", m.shape[0])
        bias = np.zeros(3) if gyro_offset_rad_s is None else gyro_offset_rad_s
        angle = float(abs(np.sum(g[:, _AXIS_INDEX[axis]] - bias[_AXIS_INDEX[axis]]) / rate_hz))
        metrics["gyro_angle_rad"] = angle
        if angle < lim.min_gyro_angle_rad:
            advice.append(
                f"the gyro measured a turn of only {np.degrees(angle):.0f}° about "
                f"{axis.upper()} (need {np.degrees(lim.min_gyro_angle_rad):.0f}°): turn a full "
                "circle"
            )
    return _finish(
        f"rotation_{axis}", metrics, advice, f"The rotation about {axis.upper()} is good."
    )


def _finish(kind: str, metrics, advice, good: str) -> QualityReport:
    for a in advice:
        warnings.warn(a, CaptureWarning, stacklevel=3)
    if advice:
        title = kind.replace("rotation_", "rotation about ").replace("about x", "about X")
        title = title.replace("about y", "about Y").replace("about z", "about Z")
        verdict = f"The {title} capture is unfit."
        return QualityReport(kind, "paper", False, verdict, tuple(advice), metrics)
    return QualityReport(kind, "paper", True, good, (), metrics)


def calibrate_paper(
    still: Any,
    rot_z: Any,
    rot_y: Any,
    *,
    method: str = "minmax",
    mag_method: str = "minmax",
    rate_hz: float | None = None,
    expected_field_ut: float | None = None,
    gravity_m_s2: float = STANDARD_GRAVITY_M_S2,
    limits: CaptureLimits | None = None,
    device: Any = None,
) -> ImuCalibration:
    """The paper's whole procedure in one call (see the module docstring).

    Parameters
    ----------
    still, rot_z, rot_y : Recording, SiSamples, SimCapture, dict or (gyr, acc, mag) tuple
        SI samples of the still capture and of the rotations about Z and Y (``mag`` µT needed
        in the rotations; ``rot_y`` may lack it only if the device has no magnetometer, in
        which case no magnetometer calibration is made).
    method : {"minmax", "mean"}
        Offsets of the still capture: the paper's (max + min)/2 or the mean.
    mag_method : {"minmax", "diagonal"}
        The paper's min/max hard and soft iron (eq. 9–10, 13 with the erratum), or the
        axis-aligned ellipsoid fit, which the same two rotations determine without min/max's
        inclination bias (see :mod:`ahrskit.calibration.magnetometer`).
    rate_hz : float, optional
        Sample rate (Hz) for the gyro-angle check, when the captures do not carry it.
    expected_field_ut : float, optional
        Local field magnitude, µT: the calibrated norm (else the mean half-range).
    gravity_m_s2 : float
        The +1 g kept on z (eq. 12).
    limits : CaptureLimits, optional
        Thresholds of the capture checks.
    device : DeviceConfig, optional
        Stored in the calibration.

    Returns
    -------
    ImuCalibration
        ``quality`` holds the reports ``"still"``, ``"rotation_z"``, ``"rotation_y"`` and
        ``"mag"``. Unfit captures issue a :class:`CaptureWarning` (the result is still returned).
    """
    lim = limits if limits is not None else CaptureLimits()
    s = Capture.of(still, "still", rate_hz)
    rz = Capture.of(rot_z, "rot_z", rate_hz)
    ry = Capture.of(rot_y, "rot_y", rate_hz)
    quality = {"still": check_still_capture(s.gyr, s.acc, lim)}
    b_g = gyro_offset(s.gyr, method)
    b_a = accel_offset(s.acc, method, gravity_m_s2)
    mag_cal = None
    if rz.mag is not None and ry.mag is not None:
        mag_cal = _paper_mag(rz, ry, b_g, expected_field_ut, lim, quality, mag_method)
    return ImuCalibration(
        gyro_offset_rad_s=b_g,
        accel_offset_m_s2=b_a,
        mag=mag_cal,
        device=device,
        quality=quality,
        meta={
            "procedure": "paper (COBEM 2017 eq. 9-13, eq. 13 erratum)",
            "offsets": method,
            "mag_method": mag_method,
        },
    )


def _paper_mag(rz: Capture, ry: Capture, b_g, expected, lim, quality, mag_method):
    both = np.concatenate([rz.mag, ry.mag])
    center = 0.5 * (both.max(axis=0) + both.min(axis=0))
    for cap, axis in ((rz, "z"), (ry, "y")):
        quality[f"rotation_{axis}"] = check_rotation_capture(
            cap.mag,
            axis,
            center_ut=center,
            gyr=cap.gyr,
            rate_hz=cap.rate_hz,
            gyro_offset_rad_s=b_g,
            limits=lim,
        )
    if mag_method not in ("minmax", "diagonal"):
        raise ValueError(f"mag_method must be 'minmax' or 'diagonal'; got {mag_method!r}")
    # Two circles: the coverage is low by design, and the AK8963's noise alone is ~2 % of a
    # 23 µT field, so the norm residual is judged at 5 % (min/max's inclination bias shows).
    mag_cal = fit_magnetometer(
        both,
        mag_method,
        expected_field_ut=expected,
        limits=MagLimits(max_norm_std_percent=PAPER_MAX_NORM_STD_PERCENT),
        strict=False,
    )
    quality["mag"] = mag_cal.report
    return mag_cal
