"""The browser view under load: frame rate, stream rate and latency (headless Chromium).

Run ``.venv/bin/python benchmarks/view_latency.py [--seconds S] [--rounds R]`` (needs
selenium, ``chromium`` and ``chromium-driver``; see docs/view.md). The simulated board
(MPU9250 on a pseudo-terminal, random motion) runs through ``mekf`` in this process:

* **1 kHz, no page** — the device loop alone: its sample rate (samples / wall s) and the
  cost of :func:`ahrskit.view.publish.publish_block` per sample;
* **100 Hz and 1 kHz, page fed / unfed** — two pages open at once, each in its own headless
  Chromium: one fed by the stream, the other (unfed) on a server whose feed stays empty. Both
  are measured over the same seconds, so the load of the machine's other users is the same for
  both (back-to-back runs at load ~10 gave pair ratios from 0.3 to 2.2); the browsers swap
  roles between rounds. The figure is the median over R rounds of each pair's ratio fed/unfed
  frame rate. Per page: the page's frame rate (``window.ahrskitView.frameTimes()``), the
  browser's CPU per frame (all its Chromium processes, the GPU process with SwiftShader
  included; psutil), the page's own work per frame by part (``window.ahrskitView.profile()``,
  Performance API), its messages and the last sample shown; and the loop's sample rate;
* **latency** (100 Hz, fed) — from a block's arrival on the host (``time.time()`` when the
  loop hands it over) to the end of the animation frame that shows it (the page's
  ``performance.timeOrigin + performance.now()``; same machine, same clock). Target < 50 ms.

``--msaa`` only compares two unfed pages side by side, with and without multisampling.

The load average is printed with each pair: the machine is shared. ``--against REV``
alternates rounds between this checkout and git revision REV (its ``src`` on PYTHONPATH, one
process per round): before and after under the same load.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ahrskit import Estimator
from ahrskit.devices.session import open_simulated_session, simulated_config
from ahrskit.devices.simulator import simulated_counts
from ahrskit.view import LiveFeed, ViewServer
from ahrskit.view.publish import publish_block

PARTS = ("message", "plot", "text", "render")
RATES = (100, 1000)


def stream(feed: LiveFeed | None, rate_hz: int, seconds: float) -> dict[str, float]:
    """Run the simulated board through mekf into ``feed``; the loop's figures."""
    rng = np.random.default_rng(3)
    cfg = simulated_config("MPU9250", rng)
    counts = simulated_counts(cfg, seconds, rate_hz, rng)
    est = Estimator("mekf", rate_hz=float(rate_hz))
    dt = 1.0 / rate_hz
    n, publish_s, t0 = 0, 0.0, None
    with open_simulated_session(cfg, counts, rate_hz=rate_hz) as session:
        for block in session.blocks():
            t0 = time.monotonic() if t0 is None else t0
            items = [(float(block.t_s[k]), est.update(block.gyr[k], block.acc[k],
                                                       block.mag[k], dt=dt))
                     for k in range(len(block))]
            n += len(items)
            if feed is not None:
                p0 = time.perf_counter()
                publish_block(feed, est, items, block, session, rate_hz)
                publish_s += time.perf_counter() - p0
        wall = time.monotonic() - t0
        dropped = session.reader.stats.dropped
    return {"samples": n, "rate_hz": (n - 1) / wall, "dropped": dropped,
            "publish_us_per_sample": 1e6 * publish_s / max(n, 1)}


def browser_cpu_s(browser) -> float:
    """CPU seconds (user + system) used so far by the driver's Chromium processes (NaN
    without psutil)."""
    try:
        import psutil
    except ImportError:
        return float("nan")
    total = 0.0
    for proc in psutil.Process(browser.service.process.pid).children(recursive=True):
        try:
            cpu = proc.cpu_times()
            total += cpu.user + cpu.system
        except psutil.Error:  # a helper process that ended meanwhile
            pass
    return total


def frame_rate(browser, since_ms: float, until_ms: float) -> float:
    t = [v for v in browser.execute_script("return window.ahrskitView.frameTimes()")
         if since_ms <= v <= until_ms]
    return (len(t) - 1) / ((t[-1] - t[0]) / 1e3) if len(t) > 1 else 0.0


def pair(browsers, rate_hz: int, seconds: float) -> dict[bool, dict]:
    """One run with two pages open at once, each in its own browser: the first fed by the
    stream, the second (unfed) on a server whose feed stays empty. Both are measured over the
    same seconds, so the machine's load (other users) is the same for both."""
    from tests._browser import wait_for

    view = "window.ahrskitView"
    with ViewServer("live", port=0) as fed, ViewServer("live", port=0) as unfed:
        for browser, server in zip(browsers, (fed, unfed), strict=True):
            browser.get(server.url)
            wait_for(lambda b=browser: b.execute_script(f"return {view}.ready"))
        time.sleep(1.0)
        for browser in browsers:
            browser.execute_script(f"if ({view}.resetProfile) {view}.resetProfile()")
        start_ms, cpu0, wall0 = time.time() * 1e3, time.process_time(), time.monotonic()
        bcpu0 = [browser_cpu_s(b) for b in browsers]
        loop = stream(fed.feed, rate_hz, seconds)
        wall, end_ms = time.monotonic() - wall0, time.time() * 1e3
        bcpu = [(browser_cpu_s(b) - c) / wall for b, c in zip(browsers, bcpu0, strict=True)]
        out = {}
        for connected, browser, cpu in zip((True, False), browsers, bcpu, strict=True):
            got = dict(loop, cpu=(time.process_time() - cpu0) / wall, browser_cpu=cpu)
            got["fps"] = frame_rate(browser, start_ms, end_ms)
            got["messages"] = browser.execute_script(f"return {view}.messages()")
            got["shown"] = browser.execute_script(f"return {view}.lastSampleIndex()") + 1
            # per frame (a page before the profile was added has none: NaN)
            prof = browser.execute_script(f"return {view}.profile ? {view}.profile() : null")
            frames = max(prof["renders"], 1) if prof else 1
            got["parts_ms"] = {p: prof[p] / frames if prof else np.nan for p in PARTS}
            got["latency_ms"] = [v for _, v in browser.execute_script(
                f"return {view}.latencies()")]
            got["browser_ms_per_frame"] = 1e3 * cpu / max(got["fps"], 1e-9)
            out[connected] = got
    return out


def msaa(rounds: int, seconds: float) -> int:
    """Two unfed pages side by side, with (``?antialias=1``) and without multisampling: their
    frame rates and browser CPU per frame; the browsers swap roles between rounds."""
    from tests._browser import open_browser, wait_for

    view = "window.ahrskitView"
    with tempfile.TemporaryDirectory() as profiles:
        browsers = [open_browser(Path(profiles) / name) for name in "ab"]
        try:
            for k in range(rounds):
                pages = list(zip(browsers[::-1] if k % 2 else browsers, ("1", "0"), strict=True))
                with ViewServer("live", port=0) as server:
                    for browser, aa in pages:
                        browser.get(f"{server.url}?antialias={aa}")
                        wait_for(lambda b=browser: b.execute_script(f"return {view}.ready"))
                    time.sleep(1.0)
                    start_ms, wall0 = time.time() * 1e3, time.monotonic()
                    cpu0 = [browser_cpu_s(b) for b, _ in pages]
                    time.sleep(seconds)
                    wall, end_ms = time.monotonic() - wall0, time.time() * 1e3
                    for (browser, aa), c in zip(pages, cpu0, strict=True):
                        fps = frame_rate(browser, start_ms, end_ms)
                        cpu = (browser_cpu_s(browser) - c) / wall
                        print(f"round {k + 1}, antialias {'on ' if aa == '1' else 'off'}: "
                              f"{fps:5.1f} frames/s, browser {100 * cpu:3.0f} % CPU = "
                              f"{1e3 * cpu / max(fps, 1e-9):5.1f} ms/frame; {load_average()}")
        finally:
            for browser in browsers:
                browser.quit()
    return 0


def report(rate_hz: int, connected: bool, got: dict) -> None:
    fed = "fed  " if connected else "unfed"
    parts = ", ".join(f"{p} {v:.2f}" for p, v in got["parts_ms"].items())
    print(f"{rate_hz:4d} Hz {fed}: loop {got['rate_hz']:6.1f}/s (dropped {got['dropped']}, "
          f"python {100 * got['cpu']:3.0f} %); page {got['fps']:5.1f} frames/s, browser "
          f"{100 * got['browser_cpu']:3.0f} % CPU = {got['browser_ms_per_frame']:5.1f} ms/frame;"
          f" page work/frame (ms) {parts}; {got['messages']} messages, shown "
          f"{got['shown']}/{got['samples']}", flush=True)


def load_average() -> str:
    return "load average {:.1f} {:.1f} {:.1f}".format(*os.getloadavg())


def results(runs: dict, ratios: dict) -> dict:
    """The figures of a measurement, by rate: frame rates, pair ratios, browser CPU, loop."""
    out: dict = {"latency_ms": [v for g in runs.get((100, True), []) for v in g["latency_ms"]]}
    for rate_hz, r in ratios.items():
        fed, unfed = runs[rate_hz, True], runs[rate_hz, False]
        out[str(rate_hz)] = {
            "ratios": r, "fps_fed": [g["fps"] for g in fed], "fps_unfed": [g["fps"] for g in unfed],
            "browser_fed": [g["browser_ms_per_frame"] for g in fed],
            "browser_unfed": [g["browser_ms_per_frame"] for g in unfed],
            "loop_fed": [g["rate_hz"] for g in fed], "loop_unfed": [g["rate_hz"] for g in unfed],
        }
    return out


def print_summary(res: dict, label: str = "") -> None:
    med = lambda v: float(np.median(v))  # noqa: E731
    for rate_hz in RATES:
        d = res[str(rate_hz)]
        r = np.array(d["ratios"])
        print(f"{label}{rate_hz:4d} Hz: frame rate fed {med(d['fps_fed']):.1f}, unfed "
              f"{med(d['fps_unfed']):.1f} frames/s (medians); ratio fed/unfed of simultaneous "
              f"pairs: median {np.median(r):.2f} (range {r.min():.2f}-{r.max():.2f}, {r.size} "
              f"pairs); browser CPU fed {med(d['browser_fed']):.1f}, unfed "
              f"{med(d['browser_unfed']):.1f} ms/frame; loop fed {med(d['loop_fed']):.1f}, "
              f"unfed {med(d['loop_unfed']):.1f} samples/s")
    lat = np.array(res["latency_ms"])
    if lat.size:
        print(f"{label}latency at 100 Hz, arrival -> frame: median {np.median(lat):.1f} ms, "
              f"95 % {np.percentile(lat, 95):.1f} ms, max {lat.max():.1f} ms over {lat.size} "
              "frames (target < 50 ms)")


def measure(rounds: int, seconds: float, first_round: int = 0) -> dict | None:
    """R rounds of simultaneous fed/unfed pairs at each rate; None without a browser."""
    from tests._browser import open_browser

    print(f"machine: {os.cpu_count()} cores, {load_average()}")
    alone = stream(LiveFeed(), 1000, seconds)  # also compiles the kernel before the pages
    print(f"1 kHz, no page: loop {alone['rate_hz']:7.1f} samples/s, dropped "
          f"{alone['dropped']}, publish_block {alone['publish_us_per_sample']:.2f} µs/sample")
    runs: dict[tuple[int, bool], list] = {}
    ratios: dict[int, list[float]] = {r: [] for r in RATES}
    with tempfile.TemporaryDirectory() as profiles:
        browsers = []
        try:
            browsers = [open_browser(Path(profiles) / name) for name in "ab"]
        except BaseException as exc:  # pytest's skip: no browser here
            print(f"no browser: {exc}")
            for browser in browsers:
                browser.quit()
            return None
        try:
            for k in range(first_round, first_round + rounds):
                for rate_hz in RATES:
                    print(f"round {k + 1}, {rate_hz} Hz, {load_average()}")
                    # the two browsers swap roles between rounds
                    both = pair(browsers[::-1] if k % 2 else browsers, rate_hz, seconds)
                    for connected in (True, False):
                        runs.setdefault((rate_hz, connected), []).append(both[connected])
                        report(rate_hz, connected, both[connected])
                    ratios[rate_hz].append(both[True]["fps"] / max(both[False]["fps"], 1e-9))
        finally:
            for browser in browsers:
                browser.quit()
    return results(runs, ratios)


def against(rev: str, rounds: int, seconds: float) -> int:
    """Rounds alternating between this checkout and ``rev`` (its ``src`` from ``git archive``,
    first on PYTHONPATH), one process per round: the two pages under the same load."""
    import io
    import json
    import subprocess
    import tarfile

    root = Path(__file__).resolve().parents[1]
    merged: dict[str, list] = {"this checkout": [], rev: []}
    with tempfile.TemporaryDirectory() as old:
        tar = subprocess.run(["git", "archive", rev, "src"], cwd=root, check=True,
                             capture_output=True).stdout
        with tarfile.open(fileobj=io.BytesIO(tar)) as t:
            t.extractall(old, filter="data")
        for k in range(rounds):
            for label in ((rev, "this checkout") if k % 2 == 0 else ("this checkout", rev)):
                env = dict(os.environ)
                if label == rev:
                    env["PYTHONPATH"] = os.pathsep.join([f"{old}/src", env.get("PYTHONPATH", "")])
                cmd = [sys.executable, __file__, "--rounds", "1", "--seconds", str(seconds),
                       "--first-round", str(k), "--json"]
                out = subprocess.run(cmd, env=env, capture_output=True, text=True).stdout
                lines = out.strip().splitlines()
                print("\n".join(f"[{label}] {line}" for line in lines[:-1]), flush=True)
                if not lines or not lines[-1].startswith("{"):
                    print(f"[{label}] failed: {out[-2000:]}")
                    return 1
                merged[label].append(json.loads(lines[-1]))
    for label, parts in merged.items():
        res = {"latency_ms": [v for p in parts for v in p["latency_ms"]]}
        for rate_hz in RATES:
            keys = parts[0][str(rate_hz)]
            res[str(rate_hz)] = {f: [v for p in parts for v in p[str(rate_hz)][f]] for f in keys}
        print_summary(res, f"[{label}] ")
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="length of each run (s)")
    parser.add_argument("--rounds", type=int, default=4, help="fed/unfed pairs at each rate")
    parser.add_argument("--against", metavar="REV",
                        help="alternate rounds with git revision REV's view (before/after)")
    parser.add_argument("--msaa", action="store_true",
                        help="only compare two unfed pages with and without multisampling")
    parser.add_argument("--first-round", type=int, default=0, help=argparse.SUPPRESS)
    parser.add_argument("--json", action="store_true", help="end with the figures as JSON")
    args = parser.parse_args()
    if args.msaa:
        return msaa(args.rounds, args.seconds)
    if args.against:
        code = against(args.against, args.rounds, args.seconds)
        print(f"at the end: {load_average()}")
        return code
    res = measure(args.rounds, args.seconds, args.first_round)
    if res is None:
        return 1
    print_summary(res)
    print(f"at the end: {load_average()}")
    if args.json:
        import json

        print(json.dumps(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
