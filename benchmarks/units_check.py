"""Figures of the gyro-unit check from the physics on the BROAD trials (printed, not asserted).

    .venv/bin/python benchmarks/units_check.py [BROAD_DIR]

For each trial: the median ratio of the gyro's rotation to the accelerometer's change of
gravity direction (turning windows used), the gyro's noise density (°/s/√Hz) and mean rate
across gravity (rad/s) while the accelerometer shows the device still (windows used), the
still wobble ratio (windows used; see ahrskit.unit_physics), in rad/s over the whole trial
and for its first 35 s in °/s, and the time of one comparison.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from ahrskit.io import load
from ahrskit.unit_physics import compare_gyro_with_gravity

DEFAULT = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "broad"


def _row(c) -> str:
    noise = math.degrees(c.still_noise_rad_s_sqrt_hz)
    drift = c.still_drift_rad_s
    return (f"{c.ratio:7.3f} ({c.n_turning:3d}) {noise:8.4f} {drift:7.4f} ({c.n_still:3d}) "
            f"{c.still_wobble_ratio:6.3f} ({c.n_wobble:3d})")


def main(folder: Path) -> None:
    print(
        f"{'trial':40s} {'rad/s: ratio (n)':>16s} {'noise drift (n)':>22s} {'wobble (n)':>12s} | "
        f"{'first 35 s in °/s':>17s} {'noise drift (n)':>22s} {'wobble (n)':>12s} | ms"
    )
    for path in sorted(folder.iterdir()):
        if path.suffix not in (".hdf5", ".mat"):
            continue
        rec = load(path)
        dt = 1.0 / rec.rate_hz
        n35 = int(35 * rec.rate_hz)
        t0 = time.perf_counter()
        full = compare_gyro_with_gravity(rec.gyr, rec.acc, dt)
        ms = 1e3 * (time.perf_counter() - t0)
        deg = compare_gyro_with_gravity(rec.gyr[:n35] * 180 / math.pi, rec.acc[:n35], dt)
        print(f"{path.stem:40s} {_row(full)} | {_row(deg)} | {ms:.0f}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT)
