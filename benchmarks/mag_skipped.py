"""Figures of docs/validity.md: what an invalid magnetometer sample does to each method.

    .venv/bin/python benchmarks/mag_skipped.py [METHOD ...]

A simulated 30 s tumbling motion at 100 Hz (tests/_motion.py, noise as in
tests/test_mag_skipped.py). Per method that fuses a magnetometer: the largest heading change
(°) that one bad sample at 15 s makes (all zero, NaN, at the AK8963's full scale) and that
1 s of device-flagged rows (``mag_valid`` False, holding a wrong field) makes; then, with the
first 3 s of magnetometer rows zero, the heading difference (°) to the same recording without
those 3 s, at the first sample after them, its largest, and its largest after 5 and 10 s.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import ahrskit
from ahrskit.filters import get_method, method_names
from tests._motion import noisy_tumbling

RATE_HZ, N, LEAD = 100.0, 3000, 300


def _diff_deg(a, b):
    return np.abs((a - b + 180.0) % 360.0 - 180.0)


def _heading(method, gyr, acc, mag, **options):
    return ahrskit.estimate(gyr, acc, mag, rate_hz=RATE_HZ, method=method,
                            **options).heading_deg


def main(methods: list[str]) -> None:
    gyr, acc, mag = noisy_tumbling(N, RATE_HZ)
    print(f"{'method':16s} {'zero':>6s} {'NaN':>6s} {'full':>6s} {'flag 1s':>8s} | "
          f"{'first':>6s} {'max':>6s} {'>5 s':>6s} {'>10 s':>6s} | s")
    for method in methods:
        t0 = time.perf_counter()
        base = _heading(method, gyr, acc, mag)
        single = []
        for bad in ([0.0, 0.0, 0.0], [np.nan] * 3, [4912.0, 0.0, 0.0]):
            m = mag.copy()
            m[N // 2] = bad
            single.append(_diff_deg(_heading(method, gyr, acc, m), base).max())
        m, valid = mag.copy(), np.ones(N, bool)
        m[N // 2:N // 2 + 100], valid[N // 2:N // 2 + 100] = [300.0, -200.0, 50.0], False
        flagged = _diff_deg(_heading(method, gyr, acc, m, mag_valid=valid), base).max()
        m = mag.copy()
        m[:LEAD] = 0.0
        cut = _heading(method, gyr[LEAD:], acc[LEAD:], mag[LEAD:])
        d = _diff_deg(_heading(method, gyr, acc, m)[LEAD:], cut)
        print(f"{method:16s} " + " ".join(f"{x:6.3f}" for x in single) + f" {flagged:8.3f} | "
              f"{d[0]:6.3f} {d.max():6.3f} {d[500:].max():6.3f} {d[1000:].max():6.3f} | "
              f"{time.perf_counter() - t0:.0f}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:] or [m for m in method_names() if get_method(m).uses_mag])
