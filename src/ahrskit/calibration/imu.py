r"""The calibration of a whole IMU, applied to samples and stored as JSON.

The model, stated once (sensor/accel frame, SI units):

.. math::

    \omega_c = \omega - b_g, \qquad a_c = M_a\,(a - b_a), \qquad m_c = S\,(m - h)

:math:`\omega` angular rate (rad/s) and :math:`b_g` its offset (``gyro_offset_rad_s``);
:math:`a` specific force (m/s²), :math:`b_a` its offset (``accel_offset_m_s2``), :math:`M_a` the
dimensionless scale/misalignment matrix (``accel_matrix``, identity unless a six-position
calibration was made); :math:`m` the magnetic field (µT), :math:`h` the hard iron and :math:`S`
the soft iron (:class:`~ahrskit.calibration.magnetometer.MagCalibration`). With a gyro
temperature slope :math:`k` (rad/s/°C) and reference :math:`T_0`,
:math:`b_g(T) = b_g + k\,(T - T_0)`.

JSON layout (``"format": "ahrskit-calibration"``, ``"version": 1``), unit in every key::

    {"format": "ahrskit-calibration", "version": 1,
     "gyro_offset_rad_s": [3], "gyro_temp_coeff_rad_s_per_c": [3] | null,
     "gyro_temp_ref_c": float | null,
     "accel_offset_m_s2": [3], "accel_matrix_unitless": [[3], [3], [3]],
     "mag": {"method", "hard_iron_ut", "soft_iron_unitless", "field_ut", "quality"} | null,
     "device": DeviceConfig.to_dict() | null,
     "quality": {"gyro": report, "accel": report, ...},
     "meta": {...}}
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit.calibration.accelerometer import AccelCalibration
from ahrskit.calibration.gyroscope import GyroCalibration, bias_at
from ahrskit.calibration.mag_calibration import (
    MagCalibration,
    _as_matrix3,
    _as_vector3,
    apply_to_samples,
)
from ahrskit.calibration.quality import QualityReport
from ahrskit.calibration.sanity import (
    ACCEL_MATRIX_SINGULAR_VALUES,
    MAX_ACCEL_OFFSET_M_S2,
    MAX_GYRO_OFFSET_RAD_S,
    check_matrix_near_identity,
    check_offset,
)

__all__ = ["FORMAT", "VERSION", "ImuCalibration", "as_calibration"]

FORMAT = "ahrskit-calibration"
VERSION = 1
_KEYS = {
    "format",
    "version",
    "gyro_offset_rad_s",
    "gyro_temp_coeff_rad_s_per_c",
    "gyro_temp_ref_c",
    "accel_offset_m_s2",
    "accel_matrix_unitless",
    "mag",
    "device",
    "quality",
    "meta",
}


def _device_dict(device: Any) -> dict[str, Any] | None:
    if device is None:
        return None
    if isinstance(device, dict):
        from ahrskit.sensors import DeviceConfig

        return DeviceConfig.from_dict(device).to_dict()  # validates
    if hasattr(device, "to_dict"):
        return dict(device.to_dict())
    raise ValueError(f"device must be a DeviceConfig or its dict; got {type(device).__name__}")


@dataclass(frozen=True, eq=False)
class ImuCalibration:
    """Calibration of gyro, accelerometer and magnetometer (see the module docstring).

    Attributes
    ----------
    gyro_offset_rad_s : ndarray (3,)
        :math:`b_g`, rad/s.
    accel_offset_m_s2 : ndarray (3,)
        :math:`b_a`, m/s².
    accel_matrix : ndarray (3, 3)
        :math:`M_a`, dimensionless (identity by default).
    mag : MagCalibration or None
        Hard and soft iron; None leaves the magnetometer uncorrected.
    gyro_temp_coeff_rad_s_per_c : ndarray (3,) or None
        :math:`k`, rad/s per °C.
    gyro_temp_ref_c : float or None
        :math:`T_0`, °C.
    device : dict or None
        :meth:`ahrskit.sensors.DeviceConfig.to_dict` of the device calibrated, when known.
    quality : dict[str, QualityReport]
        Reports by part (``"gyro"``, ``"accel"``, ``"still"``, ``"rotation_z"``, ...).
    meta : dict
        Free JSON-able information (source file, date, procedure).
    """

    gyro_offset_rad_s: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    accel_offset_m_s2: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    accel_matrix: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))
    mag: MagCalibration | None = None
    gyro_temp_coeff_rad_s_per_c: NDArray[np.float64] | None = None
    gyro_temp_ref_c: float | None = None
    device: dict[str, Any] | None = None
    quality: dict[str, QualityReport] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "gyro_offset_rad_s", _as_vector3(self.gyro_offset_rad_s, "gyro_offset_rad_s"))
        set_(self, "accel_offset_m_s2", _as_vector3(self.accel_offset_m_s2, "accel_offset_m_s2"))
        set_(self, "accel_matrix", _as_matrix3(self.accel_matrix, "accel_matrix"))
        self._check_plausible()
        if self.mag is not None and not isinstance(self.mag, MagCalibration):
            raise ValueError(f"mag must be a MagCalibration; got {type(self.mag).__name__}")
        if (self.gyro_temp_coeff_rad_s_per_c is None) != (self.gyro_temp_ref_c is None):
            raise ValueError(
                "give both gyro_temp_coeff_rad_s_per_c and gyro_temp_ref_c, or neither"
            )
        if self.gyro_temp_coeff_rad_s_per_c is not None:
            coeff = _as_vector3(self.gyro_temp_coeff_rad_s_per_c, "gyro_temp_coeff_rad_s_per_c")
            set_(self, "gyro_temp_coeff_rad_s_per_c", coeff)
            set_(self, "gyro_temp_ref_c", float(self.gyro_temp_ref_c))  # type: ignore[arg-type]  # both or neither, checked above
        set_(self, "device", _device_dict(self.device))

    def _check_plausible(self) -> None:
        """Refuse parameters no MPU could need (:mod:`ahrskit.calibration.sanity`)."""
        check_offset(self.gyro_offset_rad_s, "gyro_offset_rad_s", MAX_GYRO_OFFSET_RAD_S, "rad/s")
        check_offset(self.accel_offset_m_s2, "accel_offset_m_s2", MAX_ACCEL_OFFSET_M_S2, "m/s²")
        check_matrix_near_identity(
            self.accel_matrix, "accel_matrix_unitless", ACCEL_MATRIX_SINGULAR_VALUES
        )

    # --- building -------------------------------------------------------------------------
    @classmethod
    def from_parts(
        cls,
        gyro: GyroCalibration | None = None,
        accel: AccelCalibration | None = None,
        mag: MagCalibration | None = None,
        *,
        device: Any = None,
        meta: dict[str, Any] | None = None,
    ) -> ImuCalibration:
        """Combine the results of :func:`fit_gyro_bias`, :func:`fit_accelerometer` and
        :func:`fit_magnetometer` (any may be None: that sensor stays uncorrected)."""
        kwargs: dict[str, Any] = {"mag": mag, "device": device, "meta": dict(meta or {})}
        quality: dict[str, QualityReport] = {}
        if gyro is not None:
            kwargs["gyro_offset_rad_s"] = gyro.bias_rad_s
            kwargs["gyro_temp_coeff_rad_s_per_c"] = gyro.temp_coeff_rad_s_per_c
            kwargs["gyro_temp_ref_c"] = gyro.temp_ref_c
            if gyro.report is not None:
                quality["gyro"] = gyro.report
        if accel is not None:
            kwargs["accel_offset_m_s2"] = accel.offset_m_s2
            kwargs["accel_matrix"] = accel.matrix
            if accel.report is not None:
                quality["accel"] = accel.report
        if mag is not None and mag.report is not None:
            quality["mag"] = mag.report
        return cls(quality=quality, **kwargs)

    # --- applying -------------------------------------------------------------------------
    def apply(
        self,
        gyr: ArrayLike | None = None,
        acc: ArrayLike | None = None,
        mag: ArrayLike | None = None,
        *,
        temperature_c: ArrayLike | None = None,
    ) -> tuple[NDArray[np.float64] | None, NDArray[np.float64] | None, NDArray[np.float64] | None]:
        """Calibrated ``(gyr, acc, mag)``; each (N, 3) or (3,) in SI units, None stays None.

        ``temperature_c`` (°C, scalar or (N,)) is used only with a gyro temperature slope.
        Without a magnetometer calibration ``mag`` is returned unchanged (as float64).
        """
        gyr_c = acc_c = mag_c = None
        if gyr is not None:
            bias = bias_at(
                self.gyro_offset_rad_s,
                self.gyro_temp_coeff_rad_s_per_c,
                self.gyro_temp_ref_c,
                temperature_c,
            )
            gyr_c = apply_to_samples(gyr, "gyr", lambda g: g - bias)
        if acc is not None:
            acc_c = apply_to_samples(
                acc, "acc", lambda a: (a - self.accel_offset_m_s2) @ self.accel_matrix.T
            )
        if mag is not None:
            if self.mag is None:
                mag_c = apply_to_samples(mag, "mag", lambda m: m.copy())
            else:
                mag_c = self.mag.apply(mag)
        return gyr_c, acc_c, mag_c

    def apply_counts(
        self,
        cfg: Any,
        gyr_counts: ArrayLike,
        acc_counts: ArrayLike,
        mag_counts: ArrayLike | None = None,
        *,
        temperature_c: ArrayLike | None = None,
    ):
        """Convert raw counts with :func:`ahrskit.sensors.counts_to_si`, then :meth:`apply`.

        Returns the calibrated ``(gyr, acc, mag)`` (rad/s, m/s², µT in the accel frame).
        """
        from ahrskit.sensors import counts_to_si

        si = counts_to_si(cfg, gyr_counts, acc_counts, mag_counts)
        return self.apply(si.gyr, si.acc, si.mag, temperature_c=temperature_c)

    # --- JSON -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict (see the module docstring)."""
        coeff = self.gyro_temp_coeff_rad_s_per_c
        return {
            "format": FORMAT,
            "version": VERSION,
            "gyro_offset_rad_s": self.gyro_offset_rad_s.tolist(),
            "gyro_temp_coeff_rad_s_per_c": None if coeff is None else coeff.tolist(),
            "gyro_temp_ref_c": self.gyro_temp_ref_c,
            "accel_offset_m_s2": self.accel_offset_m_s2.tolist(),
            "accel_matrix_unitless": self.accel_matrix.tolist(),
            "mag": None if self.mag is None else self.mag.to_dict(),
            "device": self.device,
            "quality": {k: r.to_dict() for k, r in self.quality.items()},
            "meta": self.meta,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ImuCalibration:
        """Rebuild from :meth:`to_dict` output; wrong format, version or keys raise ValueError."""
        if not isinstance(d, dict):
            raise ValueError(f"a calibration must be a JSON object; got {type(d).__name__}")
        if d.get("format") != FORMAT:
            raise ValueError(f"not an ahrskit calibration (format {d.get('format')!r})")
        if d.get("version") != VERSION:
            raise ValueError(
                f"unsupported calibration version {d.get('version')!r}; "
                f"this ahrskit reads version {VERSION}"
            )
        unknown = sorted(set(d) - _KEYS)
        if unknown:
            raise ValueError(f"unknown calibration keys {unknown}; allowed: {sorted(_KEYS)}")
        for key in ("gyro_offset_rad_s", "accel_offset_m_s2"):
            if key not in d:
                raise ValueError(f"calibration lacks {key!r}")
        return cls(
            gyro_offset_rad_s=d["gyro_offset_rad_s"],
            accel_offset_m_s2=d["accel_offset_m_s2"],
            accel_matrix=d.get("accel_matrix_unitless", np.eye(3)),
            mag=None if d.get("mag") is None else MagCalibration.from_dict(d["mag"]),
            gyro_temp_coeff_rad_s_per_c=d.get("gyro_temp_coeff_rad_s_per_c"),
            gyro_temp_ref_c=d.get("gyro_temp_ref_c"),
            device=d.get("device"),
            quality={k: QualityReport.from_dict(v) for k, v in (d.get("quality") or {}).items()},
            meta=dict(d.get("meta") or {}),
        )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the JSON file; returns its path."""
        p = Path(path)
        p.write_text(json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n", encoding="utf-8")
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ImuCalibration:
        """Read a JSON file written by :meth:`save`."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"cannot read calibration file {p}: {exc.strerror}") from None
        try:
            d = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{p} is not valid JSON: {exc}") from None
        try:
            return cls.from_dict(d)
        except ValueError as exc:
            raise ValueError(f"{p}: {exc}") from None


def as_calibration(obj: Any) -> ImuCalibration:
    """An :class:`ImuCalibration` from itself, a JSON path, its dict, or one sensor's result.

    Accepts an ``ImuCalibration``; a ``str`` or path of a JSON file (:meth:`ImuCalibration.save`);
    the dict of :meth:`ImuCalibration.to_dict`; a ``MagCalibration``, ``GyroCalibration`` or
    ``AccelCalibration`` (the other sensors stay uncorrected).
    """
    if isinstance(obj, ImuCalibration):
        return obj
    if isinstance(obj, str | os.PathLike):
        return ImuCalibration.load(obj)
    if isinstance(obj, dict):
        return ImuCalibration.from_dict(obj)
    if isinstance(obj, MagCalibration):
        return ImuCalibration.from_parts(mag=obj)
    if isinstance(obj, GyroCalibration):
        return ImuCalibration.from_parts(gyro=obj)
    if isinstance(obj, AccelCalibration):
        return ImuCalibration.from_parts(accel=obj)
    raise ValueError(
        "calibration must be an ImuCalibration, a JSON file path, its dict, or a Mag/Gyro/Accel"
        f"Calibration; got {type(obj).__name__}"
    )
