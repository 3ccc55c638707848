"""Save, or compare against, every built-in method's outputs on the BROAD trials.

A refactoring of the kernels must not change what they compute. Run this once with the
code before the change (``--save``) and once after (``--compare``)::

    git archive main | tar -x -C /tmp/base
    PYTHONPATH=/tmp/base/src .venv/bin/python benchmarks/compare_outputs.py --save /tmp/ref.npz
    .venv/bin/python benchmarks/compare_outputs.py --compare /tmp/ref.npz

Compared: the batch quaternions and diagnostics of every method on every trial (each at
its ``default`` preset, paper-ekf also at ``paper``), and the first ``--stream`` samples
streamed through :class:`ahrskit.Estimator`. Prints the largest absolute difference per
method (0.0: the same bits) and exits 1 if any exceeds ``--tol``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import ahrskit
from ahrskit.io import load

ROOT = Path(__file__).resolve().parents[1]
BROAD = ROOT.parent / "shared" / "data" / "broad"
RUNS = (
    ("paper-ekf", None), ("paper-ekf", "paper"), ("paper-ekf-6d", None),
    ("paper-ekf-bias", None), ("paper-ekf-bias-6d", None), ("mekf", None), ("mekf-6d", None),
    ("mekf-smoother", None), ("mekf-smoother-6d", None),
)
STREAMED = ("paper-ekf", "paper-ekf-6d", "paper-ekf-bias", "mekf", "mekf-6d")


def outputs(folder: Path, n_stream: int) -> dict[str, np.ndarray]:
    """Every run's arrays, keyed ``trial/method/preset/name``."""
    out: dict[str, np.ndarray] = {}
    for path in sorted(folder.glob("*.hdf5")) + sorted(folder.glob("*.mat")):
        rec = load(path)
        for method, preset in RUNS:
            est = ahrskit.estimate(rec.gyr, rec.acc, rec.mag, rate_hz=rec.rate_hz,
                                   method=method, preset=preset)
            key = f"{path.stem}/{method}/{preset}"
            out[key + "/quat"] = est.quat
            for name, value in est.diagnostics.items():
                out[f"{key}/{name}"] = np.asarray(value, dtype=np.float64)
        for method in STREAMED:
            est = ahrskit.Estimator(method, rate_hz=rec.rate_hz)
            q = [est.update(rec.gyr[i], rec.acc[i], rec.mag[i]).copy()
                 for i in range(min(n_stream, rec.gyr.shape[0]))]
            out[f"{path.stem}/{method}/stream/quat"] = np.array(q)
    return out


def largest_differences(ref: dict, new: dict) -> dict[str, float]:
    """Largest |difference| per method (NaN where one side is NaN and the other not)."""
    worst: dict[str, float] = {}
    for key, a in ref.items():
        method = "/".join(key.split("/")[1:3])
        b = new.get(key)
        if b is None or b.shape != a.shape:
            worst[method] = np.inf
            continue
        same_nan = np.array_equal(np.isnan(a), np.isnan(b))
        d = np.nanmax(np.abs(a - b), initial=0.0) if same_nan else np.inf
        worst[method] = max(worst.get(method, 0.0), float(d))
    return worst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", type=Path, help="write the outputs to this .npz")
    group.add_argument("--compare", type=Path, help="compare with this .npz")
    parser.add_argument("--broad", type=Path, default=BROAD, help="folder of the trials")
    parser.add_argument("--stream", type=int, default=3000, help="samples streamed per trial")
    parser.add_argument("--tol", type=float, default=0.0, help="largest difference allowed")
    args = parser.parse_args(argv)
    new = outputs(args.broad, args.stream)
    if args.save:
        np.savez_compressed(args.save, **new)
        print(f"saved {len(new)} arrays to {args.save}")
        return 0
    with np.load(args.compare) as f:
        ref = {k: f[k] for k in f.files}
    worst = largest_differences(ref, new)
    for method, d in sorted(worst.items()):
        print(f"{method:32s} max |diff| = {d:.3g}")
    return 0 if all(d <= args.tol for d in worst.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
