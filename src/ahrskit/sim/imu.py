r"""IMU error model and the simulated chip: true motion → raw int16 counts.

Measurement model (sensor frame, per sample k):

.. math::

    ω_k &= (I + \mathrm{diag}(s_g))\,ω^{true}_k + b_g + β_k + n_{g,k} \\
    f_k &= (I + \mathrm{diag}(s_a))\,R_k^T (a^{free}_k + [0, 0, g]) + b_a + n_{a,k} \\
    m_k &= S\,R_k^T (b_E + d_{E,k}) + h + d_{S,k} + n_{m,k}

with :math:`R_k` the sensor-to-ENU rotation, :math:`b_g, b_a` constant biases,
:math:`β_k` a gyro bias random walk (:math:`β_k = β_{k-1} + σ_β \sqrt{Δt}\,w_k`, the rate
random walk), and white noises :math:`n`. Optionally the gyro and accelerometer biases also
carry a bias instability (flicker-like, a sum of Gauss-Markov processes) and the
accelerometer bias a random walk (:mod:`ahrskit.sim.noise`, with their Allan deviations).
Then the readings are quantised as the chip does (rounded to counts, clipped to int16 or to
the AK8963 range), the field in the AK8963's own axes with its ASA applied.

**Bandwidth assumption.** A noise density :math:`N` (unit/√Hz) is read as the intensity of
a continuous white noise, so the white noise per sample has standard deviation

.. math:: σ = N \sqrt{f_s} = N / \sqrt{Δt}

(:func:`white_noise_std`). This is how the filters' presets read a density (gyro:
integrated-angle variance :math:`Q = N^2 Δt` per step; the simulated angle error per step has
exactly that variance) and the convention of Kalibr/VQF. It also reproduces the datasheets'
own "total RMS noise" at DLPFCFG = 2 (about 100 Hz bandwidth): 0.005 °/s/√Hz × √100 Hz =
0.05 °/s rms for the MPU6050, 0.01 × √100 = 0.1 °/s rms for the MPU9250. Read strictly as
a one-sided density band-limited at Nyquist it would be :math:`N\sqrt{f_s/2}`; with the
MPU's digital low-pass filter at or above Nyquist the truth lies between the two, so the
simulation is, if anything, slightly pessimistic.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit import quaternion
from ahrskit.conventions import DEG, STANDARD_GRAVITY_M_S2
from ahrskit.sensors import DeviceConfig, SiSamples, counts_to_si, device, si_to_counts
from ahrskit.sim.field import MagDisturbance, MagneticField, disturbance_field
from ahrskit.sim.noise import bias_instability, random_walk
from ahrskit.sim.trajectory import Trajectory
from ahrskit.validation import check_rate

__all__ = [
    "DATASHEET_DENSITIES",
    "ImuErrors",
    "SimCapture",
    "datasheet_errors",
    "simulate_imu",
    "specific_force",
    "white_noise_std",
]

_MICRO_G = 1e-6 * STANDARD_GRAVITY_M_S2

#: Datasheet noise densities: gyro °/s/√Hz, accel µg/√Hz (PS-MPU-6000A §6.1/6.2,
#: PS-MPU-9250A §3.1/3.2), and the assumed AK8963 noise (µT rms per sample, no datasheet figure).
DATASHEET_DENSITIES = {
    "MPU6050": {"gyro_dps_sqrt_hz": 0.005, "accel_ug_sqrt_hz": 400.0, "mag_ut": 0.0},
    "MPU9250": {"gyro_dps_sqrt_hz": 0.01, "accel_ug_sqrt_hz": 300.0, "mag_ut": 0.45},
}


def white_noise_std(density: float, rate_hz: float) -> float:
    r"""Per-sample standard deviation of white noise of density ``density`` (unit/√Hz).

    :math:`σ = N \sqrt{f_s}` with ``rate_hz`` = :math:`f_s` (see the module docstring).
    """
    return float(density) * math.sqrt(check_rate(rate_hz))


def _vec3(x: Any, name: str) -> tuple[float, float, float]:
    arr = np.asarray(x, dtype=np.float64).reshape(-1)
    if arr.size == 1:
        arr = np.repeat(arr, 3)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a number or three finite numbers; got {x!r}")
    return float(arr[0]), float(arr[1]), float(arr[2])


@dataclass(frozen=True)
class ImuErrors:
    """Sensor errors (all zero = an ideal sensor, quantisation only).

    Attributes
    ----------
    gyr_noise_rad_s_sqrt_hz : float
        Gyro white-noise density, rad/s/√Hz.
    acc_noise_m_s2_sqrt_hz : float
        Accelerometer white-noise density, m/s²/√Hz.
    gyr_bias_rad_s : (3,) float
        Constant gyro bias, rad/s.
    gyr_bias_rw_rad_s_sqrt_s : float
        Gyro bias random walk, rad/s/√s (bias std grows as this × √t).
    acc_bias_m_s2 : (3,) float
        Constant accelerometer bias, m/s².
    gyr_scale : (3,) float
        Gyro scale-factor error per axis, fraction (0.02 = reads 2 % high).
    acc_scale : (3,) float
        Accelerometer scale-factor error per axis, fraction.
    mag_noise_ut : float
        Magnetometer white noise, µT rms per sample (per axis).
    gyr_bias_instability_rad_s : float
        Gyro bias instability coefficient B, rad/s (Allan floor ≈ 0.664 B).
    acc_bias_instability_m_s2 : float
        Accelerometer bias instability coefficient B, m/s².
    acc_bias_rw_m_s2_sqrt_s : float
        Accelerometer bias random walk, m/s²/√s.
    """

    gyr_noise_rad_s_sqrt_hz: float = 0.0
    acc_noise_m_s2_sqrt_hz: float = 0.0
    gyr_bias_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyr_bias_rw_rad_s_sqrt_s: float = 0.0
    acc_bias_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyr_scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acc_scale: tuple[float, float, float] = (0.0, 0.0, 0.0)
    mag_noise_ut: float = 0.0
    gyr_bias_instability_rad_s: float = 0.0
    acc_bias_instability_m_s2: float = 0.0
    acc_bias_rw_m_s2_sqrt_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("gyr_bias_rad_s", "acc_bias_m_s2", "gyr_scale", "acc_scale"):
            object.__setattr__(self, name, _vec3(getattr(self, name), name))
        for name in (
            "gyr_noise_rad_s_sqrt_hz",
            "acc_noise_m_s2_sqrt_hz",
            "gyr_bias_rw_rad_s_sqrt_s",
            "mag_noise_ut",
            "gyr_bias_instability_rad_s",
            "acc_bias_instability_m_s2",
            "acc_bias_rw_m_s2_sqrt_s",
        ):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f"{name} must be finite and ≥ 0; got {value!r}")
            object.__setattr__(self, name, value)

    @classmethod
    def ideal(cls) -> ImuErrors:
        """No errors at all (the output still has the chip's quantisation)."""
        return cls()

    @classmethod
    def noise_only(cls, name: str) -> ImuErrors:
        """The datasheet white noises of chip ``name``, no bias or scale error."""
        d = DATASHEET_DENSITIES[device(name).name]
        return cls(
            gyr_noise_rad_s_sqrt_hz=d["gyro_dps_sqrt_hz"] * DEG,
            acc_noise_m_s2_sqrt_hz=d["accel_ug_sqrt_hz"] * _MICRO_G,
            mag_noise_ut=d["mag_ut"],
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able dict of the fields."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def datasheet_errors(
    name: str,
    rng: np.random.Generator,
    *,
    gyro_bias_max_dps: float = 3.0,
    accel_bias_max_mg: float = 40.0,
    scale_max: float = 0.02,
    gyr_bias_rw_rad_s_sqrt_s: float = 0.0,
) -> ImuErrors:
    """A random chip of type ``name`` with datasheet-like errors.

    Noise densities from :data:`DATASHEET_DENSITIES`; constant biases uniform in
    ±``gyro_bias_max_dps`` °/s and ±``accel_bias_max_mg`` mg per axis; scale errors uniform in
    ±``scale_max`` per axis (gyro and accel drawn separately). Draw order: gyro bias, accel
    bias, gyro scale, accel scale.
    """
    base = ImuErrors.noise_only(name)
    gyr_bias = rng.uniform(-gyro_bias_max_dps, gyro_bias_max_dps, 3) * DEG
    acc_bias = rng.uniform(-accel_bias_max_mg, accel_bias_max_mg, 3) * 1e-3 * STANDARD_GRAVITY_M_S2
    gyr_scale = rng.uniform(-scale_max, scale_max, 3)
    acc_scale = rng.uniform(-scale_max, scale_max, 3)
    return ImuErrors(
        gyr_noise_rad_s_sqrt_hz=base.gyr_noise_rad_s_sqrt_hz,
        acc_noise_m_s2_sqrt_hz=base.acc_noise_m_s2_sqrt_hz,
        gyr_bias_rad_s=tuple(gyr_bias),
        gyr_bias_rw_rad_s_sqrt_s=gyr_bias_rw_rad_s_sqrt_s,
        acc_bias_m_s2=tuple(acc_bias),
        gyr_scale=tuple(gyr_scale),
        acc_scale=tuple(acc_scale),
        mag_noise_ut=base.mag_noise_ut,
    )


@dataclass
class SimCapture(quaternion.EulerViews):
    """A simulated capture: raw counts as the chip would send them, plus the truth.

    Attributes
    ----------
    cfg : DeviceConfig
        Chip and ranges.
    t_s : ndarray (N,)
        Sample times, s.
    rate_hz : float
        Sample rate, Hz.
    gyr_counts, acc_counts : ndarray (N, 3) int16
        Gyro / accelerometer registers (accel frame).
    mag_counts : ndarray (N, 3) int16 or None
        AK8963 registers in its own axes (remap and ASA not applied).
    saturated : dict[str, ndarray (N,) bool]
        Samples at the limit of a range.
    quat : ndarray (N, 4)
        True orientation, sensor-to-ENU.
    gyr_bias_rad_s : ndarray (N, 3)
        True gyro bias (constant + random walk + instability), rad/s.
    traj : Trajectory
        The motion simulated.
    field : MagneticField or None
        The field (with its distortion) used for ``mag``.
    errors : ImuErrors
        The error model used.
    name : str
        Short description.
    acc_bias_m_s2 : ndarray (N, 3) or None
        True accelerometer bias (constant + random walk + instability), m/s².
    """

    cfg: DeviceConfig
    t_s: NDArray[np.float64]
    rate_hz: float
    gyr_counts: NDArray[np.int16]
    acc_counts: NDArray[np.int16]
    mag_counts: NDArray[np.int16] | None
    saturated: dict[str, NDArray[np.bool_]]
    quat: NDArray[np.float64]
    gyr_bias_rad_s: NDArray[np.float64]
    traj: Trajectory
    field: MagneticField | None
    errors: ImuErrors
    name: str = ""
    meta: dict[str, Any] = dataclasses.field(default_factory=dict)  # `field` is an attribute
    acc_bias_m_s2: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def si(self) -> SiSamples:
        """The counts in SI units via :func:`ahrskit.sensors.counts_to_si` (mag in accel frame)."""
        return counts_to_si(self.cfg, self.gyr_counts, self.acc_counts, self.mag_counts)

    def to_recording(self):
        """An :class:`ahrskit.io.recording.Recording` (SI samples, ``quat_ref`` = truth)."""
        from ahrskit.io.recording import Recording

        si = self.si()
        meta = {
            "source": "ahrskit.sim",
            "device": self.cfg.to_dict(),
            "errors": self.errors.to_dict(),
            "field": None if self.field is None else self.field.to_dict(),
            "saturated": {k: int(v.sum()) for k, v in self.saturated.items()},
            **self.meta,
        }
        return Recording(
            gyr=si.gyr,
            acc=si.acc,
            mag=si.mag,
            rate_hz=self.rate_hz,
            quat_ref=self.quat.copy(),
            name=self.name,
            meta=meta,
        )


def simulate_imu(
    traj: Trajectory,
    cfg: DeviceConfig,
    errors: ImuErrors,
    field: MagneticField | None,
    rng: np.random.Generator,
    *,
    mag_disturbances: Sequence[MagDisturbance] = (),
    mag_rate_hz: float | None = None,
    name: str | None = None,
) -> SimCapture:
    """Simulate the chip ``cfg`` following ``traj`` (see the module docstring for the model).

    Parameters
    ----------
    traj : Trajectory
        True motion.
    cfg : DeviceConfig
        Chip and ranges; quantisation and clipping follow them.
    errors : ImuErrors
        Error model (e.g. :func:`datasheet_errors`).
    field : MagneticField or None
        Earth field and iron distortion; None for no magnetometer output. Must be None for
        a chip without magnetometer.
    rng : numpy.random.Generator
        Source of noise. Draw order: gyro noise, accel noise, gyro bias walk (if any),
        mag noise (if any), then, each only if non-zero, accel bias walk, gyro bias
        instability, accel bias instability — the same seed gives identical arrays.
    mag_disturbances : sequence of MagDisturbance
        Extra fields over time spans (earth- or sensor-fixed).
    mag_rate_hz : float, optional
        AK8963 output rate (100 Hz in continuous mode 2, 8 Hz in mode 1): between its updates
        the last reading is repeated, as a driver polling faster would see. Default: every
        sample is fresh.
    name : str, optional
        Defaults to the trajectory's name.
    """
    if not isinstance(traj, Trajectory):
        raise ValueError(f"traj must be a Trajectory; got {type(traj).__name__}")
    if not isinstance(cfg, DeviceConfig):
        raise ValueError(f"cfg must be a DeviceConfig; got {type(cfg).__name__}")
    if not isinstance(errors, ImuErrors):
        raise ValueError(f"errors must be an ImuErrors; got {type(errors).__name__}")
    if field is not None:
        if not isinstance(field, MagneticField):
            raise ValueError(f"field must be a MagneticField or None; got {type(field).__name__}")
        cfg.require_mag()
    n = len(traj)
    gyr_noise = rng.standard_normal((n, 3))
    acc_noise = rng.standard_normal((n, 3))
    bias = np.broadcast_to(np.asarray(errors.gyr_bias_rad_s), (n, 3)).copy()
    if errors.gyr_bias_rw_rad_s_sqrt_s > 0.0:
        bias += random_walk(n, traj.rate_hz, errors.gyr_bias_rw_rad_s_sqrt_s, rng)
    mag_noise = None if field is None else rng.standard_normal((n, 3))
    acc_bias = _drifting_biases(n, traj.rate_hz, errors, bias, rng)
    gyr = _gyro_reading(traj, errors, bias, gyr_noise)
    acc = _accel_reading(traj, errors, acc_noise, acc_bias)
    mag = None
    if field is not None:
        mag = _mag_reading(traj, field, errors, mag_disturbances, mag_noise)
        if mag_rate_hz is not None:
            mag = _sample_and_hold(mag, traj.t_s, check_rate(mag_rate_hz))
    raw = si_to_counts(cfg, gyr, acc, mag)
    return SimCapture(
        cfg=cfg,
        t_s=traj.t_s.copy(),
        rate_hz=traj.rate_hz,
        gyr_counts=raw.gyr,
        acc_counts=raw.acc,
        mag_counts=raw.mag,
        saturated=raw.saturated,
        quat=traj.quat.copy(),
        gyr_bias_rad_s=bias,
        traj=traj,
        field=field,
        errors=errors,
        name=traj.name if name is None else name,
        acc_bias_m_s2=acc_bias,
    )


def _drifting_biases(n, rate_hz, errors: ImuErrors, gyr_bias, rng) -> NDArray[np.float64]:
    """Add the gyro bias instability to ``gyr_bias`` in place; the accel bias (n, 3)."""
    acc_bias = np.broadcast_to(np.asarray(errors.acc_bias_m_s2), (n, 3)).copy()
    if errors.acc_bias_rw_m_s2_sqrt_s > 0.0:
        acc_bias += random_walk(n, rate_hz, errors.acc_bias_rw_m_s2_sqrt_s, rng)
    if errors.gyr_bias_instability_rad_s > 0.0:
        gyr_bias += bias_instability(n, rate_hz, errors.gyr_bias_instability_rad_s, rng)
    if errors.acc_bias_instability_m_s2 > 0.0:
        acc_bias += bias_instability(n, rate_hz, errors.acc_bias_instability_m_s2, rng)
    return acc_bias


def _gyro_reading(traj: Trajectory, errors: ImuErrors, bias, unit_noise) -> NDArray[np.float64]:
    sigma = white_noise_std(errors.gyr_noise_rad_s_sqrt_hz, traj.rate_hz)
    scale = 1.0 + np.asarray(errors.gyr_scale)
    return traj.gyr_true * scale + bias + sigma * unit_noise


def specific_force(traj: Trajectory) -> NDArray[np.float64]:
    """True specific force (N, 3), m/s², sensor frame: R^T (a_free + [0, 0, g])."""
    up = traj.acc_free + np.array([0.0, 0.0, STANDARD_GRAVITY_M_S2])
    return quaternion.rotate(quaternion.conjugate(traj.quat), up)


def _accel_reading(traj: Trajectory, errors: ImuErrors, unit_noise, bias) -> NDArray[np.float64]:
    sigma = white_noise_std(errors.acc_noise_m_s2_sqrt_hz, traj.rate_hz)
    scale = 1.0 + np.asarray(errors.acc_scale)
    return specific_force(traj) * scale + bias + sigma * unit_noise


def _mag_reading(traj, field, errors, disturbances, unit_noise) -> NDArray[np.float64]:
    earth_extra = disturbance_field(traj.t_s, disturbances, "earth")
    mag = field.sensor_ut(traj.quat, earth_extra)
    sensor_extra = disturbance_field(traj.t_s, disturbances, "sensor")
    if sensor_extra is not None:
        mag = mag + sensor_extra
    return mag + errors.mag_noise_ut * unit_noise


def _sample_and_hold(x: NDArray[np.float64], t_s: NDArray[np.float64], rate_hz: float):
    """Repeat ``x`` between updates of a slower sensor running at ``rate_hz``."""
    tick = np.floor(t_s * rate_hz + 1e-9)
    first_of_tick = np.searchsorted(tick, tick, side="left")
    return x[first_of_tick]
