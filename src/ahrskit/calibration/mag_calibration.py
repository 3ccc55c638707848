r"""The magnetometer calibration model: hard iron :math:`h` and soft iron :math:`S`.

.. math:: m_c = S\,(m - h)

:math:`m` the measured field (accel/gyro sensor frame, µT), :math:`h` (3,) the hard-iron
offset in µT, :math:`S` (3, 3) the dimensionless soft-iron matrix, :math:`m_c` the calibrated
field. :class:`MagCalibration` holds them, applies them, checks them and exports them; the
fits that produce it are in :mod:`ahrskit.calibration.mag_fit`.

Exports: :meth:`MagCalibration.to_fusion` (Fusion's ``c = S (u − h)``),
:meth:`MagCalibration.to_matlab` (MATLAB ``magcal``: ``C = (D − b)·A`` with row vectors, so
``A = Sᵀ``, ``b = hᵀ``), :meth:`MagCalibration.to_minmax` (offsets and per-axis scales).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit.calibration.quality import QualityReport
from ahrskit.calibration.sanity import (
    MAX_HARD_IRON_UT,
    SOFT_IRON_SINGULAR_VALUES,
    check_matrix_near_identity,
    check_offset,
)
from ahrskit.validation import as_samples

__all__ = ["MagCalibration", "apply_to_samples"]


def _as_vector3(x: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = (
        np.asarray(x, dtype=np.float64).reshape(-1)
        if np.ndim(x) == 2
        else np.asarray(x, dtype=np.float64)
    )
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,); got {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _as_matrix3(x: ArrayLike, name: str) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (3, 3):
        raise ValueError(f"{name} must have shape (3, 3); got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    if abs(np.linalg.det(arr)) < 1e-12:
        raise ValueError(f"{name} is singular; a calibration matrix must be invertible")
    return arr


def _optional_field(x: Any, name: str = "field_ut") -> float | None:
    if x is None:
        return None
    v = float(x)
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive field magnitude in µT; got {x!r}")
    return v


def apply_to_samples(x: ArrayLike, name: str, fn) -> NDArray[np.float64]:
    """Apply ``fn`` to samples (N, 3) or one sample (3,), returning the same shape."""
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape == (3,):
        return fn(as_samples(arr[None, :], name))[0]
    return fn(as_samples(arr, name))


@dataclass(frozen=True, eq=False)
class MagCalibration:
    r"""Magnetometer calibration :math:`m_c = S\,(m - h)`.

    Attributes
    ----------
    hard_iron_ut : ndarray (3,)
        :math:`h`, µT, sensor (accel) frame.
    soft_iron : ndarray (3, 3)
        :math:`S`, dimensionless (symmetric for the ellipsoid fit, diagonal for min/max).
    field_ut : float or None
        Norm of the calibrated field, µT (None when unknown, e.g. after an import).
    method : str
        ``"minmax"``, ``"ellipsoid"``, or where it came from (``"fusion"``, ``"matlab"``, ...).
    report : QualityReport or None
        Quality of the fit (None for imported parameters).
    """

    hard_iron_ut: NDArray[np.float64]
    soft_iron: NDArray[np.float64]
    field_ut: float | None = None
    method: str = "ellipsoid"
    report: QualityReport | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "hard_iron_ut", _as_vector3(self.hard_iron_ut, "hard_iron_ut"))
        object.__setattr__(self, "soft_iron", _as_matrix3(self.soft_iron, "soft_iron"))
        object.__setattr__(self, "field_ut", _optional_field(self.field_ut))
        check_offset(self.hard_iron_ut, "hard_iron_ut", MAX_HARD_IRON_UT, "µT")
        check_matrix_near_identity(self.soft_iron, "soft_iron_unitless", SOFT_IRON_SINGULAR_VALUES)

    @property
    def hard_iron(self) -> NDArray[np.float64]:
        """Alias of :attr:`hard_iron_ut` (µT)."""
        return self.hard_iron_ut

    @classmethod
    def identity(cls) -> MagCalibration:
        """No correction (h = 0, S = I)."""
        return cls(np.zeros(3), np.eye(3), None, "identity")

    def apply(self, mag: ArrayLike) -> NDArray[np.float64]:
        """Calibrated field :math:`S(m-h)`, µT, for ``mag`` (N, 3) or (3,) in µT."""
        return apply_to_samples(mag, "mag", lambda m: (m - self.hard_iron_ut) @ self.soft_iron.T)

    def allclose(self, other: MagCalibration, *, rtol: float = 1e-9, atol: float = 1e-9) -> bool:
        """True when ``h`` and ``S`` of both agree within tolerances."""
        return bool(
            np.allclose(self.hard_iron_ut, other.hard_iron_ut, rtol=rtol, atol=atol)
            and np.allclose(self.soft_iron, other.soft_iron, rtol=rtol, atol=atol)
        )

    # --- JSON -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict, unit in every key (inverse of :meth:`from_dict`)."""
        return {
            "method": self.method,
            "hard_iron_ut": self.hard_iron_ut.tolist(),
            "soft_iron_unitless": self.soft_iron.tolist(),
            "field_ut": self.field_ut,
            "quality": None if self.report is None else self.report.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MagCalibration:
        """Rebuild from :meth:`to_dict` output (``ValueError`` naming a missing key)."""
        if not isinstance(d, dict):
            raise ValueError(f"a magnetometer calibration must be a dict; got {type(d).__name__}")
        for key in ("hard_iron_ut", "soft_iron_unitless"):
            if key not in d:
                raise ValueError(f"magnetometer calibration lacks {key!r}")
        quality = d.get("quality")
        return cls(
            hard_iron_ut=d["hard_iron_ut"],
            soft_iron=d["soft_iron_unitless"],
            field_ut=d.get("field_ut"),
            method=str(d.get("method", "unknown")),
            report=None if quality is None else QualityReport.from_dict(quality),
        )

    # --- exports --------------------------------------------------------------------------
    def to_fusion(self) -> dict[str, list]:
        """Fusion (xioTechnologies) layout: ``c = softIronMatrix · (u − hardIronOffset)``.

        Returns ``{"soft_iron_matrix": S (3×3 nested list), "hard_iron_offset": h (3,)}`` in µT,
        in ahrskit's sensor (accel) frame.
        """
        return {
            "soft_iron_matrix": self.soft_iron.tolist(),
            "hard_iron_offset": self.hard_iron_ut.tolist(),
        }

    @classmethod
    def from_fusion(
        cls, soft_iron_matrix: ArrayLike, hard_iron_offset: ArrayLike, field_ut: float | None = None
    ) -> MagCalibration:
        """Import Fusion's ``softIronMatrix`` (3, 3) and ``hardIronOffset`` (3,) µT."""
        return cls(_as_vector3(hard_iron_offset, "hard_iron_ut"),
                   _as_matrix3(soft_iron_matrix, "soft_iron"), field_ut, "fusion")

    def to_matlab(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """MATLAB ``magcal`` layout ``(A, b)``: ``C = (D − b)·A`` with samples as rows.

        Returns ``A = Sᵀ`` (3, 3) and ``b = hᵀ`` (1, 3) µT.
        """
        return self.soft_iron.T.copy(), self.hard_iron_ut[None, :].copy()

    @classmethod
    def from_matlab(
        cls, a: ArrayLike, b: ArrayLike, field_ut: float | None = None
    ) -> MagCalibration:
        """Import MATLAB ``magcal``'s ``A`` (3, 3) and ``b`` (1, 3) or (3,) µT (``S = Aᵀ``)."""
        return cls(_as_vector3(b, "hard_iron_ut"), np.asarray(a, dtype=np.float64).T, field_ut,
                   "matlab")

    def to_minmax(self) -> dict[str, list]:
        """Offsets and per-axis scales ``c_i = scale_i (u_i − offset_i)``.

        Returns ``{"offset_ut": h (3,), "scale": diag(S) (3,)}``.

        Raises
        ------
        ValueError
            When :math:`S` has off-diagonal terms (a full soft iron has no per-axis form).
        """
        off = self.soft_iron - np.diag(np.diag(self.soft_iron))
        if np.max(np.abs(off)) > 1e-9 * np.max(np.abs(self.soft_iron)):
            raise ValueError(
                "soft_iron has off-diagonal terms; per-axis min/max scales cannot represent it "
                "(export with to_fusion() or to_matlab())"
            )
        return {"offset_ut": self.hard_iron_ut.tolist(), "scale": np.diag(self.soft_iron).tolist()}

    @classmethod
    def from_minmax(
        cls, offset_ut: ArrayLike, scale: ArrayLike, field_ut: float | None = None
    ) -> MagCalibration:
        """Import per-axis offsets (3,) µT and scales (3,)."""
        return cls(_as_vector3(offset_ut, "hard_iron_ut"), np.diag(_as_vector3(scale, "scale")),
                   field_ut, "minmax")

