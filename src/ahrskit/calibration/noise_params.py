r"""From a still recording to filter parameters: noise figures → each method's noise fields.

:func:`analyse_still` fits :mod:`ahrskit.calibration.noise_model` to the gyro and
accelerometer Allan deviations (axes pooled, and per axis). :func:`filter_params` maps the
pooled figures to the parameters that *are* sensor noise figures (the others describe the
motion — external acceleration, magnetic disturbances — and keep their preset values):

==================  ===========================================  ==========================
method              parameter                                    figure
==================  ===========================================  ==========================
mekf, mekf-6d,      ``gyr_noise_rad_s_sqrt_hz``,                 gyro white noise N_g
mekf-smoother(-6d)  ``rest_gyr_noise_rad_s_sqrt_hz``
\                   ``gyr_bias_rw_rad_s2_sqrt_hz``               bias wander K_b (below)
\                   ``acc_noise_m_s2_sqrt_hz``                   accel white noise N_a
paper-ekf-bias(-6d) ``gyr_noise_rad_s_sqrt_hz``                  N_g
\                   ``gyr_bias_rw_rad_s2_sqrt_hz``               K_b
paper-ekf(-6d)      ``gyr_noise_rad_s_sqrt_hz``                  √(N_g² + σ_B² τ_B) (below)
==================  ===========================================  ==========================

A filter models the bias as a random walk; the bias instability adds to it a random walk
that changes the bias as much over :math:`τ_B` (the flat minimum) as flicker noise does,
:math:`2 σ_B^2` with :math:`σ_B = 0.664 B`:
:math:`K_b^2 = K^2 + 2σ_B^2/τ_B`. ``paper-ekf`` has no bias state: its gyro density also
carries the angle error a bias of :math:`σ_B` makes over :math:`τ_B`,
:math:`(σ_B τ_B)^2 = q τ_B`. Unmodelled errors (scale, misalignment, vibration) come on top
of all these in motion; a still recording cannot see them. A term not visible in the
recording enters with the upper end of its interval; a parameter that comes out 0 is left
out (the preset's value stays).

The file (:func:`params_document`) holds ``"methods": {name: params}`` for every method
above, plus ``"method"``/``"params"`` of ``mekf`` so that a reader of ``ahrskit tune``'s
one-method files reads it too; :func:`read_params_file` reads both kinds.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.calibration.allan import AllanResult, allan
from ahrskit.calibration.noise_model import NoiseModel, fit_noise_model
from ahrskit.conventions import DEG, STANDARD_GRAVITY_M_S2

__all__ = [
    "NOISE_METHODS",
    "StillNoise",
    "analyse_still",
    "bias_walk",
    "datasheet",
    "datasheet_ratio",
    "filter_params",
    "params_document",
    "params_for",
    "read_params_file",
]

_FLICKER = math.sqrt(2.0 * math.log(2.0) / math.pi)
#: Methods whose parameters include sensor noise figures (the primary one first).
NOISE_METHODS = (
    "mekf",
    "mekf-6d",
    "mekf-smoother",
    "mekf-smoother-6d",
    "paper-ekf",
    "paper-ekf-6d",
    "paper-ekf-bias",
    "paper-ekf-bias-6d",
)


def datasheet(chip: str) -> dict[str, float]:
    """Datasheet white-noise densities of ``chip`` in SI: ``arw_rad_s_sqrt_hz``,
    ``vrw_m_s2_sqrt_hz`` (from :data:`ahrskit.sim.DATASHEET_DENSITIES`)."""
    from ahrskit.sensors import device
    from ahrskit.sim.imu import DATASHEET_DENSITIES

    d = DATASHEET_DENSITIES[device(chip).name]
    return {
        "arw_rad_s_sqrt_hz": d["gyro_dps_sqrt_hz"] * DEG,
        "vrw_m_s2_sqrt_hz": d["accel_ug_sqrt_hz"] * 1e-6 * STANDARD_GRAVITY_M_S2,
    }


class StillNoise:
    """Allan deviations and fitted models of a still recording's gyro and accelerometer.

    Attributes
    ----------
    gyro_allan, accel_allan : AllanResult
        Per-axis deviations, rad/s and m/s².
    gyro, accel : NoiseModel
        Models of the pooled axes.
    gyro_axes, accel_axes : list of NoiseModel
        Models per axis (x, y, z).
    """

    def __init__(self, gyro_allan: AllanResult, accel_allan: AllanResult) -> None:
        self.gyro_allan, self.accel_allan = gyro_allan, accel_allan
        self.gyro = fit_noise_model(gyro_allan, "gyro")
        self.accel = fit_noise_model(accel_allan, "accel")
        self.gyro_axes = [fit_noise_model(gyro_allan, "gyro", column=c) for c in range(3)]
        self.accel_axes = [fit_noise_model(accel_allan, "accel", column=c) for c in range(3)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able figures: pooled and per axis."""
        return {
            "gyro": self.gyro.to_dict(),
            "accel": self.accel.to_dict(),
            "gyro_axes": [m.to_dict() for m in self.gyro_axes],
            "accel_axes": [m.to_dict() for m in self.accel_axes],
        }


def analyse_still(
    gyr: NDArray[np.float64], acc: NDArray[np.float64], rate_hz: float
) -> StillNoise:
    """Allan deviations (octave τ) and noise models of still samples (N, 3) rad/s, m/s²."""
    gyr = np.asarray(gyr, dtype=np.float64)
    acc = np.asarray(acc, dtype=np.float64)
    if gyr.ndim != 2 or gyr.shape[1] != 3 or acc.shape != gyr.shape:
        raise ValueError(f"gyr and acc must both be (N, 3); got {gyr.shape} and {acc.shape}")
    return StillNoise(allan(gyr, rate_hz), allan(acc, rate_hz))


def _value_or_bound(model: NoiseModel, term: str) -> float:
    """The figure where visible, else the upper end of its interval (a safe bound)."""
    f = model.figure(term)
    return f.value if f.visible else f.hi


def bias_walk(model: NoiseModel) -> float:
    """K_b: the rate random walk plus the bias instability as a random walk (module doc)."""
    k = _value_or_bound(model, "random_walk")
    sigma_b = _FLICKER * _value_or_bound(model, "bias_instability")
    return math.sqrt(k * k + 2.0 * sigma_b**2 / model.bias_instability_tau_s)


def filter_params(noise: StillNoise) -> dict[str, dict[str, float]]:
    """``{method: {parameter: value}}`` for every method of :data:`NOISE_METHODS`."""
    n_g = noise.gyro.figure("white").value
    n_a = noise.accel.figure("white").value
    k_b = bias_walk(noise.gyro)
    sigma_b = _FLICKER * _value_or_bound(noise.gyro, "bias_instability")
    mekf = {
        "gyr_noise_rad_s_sqrt_hz": n_g,
        "rest_gyr_noise_rad_s_sqrt_hz": n_g,
        "gyr_bias_rw_rad_s2_sqrt_hz": k_b,
        "acc_noise_m_s2_sqrt_hz": n_a,
    }
    bias = {"gyr_noise_rad_s_sqrt_hz": n_g, "gyr_bias_rw_rad_s2_sqrt_hz": k_b}
    paper = {
        "gyr_noise_rad_s_sqrt_hz": math.sqrt(
            n_g * n_g + sigma_b**2 * noise.gyro.bias_instability_tau_s
        )
    }
    out: dict[str, dict[str, float]] = {}
    for name in NOISE_METHODS:
        base = name.removesuffix("-6d")
        chosen = mekf if base.startswith("mekf") else bias if base.endswith("bias") else paper
        out[name] = {k: v for k, v in chosen.items() if v > 0.0}  # 0: keep the preset's
    return out


def datasheet_ratio(noise: StillNoise, chip: str) -> dict[str, float]:
    """Measured white-noise densities over the chip's datasheet figures."""
    sheet = datasheet(chip)
    return {
        "gyro": noise.gyro.figure("white").value / sheet["arw_rad_s_sqrt_hz"],
        "accel": noise.accel.figure("white").value / sheet["vrw_m_s2_sqrt_hz"],
    }


def params_document(noise: StillNoise, **source: Any) -> dict[str, Any]:
    """The parameter file: ``method``/``params`` (mekf), ``methods``, ``noise``, ``source``."""
    methods = filter_params(noise)
    return {
        "method": NOISE_METHODS[0],
        "params": methods[NOISE_METHODS[0]],
        "methods": methods,
        "noise": noise.to_dict(),
        "source": source,
    }


def read_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """``{method: params}`` of a file of ``ahrskit tune`` (one method) or ``ahrskit noise``."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        methods = data["methods"] if "methods" in data else {data["method"]: data["params"]}
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise ValueError(
            f"{path}: not a parameter file of `ahrskit tune` or `ahrskit noise`: {exc}"
        ) from None
    if not isinstance(methods, dict) or not all(
        isinstance(k, str) and isinstance(v, dict) for k, v in methods.items()
    ):
        raise ValueError(f"{path}: expected method names mapped to parameter objects")
    return methods


def params_for(path: str | Path, method: str) -> dict[str, Any]:
    """The parameters of ``method`` in a file of ``ahrskit tune`` or ``ahrskit noise``."""
    methods = read_params_file(path)
    if method not in methods:
        raise ValueError(
            f"{path} holds no parameters for method {method!r}; it has {', '.join(methods)}"
        )
    return dict(methods[method])
