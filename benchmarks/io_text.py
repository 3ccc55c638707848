"""Text recordings: rows per second of ``ahrskit.io.save`` and ``ahrskit.io.load`` (CSV).

    .venv/bin/python benchmarks/io_text.py [--rows N] [--broken K]

Writes a recording of N rows (gyro, accelerometer, magnetometer, time) to a temporary
ahrskit CSV, reads it back (one C-level parse of the numbers), then the same file with K
broken rows spread through it (the row-by-row path finds and reports them), and prints
the wall time and rows/s of each step, best of 3.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from ahrskit import io
from ahrskit.io import Recording


def best_of(k: int, fn) -> float:
    times = []
    for _ in range(k):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=200_000)
    ap.add_argument("--broken", type=int, default=100)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n = args.rows
    rec = Recording(gyr=rng.normal(0, 0.2, (n, 3)),
                    acc=rng.normal(0, 0.2, (n, 3)) + np.array([0, 0, 9.8]),
                    mag=rng.normal(0, 1, (n, 3)) + np.array([20, 0, -40]),
                    t_s=np.arange(n) * 0.01)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rec.csv"
        t_save = best_of(3, lambda: io.save(path, rec, overwrite=True))
        io.load(path)  # warm-up (numba-compiled validation)
        t_load = best_of(3, lambda: io.load(path))
        lines = path.read_text().splitlines()
        for k in np.linspace(10, len(lines) - 1, args.broken).astype(int):
            lines[k] = lines[k][: len(lines[k]) // 2]  # a row cut short
        broken = Path(tmp) / "broken.csv"
        broken.write_text("\n".join(lines) + "\n")
        t_broken = best_of(3, lambda: io.load(broken))
        skipped = len(io.load(broken).meta["load_report"].skipped)
    print(f"rows: {n}")
    print(f"save (CSV):                 {t_save:7.2f} s  {n / t_save:10.0f} rows/s")
    print(f"load (CSV, clean):          {t_load:7.2f} s  {n / t_load:10.0f} rows/s")
    print(f"load (CSV, {skipped} broken rows): {t_broken:7.2f} s  {n / t_broken:10.0f} rows/s")


if __name__ == "__main__":
    main()
