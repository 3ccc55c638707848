r"""Filters of the package ``ahrs`` (M. García, pure Python) as ahrskit methods.

* ``ahrs-ekf`` — ``ahrs.filters.EKF``, run in its NED frame with a body frame x-forward,
  y-right, z-down: the samples are turned 180° about x (:math:`v_{FRD} = (v_x, -v_y,
  -v_z)`). Its accelerometer model expects the sign opposite to ahrskit's specific force
  (``-acc`` is passed), and its magnetic reference defaults to Munich: ahrskit sets the dip
  angle from the data instead (parameter ``magnetic_dip_deg``). Output converted
  :math:`q_{ENU} = q_{NED\to ENU} \otimes q_{NED} \otimes q_x(π)`.
* ``ahrs-madgwick`` — ``ahrs.filters.Madgwick``; with a magnetometer its earth frame is
  North-West-Up: :math:`q_{ENU} = q_z(90°) \otimes q_{NWU}`.
* ``ahrs-mahony`` — ``ahrs.filters.Mahony``; its magnetic reference ``[0, b_h, b_z]``
  makes its frame ENU already.

All three take SI input (rad/s; acceleration and field are normalised). The batch path
runs the same per-sample ``update`` calls as the stream (the first sample initialises
from accelerometer and magnetometer, as ``ahrs`` does), with each sample's period.
These filters are slow (pure Python, tens of µs per sample).

A magnetometer sample not to fuse (NaN from the API) gets the filter's 6-D update
(Madgwick, Mahony: ``updateIMU``; EKF: its accelerometer-only model for that sample). While
no usable field has come since the start, the quaternion is re-initialised at the first
usable one (from accelerometer and magnetometer, as ``ahrs`` starts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit import quaternion
from ahrskit.conventions import Q_ENU_TO_NED, Q_FRD_TO_FLU
from ahrskit.filters.base import MethodSpec, register
from ahrskit.peers import import_peer, mag_or_none

ahrs = import_peer(__name__)
from ahrs.common.orientation import acc2q, am2q, ecompass  # noqa: E402
from ahrs.filters import EKF, Madgwick, Mahony  # noqa: E402

__all__ = ["AhrsEkfParams", "MadgwickParams", "MahonyParams", "magnetic_dip_deg"]

Q_NED_TO_ENU = quaternion.conjugate(Q_ENU_TO_NED)
#: NWU -> ENU: a rotation of +90° about the up axis.
Q_NWU_TO_ENU = np.array([math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)])


@dataclass(frozen=True)
class AhrsEkfParams:
    """``ahrs.filters.EKF`` parameters (ahrs 0.4 defaults).

    Attributes
    ----------
    var_gyr : float
        Gyro noise variance, (rad/s)² (ahrs: 0.3²).
    var_acc : float
        Accelerometer noise variance of the normalised vector (ahrs: 0.5²).
    var_mag : float
        Magnetometer noise variance of the normalised vector (ahrs: 0.8²).
    magnetic_dip_deg : float or None
        Dip (inclination) of the local field, ° (positive: field points down). None
        (default) measures it from the data: the first second of a batch, the first
        sample of a stream (see :func:`magnetic_dip_deg`).
    """

    var_gyr: float = 0.3**2
    var_acc: float = 0.5**2
    var_mag: float = 0.8**2
    magnetic_dip_deg: float | None = None

    def validate(self) -> None:
        """Raise ``ValueError`` for a non-positive variance."""
        for name in ("var_gyr", "var_acc", "var_mag"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ahrs-ekf parameter {name} must be positive")


@dataclass(frozen=True)
class MadgwickParams:
    """``ahrs.filters.Madgwick`` gains (ahrs 0.4 defaults).

    Attributes
    ----------
    gain_marg : float
        β with magnetometer (rad/s).
    gain_imu : float
        β without magnetometer (rad/s).
    """

    gain_marg: float = 0.041
    gain_imu: float = 0.033


@dataclass(frozen=True)
class MahonyParams:
    """``ahrs.filters.Mahony`` gains (ahrs 0.4 defaults).

    Attributes
    ----------
    k_p : float
        Proportional gain (1/s).
    k_i : float
        Integral gain of the bias estimate (1/s²).
    """

    k_p: float = 1.0
    k_i: float = 0.3


def magnetic_dip_deg(acc: NDArray[np.float64], mag: NDArray[np.float64]) -> float:
    r"""Dip angle of the field, °, from samples at (near) rest.

    .. math:: \delta = \arcsin\!\left(-\hat m \cdot \hat a\right)

    averaged over the given samples (``acc`` points up at rest, so a field pointing
    down gives a positive dip).
    """
    a = np.atleast_2d(acc)
    m = np.atleast_2d(mag)
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    m = m / np.linalg.norm(m, axis=1, keepdims=True)
    s = float(np.clip(np.mean(-np.sum(a * m, axis=1)), -1.0, 1.0))
    return math.degrees(math.asin(s))


class _AhrsStream:
    """One ``ahrs`` filter sample by sample; the first sample initialises the quaternion."""

    def __init__(self, params: Any, dt_s: float) -> None:
        self.params = params
        self.dt = float(dt_s)
        self.q: NDArray[np.float64] | None = None
        self.filter: Any = None
        self.heading_from_mag = False

    def update(self, gyr, acc, mag, dt_s: float) -> NDArray[np.float64]:
        """One sample (rad/s, m/s², µT, or None/NaN: no field); returns ``[w, x, y, z]``
        sensor-to-ENU."""
        g = np.asarray(gyr, dtype=np.float64)
        a = np.asarray(acc, dtype=np.float64)
        m = mag_or_none(None if mag is None else np.asarray(mag, dtype=np.float64))
        if self.q is None or (m is not None and not self.heading_from_mag):
            # the start, or the first usable field after it (_initial: each subclass's)
            self.q = self._initial(a, m)  # type: ignore[attr-defined]
            self.heading_from_mag = m is not None
        else:
            self.q = self._step(self.q, g, a, m, float(dt_s))  # type: ignore[attr-defined]
        return self._to_enu(self.q)

    def get_state(self) -> NDArray[np.float64]:
        """The peer's quaternion in its own frame (and, for Mahony, the bias)."""
        if self.q is None:
            raise ValueError("no state before the first update()")
        return np.asarray(self.q, dtype=np.float64).copy()

    def set_state(self, state: NDArray[np.float64]) -> None:
        """Restore a state from :meth:`get_state`."""
        self.q = np.asarray(state, dtype=np.float64)[:4].copy()

    def _to_enu(self, q):  # pragma: no cover - overridden
        raise NotImplementedError


#: Sensor (x-forward, y-left, z-up) to body x-forward, y-right, z-down.
_TO_FRD = np.array([1.0, -1.0, -1.0])


class EkfStream(_AhrsStream):
    """``ahrs`` EKF in NED with the accelerometer sign flipped."""

    def _make(self, a, m):
        p = self.params
        kwargs: dict[str, Any] = {
            "frequency": 1.0 / self.dt,
            "frame": "NED",
            "noises": [p.var_gyr, p.var_acc, p.var_mag],
        }
        if m is not None:
            dip = p.magnetic_dip_deg
            kwargs["magnetic_ref"] = float(magnetic_dip_deg(a, m) if dip is None else dip)
        else:
            kwargs["magnetic_ref"] = 0.0  # unused without magnetometer; avoids ahrs' WMM
        self.filter = EKF(**kwargs)
        # ahrs picks its measurement model (3 or 6 rows) from the attribute ``mag``
        self.filter.mag = None if m is None else m[None, :]

    def _initial(self, a, m):
        if self.filter is None or (m is not None and self.filter.mag is None):
            self._make(a, m)
        a, m = a * _TO_FRD, None if m is None else m * _TO_FRD
        if m is None:
            return acc2q(-a)
        q = ecompass(-a, m, frame="NED", representation="quaternion")
        return np.asarray(q) / np.linalg.norm(q)

    def _step(self, q, g, a, m, dt):
        if m is None and self.filter.mag is not None:
            return self._step_without_mag(q, g, a, dt)
        m = None if m is None else m * _TO_FRD
        return self.filter.update(q, g * _TO_FRD, -a * _TO_FRD, m, dt=dt)

    def _step_without_mag(self, q, g, a, dt):
        """ahrs picks its 3- or 6-row model from ``filter.mag``: the 3-row one for a sample."""
        saved, self.filter.mag = self.filter.mag, None
        try:
            return self.filter.update(q, g * _TO_FRD, -a * _TO_FRD, None, dt=dt)
        finally:
            self.filter.mag = saved

    def _to_enu(self, q):
        return quaternion.multiply(quaternion.multiply(Q_NED_TO_ENU, q), Q_FRD_TO_FLU)


class MadgwickStream(_AhrsStream):
    """``ahrs`` Madgwick (NWU with magnetometer)."""

    def _initial(self, a, m):
        p = self.params
        gain = p.gain_imu if m is None else p.gain_marg
        self.filter = Madgwick(frequency=1.0 / self.dt, gain=gain)
        if m is None:
            return acc2q(a)
        return ecompass(a, m, frame="NED", representation="quaternion")

    def _step(self, q, g, a, m, dt):
        if m is None:
            return self.filter.updateIMU(q, g, a, dt=dt)
        return self.filter.updateMARG(q, g, a, m, dt=dt)

    def _to_enu(self, q):
        return quaternion.multiply(Q_NWU_TO_ENU, q)


class MahonyStream(_AhrsStream):
    """``ahrs`` Mahony (ENU); its gyro bias estimate is part of the state."""

    def _initial(self, a, m):
        p = self.params
        self.filter = Mahony(frequency=1.0 / self.dt, k_P=p.k_p, k_I=p.k_i)
        return acc2q(a) if m is None else am2q(a, m)

    def _step(self, q, g, a, m, dt):
        if m is None:
            return self.filter.updateIMU(q, g, a, dt=dt)
        return self.filter.updateMARG(q, g, a, m, dt=dt)

    def _to_enu(self, q):
        return np.asarray(q, dtype=np.float64).copy()

    def get_state(self) -> NDArray[np.float64]:
        """Quaternion (4) and gyro bias (3, rad/s)."""
        return np.concatenate([super().get_state(), np.asarray(self.filter.b, dtype=float)])

    def set_state(self, state: NDArray[np.float64]) -> None:
        """Restore quaternion and bias from :meth:`get_state`."""
        super().set_state(state)
        self.filter.b = np.asarray(state, dtype=np.float64)[4:7].copy()


def _batch_with(stream_type):
    def batch(gyr, acc, mag, dt_s, params):
        stream = stream_type(params, float(dt_s[0]))
        if stream_type is EkfStream and mag is not None and params.magnetic_dip_deg is None:
            usable = np.flatnonzero(~np.isnan(mag[:, 0]))[:max(1, round(1.0 / float(dt_s[0])))]
            if usable.size:  # the first second of usable samples
                dip = magnetic_dip_deg(acc[usable], mag[usable])
                stream.params = _replace_dip(params, dip)
        quat = np.empty((gyr.shape[0], 4))
        for k in range(gyr.shape[0]):
            quat[k] = stream.update(gyr[k], acc[k], None if mag is None else mag[k], dt_s[k])
        return quat, {}

    return batch


def _replace_dip(params: AhrsEkfParams, dip: float) -> AhrsEkfParams:
    from dataclasses import replace

    return replace(params, magnetic_dip_deg=dip)


register(
    MethodSpec(
        name="ahrs-ekf",
        summary="EKF of the ahrs package (NED, dip from data), pure Python",
        params_type=AhrsEkfParams,
        presets={"default": AhrsEkfParams()},
        batch=_batch_with(EkfStream),
        stream=EkfStream,
    )
)
register(
    MethodSpec(
        name="ahrs-madgwick",
        summary="Madgwick filter of the ahrs package, pure Python",
        params_type=MadgwickParams,
        presets={"default": MadgwickParams()},
        batch=_batch_with(MadgwickStream),
        stream=MadgwickStream,
    )
)
register(
    MethodSpec(
        name="ahrs-mahony",
        summary="Mahony filter of the ahrs package, pure Python",
        params_type=MahonyParams,
        presets={"default": MahonyParams()},
        batch=_batch_with(MahonyStream),
        stream=MahonyStream,
    )
)
