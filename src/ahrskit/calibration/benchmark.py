"""Figures of the calibration methods on fixed-seed scenarios (printed, never asserted).

    .venv/bin/python -m ahrskit.calibration.benchmark

1. A tumble (1500 random orientations) of a 48 µT field (inclination 60°) through a full
   soft iron (off-diagonals 12–18 %, plus a small rotation part) and hard iron
   (25, −40, 12) µT, with 0.3 µT noise, with and without 2 % wild samples.
2. The paper's procedure on :mod:`ahrskit.sim` captures (MPU9250 datasheet errors, São
   Paulo field, diagonal soft iron 1.08/0.93/1.02, hard iron (12, −20, 8) µT).
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from ahrskit.calibration.magnetometer import fit_magnetometer
from ahrskit.calibration.paper import calibrate_paper
from ahrskit.calibration.quality import UnfitCaptureError
from ahrskit.conventions import STANDARD_GRAVITY_M_S2 as G

FIELD_UT = 48.0
INCLINATION = np.radians(60.0)
HARD_IRON = np.array([25.0, -40.0, 12.0])
D_SYM = np.array([[1.10, 0.15, -0.12], [0.15, 0.92, 0.18], [-0.12, 0.18, 1.05]])
D_GEN = D_SYM + np.array([[0.0, 0.04, 0.0], [-0.04, 0.0, 0.03], [0.0, -0.03, 0.0]])


def _angles_deg(a, b):
    cos = np.sum(a * b, axis=1) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _yaw(mag, rot):
    yaw, pitch, roll = rot.as_euler("ZYX").T
    level = Rotation.from_euler("ZYX", np.stack([np.zeros_like(yaw), pitch, roll], 1))
    v = level.apply(mag)
    return np.arctan2(v[:, 0], v[:, 1])


def tumble_table(seed: int = 1, outliers: float = 0.02) -> list[dict]:
    """One row per method: norm std %, hard-iron error % of B, direction and heading errors."""
    rng = np.random.default_rng(seed)
    n = 1500
    rot = Rotation.random(n, random_state=rng)
    earth = FIELD_UT * np.array([0.0, np.cos(INCLINATION), -np.sin(INCLINATION)])
    u = rot.inv().apply(earth)
    noise = rng.normal(scale=0.3, size=(n, 3))
    bad = np.zeros(n, bool)
    bad[rng.choice(n, int(outliers * n), replace=False)] = True
    wild = np.where(bad[:, None], rng.normal(scale=60.0, size=(n, 3)), 0.0)
    u_rot, _ = polar(np.linalg.inv(D_GEN))
    rows = []
    for method in ("ellipsoid", "diagonal", "minmax"):
        m = u @ D_GEN.T + HARD_IRON + noise + wild
        m_sym = u @ D_SYM.T + HARD_IRON + noise + wild
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                cal = fit_magnetometer(m, method, strict=False)
                cal_sym = fit_magnetometer(m_sym, method, strict=False)
            except UnfitCaptureError:
                continue
        ms = 1e3 * (time.perf_counter() - t0) / 2
        good = ~bad
        c = cal.apply(m[good])
        norm = np.linalg.norm(c, axis=1)
        clean = cal.apply(u @ D_GEN.T + HARD_IRON)
        heading = _yaw(cal_sym.apply(m_sym[good]), rot[good]) - _yaw(u[good], rot[good])
        heading = (heading + np.pi) % (2 * np.pi) - np.pi
        rows.append(
            {
                "method": method,
                "norm_std_percent": 100 * norm.std() / norm.mean(),
                "hard_iron_error_percent": 100
                * np.linalg.norm(cal.hard_iron_ut - HARD_IRON)
                / FIELD_UT,
                "direction_error_max_deg": float(_angles_deg(clean, u @ u_rot).max()),
                "heading_rms_deg": float(np.degrees(np.sqrt(np.mean(heading**2)))),
                "fit_ms": ms,
                "fit_ok": cal.report.fit_ok,  # type: ignore[union-attr]  # a fit reports
            }
        )
    return rows


def paper_table(seed: int = 5) -> dict:
    """Errors of the paper's procedure (min/max and the axis-aligned fit) on simulated captures."""
    from ahrskit import sensors, sim

    rng = np.random.default_rng(seed)
    cfg = sensors.device("MPU9250")
    errors = sim.datasheet_errors("MPU9250", rng)
    scale = np.array([1.08, 0.93, 1.02])
    hard = np.array([12.0, -20.0, 8.0])
    field = sim.BRAZIL_FIELD.with_distortion(hard, scale)
    caps = sim.calibration_captures(cfg, errors, field, rng)
    out: dict = {}
    for mag_method in ("minmax", "diagonal"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # min/max's CaptureWarning: the numbers say it
            cal = calibrate_paper(
                caps["still"], caps["z"], caps["y"], expected_field_ut=23.0, mag_method=mag_method
            )
        # flat: x, y read the bias; z reads (1 + s_z) g + b_z, from which eq. 12 removes g
        true_acc = np.array(errors.acc_bias_m_s2) + np.array([0, 0, errors.acc_scale[2] * G])
        out[mag_method] = {
            "gyro_offset_error_dps": float(
                np.degrees(np.abs(cal.gyro_offset_rad_s - errors.gyr_bias_rad_s).max())
            ),
            "accel_offset_error_m_s2": float(np.abs(cal.accel_offset_m_s2 - true_acc).max()),
            "hard_iron_error_ut": float(np.abs(cal.mag.hard_iron_ut - hard).max()),  # type: ignore[union-attr]
            "scale_error_percent": (100 * (np.diag(cal.mag.soft_iron)  # type: ignore[union-attr]
                                            * scale - 1)).tolist(),
        }
    return out


def main() -> None:
    """Print the tables."""
    for outliers in (0.0, 0.02):
        print(f"tumble, full soft iron, 0.3 µT noise, {100 * outliers:.0f} % wild samples")
        print(
            f"  {'method':10s} {'norm std %':>10s} {'|Δh| % B':>9s} {'dir max °':>9s} "
            f"{'heading °':>9s} {'fit ms':>7s}  fit_ok"
        )
        for r in tumble_table(outliers=outliers):
            print(
                f"  {r['method']:10s} {r['norm_std_percent']:10.2f} "
                f"{r['hard_iron_error_percent']:9.2f} {r['direction_error_max_deg']:9.2f} "
                f"{r['heading_rms_deg']:9.2f} {r['fit_ms']:7.1f}  {r['fit_ok']}"
            )
    print("paper procedure on ahrskit.sim captures (MPU9250, São Paulo field, I = -39°)")
    for method, r in paper_table().items():
        scales = ", ".join(f"{v:+.1f}" for v in r["scale_error_percent"])
        print(
            f"  mag {method:8s}: gyro offset {r['gyro_offset_error_dps']:.3f} °/s, "
            f"accel offset {r['accel_offset_error_m_s2']:.3f} m/s², "
            f"hard iron {r['hard_iron_error_ut']:.2f} µT, scale errors x,y,z [{scales}] %"
        )


if __name__ == "__main__":
    main()
