r"""The Earth's magnetic field, hard/soft-iron distortion, and disturbance segments.

The field vector in ENU (x east, y north, z up) for magnitude :math:`B`, inclination
:math:`I` (positive when the field dips below the horizon, i.e. northern hemisphere) and
declination :math:`D` (east of true north positive) is

.. math:: b_E = (B \cos I \sin D,\; B \cos I \cos D,\; -B \sin I)

The magnetometer reads, in the sensor (accel) frame,

.. math:: m = S\,(R^T (b_E + d_E) ) + h + d_S

with :math:`R` the sensor-to-ENU rotation, :math:`S` the soft-iron matrix, :math:`h` the
hard-iron offset (µT), :math:`d_E` a disturbance fixed in the earth frame (a magnet on the
table) and :math:`d_S` one fixed to the sensor (a magnet carried along).

Default field: São Paulo, Brazil (the paper is Brazilian), about B = 23 µT and I = −39°
(southern hemisphere: the field points up), from the World Magnetic Model for 2017. The
declination there is about −21°; the default keeps D = 0 so that magnetic and true north
coincide and a simulated yaw equals the heading a filter reports. Pass
``declination_deg`` for tests of declination handling.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ahrskit import quaternion
from ahrskit.conventions import DEG

__all__ = [
    "BRAZIL_FIELD",
    "MagDisturbance",
    "MagneticField",
    "disturbance_field",
]


def _as_vector3(x: ArrayLike, name: str) -> tuple[float, float, float]:
    arr = np.asarray(x, dtype=np.float64).reshape(-1)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be three finite numbers; got {x!r}")
    return float(arr[0]), float(arr[1]), float(arr[2])


def _as_matrix3(x: ArrayLike, name: str) -> tuple[tuple[float, ...], ...]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite 3×3 matrix; got shape {arr.shape}")
    if abs(np.linalg.det(arr)) < 1e-6:
        raise ValueError(f"{name} is singular; a soft-iron matrix must be invertible")
    return tuple(tuple(float(v) for v in row) for row in arr)


_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class MagneticField:
    """Local geomagnetic field and the sensor's iron distortion.

    Attributes
    ----------
    magnitude_ut : float
        Total intensity B, µT (the Earth's field is 22–67 µT).
    inclination_deg : float
        Dip angle I, degrees (positive down, northern hemisphere; −39° in São Paulo).
    declination_deg : float
        Declination D, degrees east of true north.
    hard_iron_ut : tuple of 3 float
        Hard-iron offset h, µT, sensor frame.
    soft_iron : 3×3 tuple
        Soft-iron matrix S (dimensionless), sensor frame; identity means none.
    """

    magnitude_ut: float = 23.0
    inclination_deg: float = -39.0
    declination_deg: float = 0.0
    hard_iron_ut: tuple[float, float, float] = (0.0, 0.0, 0.0)
    soft_iron: tuple[tuple[float, ...], ...] = field(default=_IDENTITY)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.magnitude_ut) and self.magnitude_ut > 0.0):
            raise ValueError(f"magnitude_ut must be positive (µT); got {self.magnitude_ut!r}")
        if not (np.isfinite(self.inclination_deg) and abs(self.inclination_deg) <= 90.0):
            raise ValueError(f"inclination_deg must be in [-90, 90]; got {self.inclination_deg!r}")
        if not np.isfinite(self.declination_deg):
            raise ValueError(f"declination_deg must be finite; got {self.declination_deg!r}")
        object.__setattr__(self, "hard_iron_ut", _as_vector3(self.hard_iron_ut, "hard_iron_ut"))
        object.__setattr__(self, "soft_iron", _as_matrix3(self.soft_iron, "soft_iron"))

    @property
    def earth_ut(self) -> NDArray[np.float64]:
        """Field vector in ENU, µT, shape (3,)."""
        b = self.magnitude_ut
        inc, dec = self.inclination_deg * DEG, self.declination_deg * DEG
        return np.array(
            [
                b * math.cos(inc) * math.sin(dec),
                b * math.cos(inc) * math.cos(dec),
                -b * math.sin(inc),
            ]
        )

    @property
    def soft_iron_matrix(self) -> NDArray[np.float64]:
        """:attr:`soft_iron` as a (3, 3) array."""
        return np.array(self.soft_iron)

    @property
    def hard_iron(self) -> NDArray[np.float64]:
        """:attr:`hard_iron_ut` as a (3,) array, µT."""
        return np.array(self.hard_iron_ut)

    @property
    def is_distorted(self) -> bool:
        """True when hard or soft iron is set."""
        return any(self.hard_iron_ut) or self.soft_iron != _IDENTITY

    def undistorted(self) -> MagneticField:
        """The same field without hard/soft iron."""
        return replace(self, hard_iron_ut=(0.0, 0.0, 0.0), soft_iron=_IDENTITY)

    def with_distortion(
        self, hard_iron_ut: ArrayLike = (0.0, 0.0, 0.0), soft_iron: ArrayLike | None = None
    ) -> MagneticField:
        """The same field with hard iron ``h`` (µT, (3,)) and soft iron ``S`` ((3,3) or (3,))."""
        s = np.eye(3) if soft_iron is None else np.asarray(soft_iron, dtype=np.float64)
        if s.shape == (3,):
            s = np.diag(s)
        return replace(self, hard_iron_ut=tuple(np.asarray(hard_iron_ut, float)),
                       soft_iron=_as_matrix3(s, "soft_iron"))

    def with_random_distortion(
        self,
        rng: np.random.Generator,
        *,
        hard_iron_max_ut: float = 30.0,
        scale_range: tuple[float, float] = (0.9, 1.1),
        off_diagonal_max: float = 0.0,
    ) -> MagneticField:
        """A random distortion, as in the paper's calibration scenario.

        Hard iron uniform in ±``hard_iron_max_ut`` per axis (µT); diagonal soft iron uniform in
        ``scale_range``; with ``off_diagonal_max`` > 0 a full symmetric S whose off-diagonal
        terms are uniform in ±``off_diagonal_max`` (for ellipsoid-fit tests).
        """
        hard = rng.uniform(-hard_iron_max_ut, hard_iron_max_ut, 3)
        s = np.diag(rng.uniform(scale_range[0], scale_range[1], 3))
        if off_diagonal_max > 0.0:
            upper = np.triu(rng.uniform(-off_diagonal_max, off_diagonal_max, (3, 3)), 1)
            s = s + upper + upper.T
        return self.with_distortion(hard, s)

    def sensor_ut(
        self, quat: ArrayLike, earth_disturbance_ut: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        r"""Distorted field in the sensor frame, µT (N, 3): :math:`S R^T (b_E + d_E) + h`.

        Parameters
        ----------
        quat : array_like (N, 4)
            Sensor-to-ENU orientation.
        earth_disturbance_ut : ndarray (N, 3), optional
            Extra field fixed in ENU, µT.
        """
        quat = np.asarray(quat, dtype=np.float64)
        earth = np.broadcast_to(self.earth_ut, (quat.shape[0], 3))
        if earth_disturbance_ut is not None:
            earth = earth + earth_disturbance_ut
        body = quaternion.rotate(quaternion.conjugate(quat), earth)
        return body @ self.soft_iron_matrix.T + self.hard_iron

    def to_dict(self) -> dict:
        """JSON-able dict of the fields."""
        return {
            "magnitude_ut": self.magnitude_ut,
            "inclination_deg": self.inclination_deg,
            "declination_deg": self.declination_deg,
            "hard_iron_ut": list(self.hard_iron_ut),
            "soft_iron": [list(r) for r in self.soft_iron],
        }


#: The default: São Paulo-like field (B = 23 µT, I = −39°, D = 0).
BRAZIL_FIELD = MagneticField()


@dataclass(frozen=True)
class MagDisturbance:
    """An extra magnetic field over a time span (a magnet nearby).

    Attributes
    ----------
    start_s, stop_s : float
        Span, s.
    field_ut : tuple of 3 float
        Added field, µT, in ``frame``.
    frame : str
        ``"earth"`` (fixed in ENU, e.g. a magnet on the table; passes through the soft iron)
        or ``"sensor"`` (moves with the device, like extra hard iron).
    ramp_s : float
        Raised-cosine fade in and out, s (0 = step).
    """

    start_s: float
    stop_s: float
    field_ut: tuple[float, float, float]
    frame: str = "earth"
    ramp_s: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "field_ut", _as_vector3(self.field_ut, "field_ut"))
        if self.frame not in ("earth", "sensor"):
            raise ValueError(f"disturbance frame must be 'earth' or 'sensor'; got {self.frame!r}")
        if not (self.stop_s > self.start_s and self.ramp_s >= 0.0):
            raise ValueError("a disturbance needs stop_s > start_s and ramp_s ≥ 0 (s)")

    def envelope(self, t_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Weight 0..1 of the disturbance at times ``t_s`` (N,)."""
        inside = (t_s >= self.start_s) & (t_s <= self.stop_s)
        w = inside.astype(np.float64)
        if self.ramp_s > 0.0:
            rise = np.clip((t_s - self.start_s) / self.ramp_s, 0.0, 1.0)
            fall = np.clip((self.stop_s - t_s) / self.ramp_s, 0.0, 1.0)
            w *= 0.5 * (1.0 - np.cos(math.pi * np.minimum(rise, fall)))
        return w


def disturbance_field(
    t_s: NDArray[np.float64], disturbances: Sequence[MagDisturbance], frame: str
) -> NDArray[np.float64] | None:
    """Sum (N, 3) µT of the disturbances of ``frame`` at times ``t_s``; None when there are none."""
    chosen = [d for d in disturbances if d.frame == frame]
    if not chosen:
        return None
    total = np.zeros((t_s.shape[0], 3))
    for d in chosen:
        total += d.envelope(t_s)[:, None] * np.asarray(d.field_ut)
    return total
