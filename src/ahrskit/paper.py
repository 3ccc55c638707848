r"""The paper's whole procedure on the simulated platform: calibrate, fuse, evaluate.

For each chip (MPU6050, MPU9250): draw a chip with datasheet errors, run the paper's
calibration captures (100 still samples; 20 s rotations about Z, then Y), calibrate
(eq. 9–13), run the platform tests of Fig. 9/10 (one single-axis test per angle, see
:func:`ahrskit.sim.paper_scenario`), and compare, on each test's own axis, the raw
accelerometer angle (eq. 4–5) or raw magnetic heading (eq. 6–8, tilt from eq. 4–5) and
the EKF estimate against the truth with the paper's NRMSE (eq. 14), the range-normalised
NRMSE and the RMSE.

This module computes; it neither prints nor writes files (``ahrskit demo`` does).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ahrskit import metrics, models, sensors, sim
from ahrskit.api import estimate
from ahrskit.calibration import ImuCalibration, calibrate_paper

__all__ = ["PAPER_TABLE_6", "AxisTest", "DeviceRun", "run_paper_procedure", "summary"]

#: The paper's Table 6 (NRMSE of the EKF estimates).
PAPER_TABLE_6 = {
    "MPU6050": {"roll": 0.0163, "pitch": 0.0375},
    "MPU9250": {"roll": 0.07, "pitch": 0.0882, "yaw": 0.0095},
}

#: The EKF variants the demo runs: label -> (method, preset).
EKF_VARIANTS = {"ekf": ("paper-ekf", "default"), "ekf_table5": ("paper-ekf", "paper")}

AXIS_INDEX = {"roll": 0, "pitch": 1, "yaw": 2}

#: Magnetometer calibration of the demo. The paper's min/max (eq. 9–13) needs every axis to
#: see the whole field; rotating about Z then Y, the y axis only ever sees the horizontal
#: component, so with a dipping field (−39° here) min/max overscales y by B/B_h and leaves
#: ~5° of heading error. The axis-aligned ellipsoid fit ("diagonal") uses the same two
#: captures without that bias. ``mag_method="minmax"`` reproduces the paper literally.
MAG_METHOD = "diagonal"


@dataclass
class AxisTest:
    """One single-axis platform test: angle series (rad) of the tested axis."""

    axis: str
    t_s: NDArray[np.float64]
    truth: NDArray[np.float64]
    raw: NDArray[np.float64]
    raw_label: str  # "accel" or "mag"
    ekf: dict[str, NDArray[np.float64]]

    def scores(self) -> dict[str, dict[str, float]]:
        """{"nrmse"|"nrmse_range"|"rmse_deg": {"accel"/"mag"|variant: value}}."""
        series = {self.raw_label: self.raw, **self.ekf}
        out: dict[str, dict[str, float]] = {"nrmse": {}, "nrmse_range": {}, "rmse_deg": {}}
        for label, est in series.items():
            out["nrmse"][label] = metrics.nrmse(est, self.truth)
            out["nrmse_range"][label] = metrics.nrmse_range(est, self.truth)
            out["rmse_deg"][label] = float(np.degrees(metrics.rmse(est, self.truth)))
        return out


@dataclass
class DeviceRun:
    """Everything the procedure produced for one chip."""

    name: str
    calibration: ImuCalibration
    mag_raw_ut: NDArray[np.float64] | None
    mag_calibrated_ut: NDArray[np.float64] | None
    tests: dict[str, AxisTest] = field(default_factory=dict)
    true_errors: dict[str, Any] = field(default_factory=dict)


def _paper_field(rng: np.random.Generator) -> sim.MagneticField:
    """The default field with an axis-aligned distortion (what eq. 9–13 can correct)."""
    hard = rng.uniform(-30.0, 30.0, 3)
    soft = rng.uniform(0.9, 1.1, 3)
    return sim.MagneticField().with_distortion(hard_iron_ut=hard, soft_iron=soft)


def _calibrate(cfg, errors, fld, rng, rate_hz, mag_method):
    caps = sim.calibration_captures(cfg, errors, fld, rng, rate_hz=rate_hz)
    still, rot_z, rot_y = (caps[k].si() for k in ("still", "z", "y"))
    calib = calibrate_paper(still, rot_z, rot_y, mag_method=mag_method, device=cfg)
    if rot_z.mag is None:
        return calib, None, None
    raw = np.vstack([rot_z.mag, rot_y.mag])  # type: ignore[list-item]  # both or neither
    return calib, raw, calib.apply(mag=raw)[2]


def _axis_test(axis, traj, cfg, errors, fld, calib, rng):
    cap = sim.simulate_imu(traj, cfg, errors, fld, rng)
    si = cap.si()
    gyr, acc, mag = calib.apply(gyr=si.gyr, acc=si.acc, mag=si.mag)
    truth = cap.euler[:, AXIS_INDEX[axis]]
    acc_rp = models.accel_roll_pitch(acc)
    if axis == "yaw":
        raw, label = models.magnetic_heading(acc_rp, mag), "mag"
    else:
        raw, label = acc_rp[:, AXIS_INDEX[axis]], "accel"
    ekf = {}
    for variant, (method, preset) in EKF_VARIANTS.items():
        est = estimate(gyr, acc, mag, rate_hz=cap.rate_hz, method=method, preset=preset)
        ekf[variant] = est.euler[:, AXIS_INDEX[axis]]
    return AxisTest(axis, cap.t_s, truth, raw, label, ekf)


def run_paper_procedure(
    seed: int = 2017,
    *,
    rate_hz: float = 100.0,
    hold_s: float = 3.0,
    gyro_range_dps: int = 250,
    accel_range_g: int = 2,
    mag_method: str = MAG_METHOD,
    progress: Callable[[str], None] | None = None,
) -> dict[str, DeviceRun]:
    """Run the paper's procedure on a simulated MPU6050 and MPU9250.

    Parameters
    ----------
    seed : int
        Seeds one ``numpy.random.Generator`` for everything (chip errors, distortion, noise).
    rate_hz : float
        Sample rate of captures and tests, Hz.
    hold_s : float
        Hold at each protractor angle, s.
    gyro_range_dps, accel_range_g : int
        Full-scale ranges (°/s, g) of both chips.
    mag_method : {"diagonal", "minmax"}
        Magnetometer calibration from the two rotations (see :data:`MAG_METHOD`).
    progress : callable, optional
        Called with a short label after each step (for a progress bar).
    """
    rng = np.random.default_rng(seed)
    scenario = sim.paper_scenario(rate_hz=rate_hz, hold_s=hold_s)
    runs = {}
    for name in ("MPU6050", "MPU9250"):
        cfg = sensors.device(name, gyro_range_dps=gyro_range_dps, accel_range_g=accel_range_g)
        errors = sim.datasheet_errors(name, rng)
        fld = _paper_field(rng) if cfg.has_mag else None
        calib, mag_raw, mag_cal = _calibrate(cfg, errors, fld, rng, rate_hz, mag_method)
        run = DeviceRun(name, calib, mag_raw, mag_cal, true_errors={"imu": errors.to_dict()})
        if fld is not None:
            run.true_errors["field"] = fld.to_dict()
        if progress:
            progress(f"{name}: calibrated")
        for axis in ("roll", "pitch", "yaw") if cfg.has_mag else ("roll", "pitch"):
            run.tests[axis] = _axis_test(axis, scenario[axis], cfg, errors, fld, calib, rng)
            if progress:
                progress(f"{name}: {axis} test")
        runs[name] = run
    return runs


def summary(runs: dict[str, DeviceRun]) -> dict[str, Any]:
    """The demo's JSON: ``{"nrmse": {chip: {axis: {raw, ekf...}}}, "rmse_deg": ..., ...}``."""
    out: dict[str, Any] = {"nrmse": {}, "rmse_deg": {}, "nrmse_range": {}}
    for name, run in runs.items():
        for key in out:
            out[key][name] = {}
        for axis, test in run.tests.items():
            scores = test.scores()
            for key in out:
                out[key][name][axis] = scores[key]
    out["paper_table6_nrmse"] = PAPER_TABLE_6
    out["ekf_variants"] = {k: {"method": m, "preset": p} for k, (m, p) in EKF_VARIANTS.items()}
    return out
