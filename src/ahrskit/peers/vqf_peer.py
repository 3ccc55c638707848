"""VQF (D. Laidig and T. Seel, Information Fusion 91, 2023) as ahrskit methods.

Methods: ``vqf`` (online, 9-D), ``vqf-6d`` (online, no magnetometer), ``vqf-offline`` and
``vqf-offline-6d`` (acausal ``offlineVQF``). vqf takes SI input (rad/s, m/s², any
magnetometer unit) and returns ``[w, x, y, z]`` sensor-to-ENU, ahrskit's convention, so
no conversion is needed. vqf runs at one fixed sample period: the median period of the
recording (``dt_s[0]`` from :func:`ahrskit.validation.sample_periods`). A magnetometer
sample not to fuse (a NaN row from the API) is passed as a zero vector, which vqf skips
(no heading update for that sample; its heading starts at the first non-zero sample).

Diagnostics: ``gyr_bias`` (N, 3) rad/s, ``gyr_bias_sigma`` (N,) rad/s, ``rest`` (N,) bool,
and for 9-D ``mag_disturbed`` (N,) bool and ``delta`` (N,) rad (heading offset 9-D vs 6-D).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.filters.base import MethodSpec, register
from ahrskit.peers import import_peer

vqf = import_peer(__name__)

__all__ = ["VQF_NAMES", "VqfParams"]


@dataclass(frozen=True)
class VqfParams:
    """vqf's parameters (``VQFParams``) with vqf 2.1.2's defaults, in vqf's own units.

    Names are vqf's in snake case with the unit appended (vqf documents °/s and ° for
    some of them); :data:`VQF_NAMES` maps each to vqf's name.

    Attributes
    ----------
    tau_acc_s, tau_mag_s : float
        Time constants of the accelerometer and magnetometer corrections, s.
    motion_bias_est_enabled, rest_bias_est_enabled, mag_dist_rejection_enabled : bool
        Gyro bias estimation in motion / at rest, magnetic disturbance rejection.
    bias_sigma_init_dps, bias_clip_dps, bias_sigma_motion_dps, bias_sigma_rest_dps : float
        Bias uncertainties and clipping, °/s.
    bias_forgetting_time_s : float
        Time for the bias uncertainty to grow back, s.
    bias_vertical_forgetting_factor : float
        Relative forgetting of the vertical bias component in motion (1).
    rest_min_t_s, rest_filter_tau_s : float
        Rest detection: minimum rest time, low-pass time constant, s.
    rest_th_gyr_dps, rest_th_acc_m_s2 : float
        Rest thresholds: gyro °/s, accelerometer m/s².
    mag_current_tau_s, mag_ref_tau_s, mag_new_time_s, mag_new_first_time_s,
    mag_min_undisturbed_time_s, mag_max_rejection_time_s : float
        Magnetic disturbance detection time constants and times, s.
    mag_norm_th : float
        Relative field-norm threshold (1).
    mag_dip_th_deg : float
        Dip-angle threshold, °.
    mag_new_min_gyr_dps : float
        Minimum angular rate to accept a new field, °/s.
    mag_rejection_factor : float
        Factor of the heading correction gain during rejection (1).
    """

    tau_acc_s: float = 3.0
    tau_mag_s: float = 9.0
    motion_bias_est_enabled: bool = True
    rest_bias_est_enabled: bool = True
    mag_dist_rejection_enabled: bool = True
    bias_sigma_init_dps: float = 0.5
    bias_forgetting_time_s: float = 100.0
    bias_clip_dps: float = 2.0
    bias_sigma_motion_dps: float = 0.1
    bias_vertical_forgetting_factor: float = 0.0001
    bias_sigma_rest_dps: float = 0.03
    rest_min_t_s: float = 1.5
    rest_filter_tau_s: float = 0.5
    rest_th_gyr_dps: float = 2.0
    rest_th_acc_m_s2: float = 0.5
    mag_current_tau_s: float = 0.05
    mag_ref_tau_s: float = 20.0
    mag_norm_th: float = 0.1
    mag_dip_th_deg: float = 10.0
    mag_new_time_s: float = 20.0
    mag_new_first_time_s: float = 5.0
    mag_new_min_gyr_dps: float = 20.0
    mag_min_undisturbed_time_s: float = 0.5
    mag_max_rejection_time_s: float = 60.0
    mag_rejection_factor: float = 2.0

    def validate(self) -> None:
        """Raise ``ValueError`` for a non-positive time constant."""
        for name in ("tau_acc_s", "tau_mag_s", "rest_min_t_s", "rest_filter_tau_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"vqf parameter {name} must be positive (s); got {value!r}")


#: ahrskit name -> vqf's ``VQFParams`` name.
VQF_NAMES = {
    "tau_acc_s": "tauAcc",
    "tau_mag_s": "tauMag",
    "motion_bias_est_enabled": "motionBiasEstEnabled",
    "rest_bias_est_enabled": "restBiasEstEnabled",
    "mag_dist_rejection_enabled": "magDistRejectionEnabled",
    "bias_sigma_init_dps": "biasSigmaInit",
    "bias_forgetting_time_s": "biasForgettingTime",
    "bias_clip_dps": "biasClip",
    "bias_sigma_motion_dps": "biasSigmaMotion",
    "bias_vertical_forgetting_factor": "biasVerticalForgettingFactor",
    "bias_sigma_rest_dps": "biasSigmaRest",
    "rest_min_t_s": "restMinT",
    "rest_filter_tau_s": "restFilterTau",
    "rest_th_gyr_dps": "restThGyr",
    "rest_th_acc_m_s2": "restThAcc",
    "mag_current_tau_s": "magCurrentTau",
    "mag_ref_tau_s": "magRefTau",
    "mag_norm_th": "magNormTh",
    "mag_dip_th_deg": "magDipTh",
    "mag_new_time_s": "magNewTime",
    "mag_new_first_time_s": "magNewFirstTime",
    "mag_new_min_gyr_dps": "magNewMinGyr",
    "mag_min_undisturbed_time_s": "magMinUndisturbedTime",
    "mag_max_rejection_time_s": "magMaxRejectionTime",
    "mag_rejection_factor": "magRejectionFactor",
}


def vqf_kwargs(params: VqfParams) -> dict[str, Any]:
    """vqf's keyword arguments for ``params``."""
    return {VQF_NAMES[k]: v for k, v in asdict(params).items()}


def _diagnostics(out: dict[str, NDArray[Any]], nine_d: bool) -> dict[str, NDArray[Any]]:
    diag = {
        "gyr_bias": np.asarray(out["bias"], dtype=np.float64),
        "gyr_bias_sigma": np.asarray(out["biasSigma"], dtype=np.float64),
        "rest": np.asarray(out["restDetected"], dtype=bool),
    }
    if nine_d:
        diag["mag_disturbed"] = np.asarray(out["magDistDetected"], dtype=bool)
        diag["delta"] = np.asarray(out["delta"], dtype=np.float64)
    return diag


def _zero_where_missing(mag: NDArray[np.float64]) -> NDArray[np.float64]:
    """``mag`` with its NaN rows (samples not to fuse) as zeros: vqf skips a zero vector."""
    return np.ascontiguousarray(np.where(np.isnan(mag), 0.0, mag))


def _batch_online(gyr, acc, mag, dt_s, params: VqfParams):
    est = vqf.VQF(float(dt_s[0]), **vqf_kwargs(params))
    if mag is None:
        out = est.updateBatch(gyr, acc)
        return np.ascontiguousarray(out["quat6D"]), _diagnostics(out, False)
    out = est.updateBatch(gyr, acc, _zero_where_missing(mag))
    return np.ascontiguousarray(out["quat9D"]), _diagnostics(out, True)


def _batch_offline(gyr, acc, mag, dt_s, params: VqfParams):
    out = vqf.offlineVQF(
        gyr,
        acc,
        None if mag is None else _zero_where_missing(mag),
        float(dt_s[0]),
        vqf_kwargs(params),
    )
    if mag is None:
        return np.ascontiguousarray(out["quat6D"]), _diagnostics(out, False)
    return np.ascontiguousarray(out["quat9D"]), _diagnostics(out, True)


class VqfStream:
    """Online vqf, one sample per :meth:`update` (vqf's period is fixed: ``dt_s`` of the
    constructor; the per-update ``dt_s`` is ignored)."""

    #: vqf's object does not pickle: an Estimator is copied through get_state/set_state.
    copy_by_state = True

    def __init__(self, params: VqfParams, dt_s: float) -> None:
        self._vqf = vqf.VQF(float(dt_s), **vqf_kwargs(params))
        self._layout = [(k, np.shape(v)) for k, v in self._vqf.state.items()]
        self._nine_d = False

    def update(self, gyr, acc, mag, dt_s: float) -> NDArray[np.float64]:
        """One sample (rad/s, m/s², µT, NaN or None); returns ``[w, x, y, z]`` sensor-to-ENU
        (9-D once a magnetometer sample was given: a sample without one keeps the heading)."""
        g = np.ascontiguousarray(gyr, dtype=np.float64)
        a = np.ascontiguousarray(acc, dtype=np.float64)
        if mag is None and not self._nine_d:
            self._vqf.update(g, a)
            return np.asarray(self._vqf.getQuat6D(), dtype=np.float64)
        self._nine_d = True
        m = np.zeros(3) if mag is None else np.ascontiguousarray(mag, dtype=np.float64)
        self._vqf.update(g, a, _zero_where_missing(m) if np.isnan(m).any() else m)
        return np.asarray(self._vqf.getQuat9D(), dtype=np.float64)

    def get_state(self) -> NDArray[np.float64]:
        """vqf's full state (``VQF.state``) flattened to float64."""
        state = self._vqf.state
        return np.concatenate(
            [np.ravel(np.asarray(state[k], dtype=np.float64)) for k, _ in self._layout]
        )

    def set_state(self, state: NDArray[np.float64]) -> None:
        """Restore a state from :meth:`get_state`."""
        flat = np.asarray(state, dtype=np.float64).ravel()
        current = self._vqf.state
        out: dict[str, Any] = {}
        i = 0
        for key, shape in self._layout:
            size = int(np.prod(shape)) if shape else 1
            chunk = flat[i : i + size]
            i += size
            kind = type(current[key])
            if shape == ():
                out[key] = bool(chunk[0]) if kind is bool else float(chunk[0])
            else:
                out[key] = chunk.reshape(shape).copy()
        if i != flat.size:
            raise ValueError(f"vqf state must have {i} values; got {flat.size}")
        self._vqf.state = out


_PRESETS = {"default": VqfParams()}
_COMMON: dict[str, Any] = {"params_type": VqfParams, "presets": _PRESETS}
_DIAG9 = ("gyr_bias", "gyr_bias_sigma", "rest", "mag_disturbed", "delta")
_DIAG6 = ("gyr_bias", "gyr_bias_sigma", "rest")

register(
    MethodSpec(
        name="vqf",
        summary="VQF 9-D online (Laidig & Seel 2023), package vqf",
        batch=_batch_online,
        stream=VqfStream,
        uses_mag=True,
        diagnostics=_DIAG9,
        **_COMMON,
    )
)
register(
    MethodSpec(
        name="vqf-6d",
        summary="VQF 6-D online (no magnetometer), package vqf",
        batch=_batch_online,
        stream=VqfStream,
        uses_mag=False,
        diagnostics=_DIAG6,
        **_COMMON,
    )
)
register(
    MethodSpec(
        name="vqf-offline",
        summary="VQF 9-D offline (acausal), package vqf",
        batch=_batch_offline,
        uses_mag=True,
        offline=True,
        diagnostics=_DIAG9,
        **_COMMON,
    )
)
register(
    MethodSpec(
        name="vqf-offline-6d",
        summary="VQF 6-D offline (acausal, no magnetometer), package vqf",
        batch=_batch_offline,
        uses_mag=False,
        offline=True,
        diagnostics=_DIAG6,
        **_COMMON,
    )
)
