"""Many recordings: ``ahrskit.estimate_many`` serial vs its default vs a 2-worker Dask cluster.

Run ``.venv/bin/python benchmarks/many.py`` (``--synthetic 40`` for a shorter run,
``--rates`` for the ns/sample table of :mod:`ahrskit.parallel.cost`).

Batches: the 11 HDF5 BROAD dev trials (``../shared/data/broad``, loaded before timing, as
``Recording`` objects) and N synthetic recordings (``ahrskit.sim``, default 200) whose
lengths are log-uniform in 10⁴–10⁶ samples, generated once into a temporary folder and
passed as paths (each is loaded where it runs). Methods mekf and mekf-smoother.

Each (batch, method, mode) runs in a fresh process: ``serial`` is a plain loop of
``ahrskit.estimate`` (the baseline); ``default`` is ``estimate_many(items, method=M)`` as a
new user calls it (the pool, if the cost model starts one, is started inside the timed
call). For the dev trials (short) ``default`` and ``serial`` alternate in one process,
``--rounds`` times each, with ``jobs=2`` (the pool forced) in turn (the first default call
is a new user's); the medians are reported with the range of default / serial per round.
``dask`` is ``estimate_many(..., dask=ADDRESS)`` against ``dask scheduler`` and two
``dask worker`` processes (one thread each) started for the run. The method's kernels
are loaded before timing in every mode. Peak memory: the process's maximum RSS, and that
of its largest worker (pool workers: ``RUSAGE_CHILDREN``; Dask workers: ``VmHWM``).
The load average is printed: the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BROAD = ROOT.parent / "shared" / "data" / "broad"
METHODS = ("mekf", "mekf-smoother")
SEED = 20


def dev_trials() -> list[Path]:
    """The HDF5 BROAD dev trials."""
    return sorted(BROAD.glob("*.hdf5"))


def synthetic_folder(count: int) -> Path:
    """``count`` simulated recordings (10⁴–10⁶ samples, log-uniform), made once."""
    folder = Path(tempfile.gettempdir()) / f"ahrskit-many-{count}-{SEED}"
    if (folder / "done").exists():
        return folder
    from ahrskit import sim
    from ahrskit.io import open_writer
    from ahrskit.sensors import device

    folder.mkdir(exist_ok=True)
    rng = np.random.default_rng(SEED)
    rate = 200.0
    bases = []
    for _ in range(2):  # two long captures; every recording is a slice of one
        traj = sim.random_motion(1e6 / rate + 1, rate, rng, max_rate_rad_s=4.0)
        cap = sim.simulate_imu(traj, device("MPU9250"), sim.datasheet_errors("MPU9250", rng),
                               sim.MagneticField(), rng)  # fmt: skip
        bases.append(cap.si())
    lengths = np.round(10 ** rng.uniform(4, 6, count)).astype(int)
    for k, n in enumerate(lengths):
        base = bases[k % 2]
        start = int(rng.integers(0, base.gyr.shape[0] - n + 1))
        sl = slice(start, start + n)
        with open_writer(folder / f"sim{k:03d}.h5", device=None, rate_hz=rate) as w:
            w.append(np.arange(n) / rate, base.gyr[sl], base.acc[sl], base.mag[sl])
    (folder / "done").write_text(json.dumps({"seed": SEED, "lengths": lengths.tolist()}))
    return folder


def batch_samples(batch: str, count: int) -> int:
    """Samples of all recordings of the batch."""
    if batch == "synthetic":
        return sum(json.loads((synthetic_folder(count) / "done").read_text())["lengths"])
    from ahrskit import io

    return sum(len(io.load(p)) for p in dev_trials())


def items_of(batch: str, count: int) -> list:
    """The batch's items: dev trials loaded, synthetic ones as paths."""
    from ahrskit import io

    if batch == "dev":
        return [io.load(p) for p in dev_trials()]
    return [str(p) for p in sorted(synthetic_folder(count).glob("sim*.h5"))]


def warm_up(method: str) -> None:
    """Kernels of ``method`` loaded here (a short recording through the public path)."""
    from ahrskit import io
    from ahrskit.io.recording import Recording
    from ahrskit.parallel import estimate_many

    rec = io.load(dev_trials()[0]) if dev_trials() else None
    if rec is None:
        rng = np.random.default_rng(0)
        rec = Recording(gyr=rng.normal(0, 0.01, (2000, 3)),
                        acc=np.tile([0, 0, 9.81], (2000, 1)), rate_hz=100.0)  # fmt: skip
    short = Recording(gyr=rec.gyr[:2000], acc=rec.acc[:2000],
                      mag=None if rec.mag is None else rec.mag[:2000], rate_hz=rec.rate_hz)
    estimate_many([short], method=method, jobs=1)


def serial_loop(items: list, method: str) -> list:
    """The baseline: a plain loop of ``ahrskit.estimate``."""
    import ahrskit
    from ahrskit import io

    out = []
    for item in items:
        rec = io.load(item) if isinstance(item, str) else item
        out.append(ahrskit.estimate(rec.gyr, rec.acc, rec.mag, **rec.timing(), method=method))
    return out


def round_robin(items: list, method: str, rounds: int) -> dict:
    """``default``, ``serial`` and ``jobs=2`` (the pool forced) in turn, ``rounds`` times
    each in this process (the first default call is a new user's); walls in s."""
    from ahrskit.parallel import estimate_many, shutdown_pool
    from ahrskit.parallel.pool import current_pool

    walls: dict[str, list[float]] = {"default": [], "serial": [], "jobs2": []}
    pools = []
    for _ in range(rounds):
        walls["default"].append(_timed(lambda: estimate_many(items, method=method)))
        pools.append(None if current_pool() is None else current_pool().method)
        walls["serial"].append(_timed(serial_loop, items, method))
        walls["jobs2"].append(_timed(lambda: estimate_many(items, method=method, jobs=2)))
    shutdown_pool()
    return {**walls, "pools": pools, "items": len(items),
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "worker_peak_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}


def one(batch: str, method: str, mode: str, count: int, address: str | None,
        rounds: int = 5) -> dict:
    """Time one mode in this (fresh) process; figures as a dict."""
    from ahrskit.parallel import estimate_many, shutdown_pool
    from ahrskit.parallel.pool import current_pool

    items = items_of(batch, count)
    warm_up(method)
    if mode == "dask":
        from distributed import Client

        with Client(address) as client:
            client.run(warm_up, method)  # every worker loads the kernels before timing
    if mode == "rr":
        return round_robin(items, method, rounds)
    t0 = time.perf_counter()
    if mode == "serial":
        serial_loop(items, method)
    elif mode == "dask":
        estimate_many(items, method=method, dask=address)
    else:
        estimate_many(items, method=method)
    wall = time.perf_counter() - t0
    out = {"wall_s": wall, "pool": None if current_pool() is None else current_pool().method}
    if mode == "default" and batch == "dev":
        t0 = time.perf_counter()
        estimate_many(items, method=method)
        out["second_s"] = time.perf_counter() - t0
        out["pool2"] = None if current_pool() is None else current_pool().method
    out["items"] = len(items)
    shutdown_pool()
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["worker_peak_mb"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return out


def vm_hwm_mb(pid: int) -> float:
    """Peak RSS of a process (Linux ``/proc/PID/status`` VmHWM), MB; NaN elsewhere."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def run_child(batch: str, method: str, mode: str, count: int, address: str | None,
              rounds: int = 5) -> dict:
    cmd = [sys.executable, __file__, "--one", batch, method, mode, "--synthetic", str(count),
           "--rounds", str(rounds)]
    if address:
        cmd += ["--address", address]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def measure_with_cluster(batch: str, method: str, count: int, rounds: int = 5) -> dict:
    """Every mode of one (batch, method); the Dask workers' peak RSS read before they stop."""
    from ahrskit.parallel.dask import loopback_cluster

    if batch == "dev":  # short: alternate in one process, several rounds
        rr = run_child(batch, method, "rr", count, None, rounds)
        res = {"serial": {"wall_s": float(np.median(rr["serial"])), **rr},
               "default": {"wall_s": float(np.median(rr["default"])),
                           "first_s": rr["default"][0], **rr}}
    else:
        res = {m: run_child(batch, method, m, count, None) for m in ("serial", "default")}
    cluster = loopback_cluster(2)
    with cluster as address:
        res["dask"] = run_child(batch, method, "dask", count, address)
        res["dask"]["worker_peak_mb"] = max(vm_hwm_mb(p) for p in cluster.worker_pids())
    return res


def rates() -> None:
    """ns/sample of a warm serial loop over the dev trials, per method (the cost table)."""
    from ahrskit import io

    recs = [io.load(p) for p in dev_trials()]
    n = sum(len(r) for r in recs)
    for method in ("paper-ekf", "paper-ekf-bias", "paper-ekf-6d", "mekf", "mekf-smoother"):
        serial_loop(recs[:1], method)
        best = min(_timed(serial_loop, recs, method) for _ in range(3))
        print(f"| {method} | {best * 1e9 / n:.0f} |")


def _timed(fn, *args) -> float:
    t0 = time.perf_counter()
    fn(*args)
    return time.perf_counter() - t0


def table(results: dict) -> str:
    lines = [
        "| batch (items, samples) | method | serial s | default s | default / serial "
        "| jobs=2 s | dask (2 workers) s | peak MB serial | default: this + worker "
        "| dask: this + worker |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for (batch, method), r in results.items():
        s, d, k = r["serial"], r["default"], r["dask"]
        batch = f"{batch} ({s['items']}, {r['samples']:.2g})"
        second = f" (first call {d['first_s']:.2f})" if "first_s" in d else ""
        jobs2 = f"{np.median(d['jobs2']):.2f}" if "jobs2" in d else "–"
        if "serial" in d:  # rounds: the range of default / serial per round
            ratios = np.array(d["default"]) / np.array(d["serial"])
            second += f"; per round {ratios.min():.2f}–{ratios.max():.2f}"
        lines.append(
            f"| {batch} | {method} | {s['wall_s']:.2f} | {d['wall_s']:.2f}{second} "
            f"| {d['wall_s'] / s['wall_s']:.2f} | {jobs2} | {k['wall_s']:.2f} | {s['peak_mb']:.0f} "
            f"| {d['peak_mb']:.0f} + {d['worker_peak_mb']:.0f} "
            f"| {k['peak_mb']:.0f} + {k['worker_peak_mb']:.0f} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--synthetic", type=int, default=200, help="synthetic recordings")
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--batches", nargs="+", default=["dev", "synthetic"])
    parser.add_argument("--rates", action="store_true", help="print the ns/sample table")
    parser.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    parser.add_argument("--one", nargs=3, metavar=("BATCH", "METHOD", "MODE"),
                        help=argparse.SUPPRESS)
    parser.add_argument("--address", help=argparse.SUPPRESS)
    parser.add_argument("--rounds", type=int, default=5,
                        help="dev batch: default and serial alternately, N times each")
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(*args.one, args.synthetic, args.address, args.rounds)))
        return
    print(f"load average before: {os.getloadavg()}; cores: {os.cpu_count()}")
    if args.rates:
        print("| method | ns/sample |\n| --- | ---: |")
        rates()
        return
    if "dev" in args.batches and not dev_trials():
        print(f"no BROAD trials in {BROAD}: the dev batch is skipped", file=sys.stderr)
        args.batches.remove("dev")
    if "synthetic" in args.batches:
        synthetic_folder(args.synthetic)
    results = {}
    for batch in args.batches:
        for method in args.methods:
            results[(batch, method)] = measure_with_cluster(batch, method, args.synthetic,
                                                            args.rounds)
            results[(batch, method)]["samples"] = batch_samples(batch, args.synthetic)
            print(f"{batch} {method}: {json.dumps(results[(batch, method)])}", file=sys.stderr)
    print(table(results))
    print(f"\nload average after: {os.getloadavg()}")
    if args.json:
        Path(args.json).write_text(json.dumps({f"{b} {m}": r for (b, m), r in results.items()},
                                              indent=2))  # fmt: skip


if __name__ == "__main__":
    main()
