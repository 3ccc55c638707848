"""Allan deviation speed, noise-model calibration, mekf gain from `ahrskit noise` parameters.

Run: ``.venv/bin/python benchmarks/allan_bench.py [--samples 10000000] [--seeds 20]
[--speed-only] [--against REV]``.
Prints (1) the time of :func:`ahrskit.calibration.allan` on N samples (best of 3, after
compilation; with ``--against REV``, alternately with the ``allan.py`` of git revision REV
and with ``threads=2``, best and median of 7 each, so that a loaded machine slows all
alike), (2) the spread of (fit − truth)/σ and the coverage of the 95 % intervals over
simulated hour-long still recordings (the recordings of tests/test_noise_model.py), and
(3) the inclination RMSE of ``mekf`` with its preset and with the parameters fitted to a
10-minute still recording, on a chip whose noises are ×3 and ×⅓ the preset's.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))


def time_allan(n: int) -> tuple[float, float]:
    """Best of 3 (wall s, CPU s of this process); on a shared machine CPU time is the
    figure an idle core would give."""
    from ahrskit.calibration import allan

    y = np.random.default_rng(0).standard_normal(n)
    allan(y[:1000], 100.0)  # compile
    wall = cpu = np.inf
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        allan(y, 100.0)
        wall = min(wall, time.perf_counter() - t0)
        cpu = min(cpu, time.process_time() - c0)
    return wall, cpu


def allan_at(rev: str, folder: str):  # type: ignore[no-untyped-def]
    """``allan`` of ``src/ahrskit/calibration/allan.py`` at git revision ``rev``."""
    root = Path(__file__).resolve().parent.parent
    text = subprocess.run(["git", "show", f"{rev}:src/ahrskit/calibration/allan.py"],
                          cwd=root, check=True, capture_output=True, text=True).stdout
    path = Path(folder) / "allan_at_rev.py"
    path.write_text(text.replace("from ahrskit._jit import njit", "from numba import njit"))
    spec = importlib.util.spec_from_file_location("allan_at_rev", path)
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules[spec.name] = module  # type: ignore[union-attr]  (its dataclass looks it up)
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module.allan


def compare_allan(n: int, rev: str, rounds: int = 7) -> None:
    """Time this tree's ``allan`` and revision ``rev``'s alternately; check equal output."""
    from ahrskit.calibration import allan

    y = np.random.default_rng(0).standard_normal(n)
    with tempfile.TemporaryDirectory() as folder:
        other = allan_at(rev, folder)
        same = np.array_equal(allan(y, 100.0).adev, other(y, 100.0).adev)
        variants = {rev: other, "this tree": allan,
                    "2 threads": lambda y, rate: allan(y, rate, threads=2)}
        same &= np.array_equal(allan(y, 100.0).adev, variants["2 threads"](y, 100.0).adev)
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in variants}
        for _ in range(rounds):
            for name, fn in variants.items():
                t0, c0 = time.perf_counter(), time.process_time()
                fn(y, 100.0)
                times[name].append((time.perf_counter() - t0, time.process_time() - c0))
    print(f"allan on {n:.0e} samples, {rounds} alternate runs (same adev bits: {same}):")
    for name, t in times.items():
        a = np.asarray(t)
        print(f"  {name:12s} wall best {a[:, 0].min():.2f} median {np.median(a[:, 0]):.2f} s, "
              f"CPU best {a[:, 1].min():.2f} median {np.median(a[:, 1]):.2f} s")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


def calibration(seeds: int) -> None:
    import test_noise_model as t

    z: dict[tuple[str, str], list[float]] = {}
    inside: dict[tuple[str, str], int] = {}
    for seed in range(1000, 1000 + seeds):
        for sensor, model in t._models(seed).items():
            for term, truth in t.EXPECTED[sensor]:
                f = model.figure(term)
                z.setdefault((sensor, term), []).append((f.value - truth) / f.sigma)
                inside[sensor, term] = inside.get((sensor, term), 0) + int(f.lo <= truth <= f.hi)
    print(f"noise model over {seeds} simulated hours (seeds 1000..):")
    for key, values in z.items():
        v = np.asarray(values)
        print(f"  {key[0]:5s} {key[1]:17s} z mean {v.mean():+.2f}  z spread {v.std():.2f}  "
              f"95 % interval covers {inside[key]}/{seeds}")


def mekf_gain(factor: float, seeds: int = 3) -> None:
    import ahrskit
    from ahrskit.calibration.noise_params import analyse_still, filter_params
    from ahrskit.filters.mekf import DEFAULT as P
    from ahrskit.metrics import broad_errors
    from ahrskit.sensors import device
    from ahrskit.sim import ImuErrors, random_motion, simulate_imu, still_capture

    rate, chip = 100.0, device("MPU6050")
    err = ImuErrors(
        gyr_noise_rad_s_sqrt_hz=factor * P.gyr_noise_rad_s_sqrt_hz,
        acc_noise_m_s2_sqrt_hz=factor * P.acc_noise_m_s2_sqrt_hz,
        gyr_bias_rw_rad_s_sqrt_s=factor * P.gyr_bias_rw_rad_s2_sqrt_hz,
        gyr_bias_rad_s=(0.01, -0.02, 0.005),
    )
    si = still_capture(chip, err, None, np.random.default_rng(100), n=int(600 * rate),
                       rate_hz=rate).si()
    params = filter_params(analyse_still(si.gyr, si.acc, rate))["mekf"]
    rows = []
    for seed in range(seeds):
        traj = random_motion(60.0, rate, np.random.default_rng(seed), max_rate_rad_s=2.0)
        cap = simulate_imu(traj, chip, err, None, np.random.default_rng(seed + 10)).si()
        rows.append([
            broad_errors(ahrskit.estimate(cap.gyr, cap.acc, None, rate_hz=rate, method="mekf",
                                          **p).quat, traj.quat)["inclination_deg"]
            for p in ({}, params)
        ])
    r = np.asarray(rows)
    print(f"mekf, chip noise ×{factor:g} the preset's, {seeds} motions of 60 s: inclination RMSE "
          f"preset {r[:, 0].mean():.3f}°, fitted {r[:, 1].mean():.3f}° "
          f"(gain {100 * (1 - r[:, 1].mean() / r[:, 0].mean()):.0f} %)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--samples", type=int, default=10_000_000)
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--speed-only", action="store_true", help="only time allan")
    p.add_argument("--against", metavar="REV", help="time allan alternately with git REV's")
    args = p.parse_args()
    if args.against:
        compare_allan(args.samples, args.against)
    wall, cpu = time_allan(args.samples)
    print(f"allan on {args.samples:.0e} samples (1 axis, octave τ): {wall:.2f} s wall, "
          f"{cpu:.2f} s CPU (load average {os.getloadavg()[0]:.1f})")
    if args.speed_only:
        return
    calibration(args.seeds)
    for factor in (3.0, 1.0 / 3.0):
        mekf_gain(factor)


if __name__ == "__main__":
    main()
