"""Peak memory of ``ahrskit estimate`` (block by block) against ``ahrskit.estimate`` (whole).

Makes an ahrskit HDF5 recording of N samples at 100 Hz (a board turning slowly about its
vertical axis, with noise), then runs, each in a fresh process,

* ``ahrskit estimate REC --out est.h5`` (the command, bounded memory), and
* ``ahrskit.estimate(ahrskit.io.load(REC))`` (the library on the whole recording),

and prints the peak resident memory (``ru_maxrss``) and wall time of each.

    .venv/bin/python benchmarks/estimate_memory.py --samples 100000000 --dir /tmp/mem

The recording takes 80 B/sample on disk and the estimate 184 B/sample (10⁸ samples: 8 GB
and 18 GB); ``--skip-library`` leaves out the whole-recording run (it needs ~330 B/sample
of memory).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CHUNK = 1_000_000
RATE_HZ = 100.0

CHILD = """
import json, resource, sys, time
t0 = time.perf_counter()
{body}
print(json.dumps({{"peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                   "wall_s": time.perf_counter() - t0}}))
"""
COMMAND = """
from ahrskit.cli.main import main
rc = main(["estimate", sys.argv[1], "--out", sys.argv[2], "--force"])
assert rc == 0, rc
"""
LIBRARY = """
import ahrskit
from ahrskit.io import load
est = ahrskit.estimate(load(sys.argv[1]))
assert len(est) > 0
"""


def make_recording(path: Path, n: int) -> None:
    """A board at rest turning at 0.1 rad/s about z, noisy MPU9250-like samples."""
    from ahrskit.io import open_writer

    rng = np.random.default_rng(0)
    with open_writer(path, device=None, rate_hz=RATE_HZ) as writer:
        for start in range(0, n, CHUNK):
            k = np.arange(start, min(n, start + CHUNK))
            t = k / RATE_HZ
            yaw = 0.1 * t
            gyr = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, 0.1)])
            acc = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.full_like(t, 9.81)])
            mag = np.column_stack([25.0 * np.sin(yaw), 25.0 * np.cos(yaw), np.full_like(t, -40.0)])
            noise = rng.normal(size=(3, len(k), 3)) * [[[0.003]], [[0.02]], [[0.3]]]
            writer.append(t, gyr + noise[0], acc + noise[1], mag + noise[2])


def run_child(body: str, *argv: str) -> dict:
    """Run ``body`` in a fresh interpreter; its peak memory (MB) and wall time (s)."""
    out = subprocess.run([sys.executable, "-c", CHILD.format(body=body), *argv],
                         check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    """Make the recording, run both, print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=100_000_000)
    ap.add_argument("--dir", type=Path, default=Path("/tmp/ahrskit-estimate-memory"))
    ap.add_argument("--skip-library", action="store_true")
    args = ap.parse_args()
    args.dir.mkdir(parents=True, exist_ok=True)
    rec, est = args.dir / "recording.h5", args.dir / "est.h5"
    t0 = time.perf_counter()
    if not rec.exists() or _samples(rec) != args.samples:
        make_recording(rec, args.samples)
    print(f"recording: {args.samples} samples, {rec.stat().st_size / 1e9:.2f} GB "
          f"({time.perf_counter() - t0:.0f} s to make)")
    cli = run_child(COMMAND, str(rec), str(est))
    print(f"ahrskit estimate --out est.h5: peak {cli['peak_mb']:.0f} MB, {cli['wall_s']:.0f} s "
          f"({est.stat().st_size / 1e9:.2f} GB written)")
    if not args.skip_library:
        lib = run_child(LIBRARY, str(rec))
        print(f"ahrskit.estimate(load(...)):    peak {lib['peak_mb']:.0f} MB, "
              f"{lib['wall_s']:.0f} s")


def _samples(path: Path) -> int:
    import h5py

    with h5py.File(path, "r") as f:
        return int(f["gyr"].shape[0])


if __name__ == "__main__":
    main()
