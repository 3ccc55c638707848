"""Inclination error of mekf and vqf split into its mean and its fluctuation, per BROAD trial.

The earth-frame attitude error e = q_est ⊗ q_ref* as a rotation vector; its x, y
components (rotation about east and north, degrees) over the movement samples: mean, std
and the rms of their norm. Two quite different filters with the same mean *and* the same
fluctuation on a trial point at a shared cause (the reference, the IMU), not the filter::

    .venv/bin/python benchmarks/inclination_split.py ../shared/data/broad 02 07 09 15 18 30
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import ahrskit
from ahrskit import quaternion
from ahrskit.io import load


def split(q_est, q_ref, movement):
    """Mean (2,), std (2,) in degrees and the rms (degrees) of the tilt error."""
    ok = np.asarray(movement, bool) & np.isfinite(q_ref[:, 0])
    e = quaternion.multiply(q_est[ok], quaternion.conjugate(q_ref[ok]))
    xy = np.degrees(quaternion.to_scipy(e).as_rotvec()[:, :2])
    return xy.mean(0), xy.std(0), float(np.sqrt((xy**2).sum(1).mean()))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("folder", type=Path)
    p.add_argument("trials", nargs="+", help="trial number prefixes, e.g. 07")
    args = p.parse_args()
    for prefix in args.trials:
        path = next(f for f in sorted(args.folder.iterdir())
                    if f.name.startswith(prefix) and f.suffix in (".hdf5", ".mat"))
        rec = load(path)
        cells = []
        for method in ("mekf", "vqf"):
            est = ahrskit.estimate(rec.gyr, rec.acc, rec.mag, **rec.timing(), method=method)
            mean, std, rms = split(est.quat, rec.quat_ref, rec.movement)
            cells.append(f"{method}: mean {np.round(mean, 2)} std {np.round(std, 2)} "
                         f"rms {rms:.2f}")
        print(prefix, " | ".join(cells))


if __name__ == "__main__":
    main()
