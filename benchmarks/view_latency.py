"""The browser view under load: frame rate, stream rate and latency (headless Chromium).

Run ``.venv/bin/python benchmarks/view_latency.py [--seconds S] [--rounds R]`` (needs
selenium, ``chromium`` and ``chromium-driver``; see docs/view.md). The simulated board
(MPU9250 on a pseudo-terminal, random motion) runs through ``mekf`` in this process:

* **1 kHz, no page** — the device loop alone: its sample rate (samples / wall s) and the
  cost of :func:`ahrskit.view.publish.publish_block` per sample;
* **100 Hz and 1 kHz, page fed / unfed** — a page is open in the browser, and the stream
  feeds it or (unfed) runs into another feed: the same load on the machine, nothing for the
  page. Each round runs a fed and an unfed page back to back at each rate (the order
  alternates between rounds), so the machine's load (other users) is nearly the same for
  both; the figure is the median over rounds of each pair's ratio fed/unfed frame rate.
  Per run: the loop's sample rate, the page's frame rate
  (``window.ahrskitView.frameTimes()``), the browser's CPU per frame (all Chromium processes,
  GPU process with SwiftShader included; from psutil), the page's own work per frame by part
  (``window.ahrskitView.profile()``, Performance API), its messages and the last sample shown;
* **latency** (100 Hz, fed) — from a block's arrival on the host (``time.time()`` when the
  loop hands it over) to the end of the animation frame that shows it (the page's
  ``performance.timeOrigin + performance.now()``; same machine, same clock). Target < 50 ms.

The load average (1 min) is printed with each pair: the machine is shared.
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


def frame_rate(browser, since_ms: float) -> float:
    t = [v for v in browser.execute_script("return window.ahrskitView.frameTimes()")
         if v >= since_ms]
    return (len(t) - 1) / ((t[-1] - t[0]) / 1e3) if len(t) > 1 else 0.0


def with_page(browser, rate_hz: int, seconds: float, connected: bool) -> dict[str, float]:
    """One run with the page open, fed by the stream (``connected``) or not (the same stream
    runs into another feed: the same load on the machine, nothing for the page)."""
    from tests._browser import wait_for

    view = "window.ahrskitView"
    with ViewServer("live", port=0) as server:
        browser.get(server.url)
        wait_for(lambda: browser.execute_script(f"return {view}.ready"))
        time.sleep(1.0)
        browser.execute_script(f"{view}.resetProfile()")
        start_ms, cpu0, wall0 = time.time() * 1e3, time.process_time(), time.monotonic()
        bcpu0 = browser_cpu_s(browser)
        got = stream(server.feed if connected else LiveFeed(), rate_hz, seconds)
        wall = time.monotonic() - wall0
        got["browser_cpu"] = (browser_cpu_s(browser) - bcpu0) / wall
        got["cpu"] = (time.process_time() - cpu0) / wall
        got["fps"] = frame_rate(browser, start_ms)
        got["messages"] = browser.execute_script(f"return {view}.messages()")
        got["shown"] = browser.execute_script(f"return {view}.lastSampleIndex()") + 1
        got["cost_ms"] = float(np.median(browser.execute_script(f"return {view}.frameCosts()")))
        prof = browser.execute_script(f"return {view}.profile()")
        frames = max(prof["renders"], 1)
        got["parts_ms"] = {p: prof[p] / frames for p in PARTS}  # per frame
        got["latency_ms"] = [v for _, v in browser.execute_script(f"return {view}.latencies()")]
    got["browser_ms_per_frame"] = 1e3 * got["browser_cpu"] / max(got["fps"], 1e-9)
    return got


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


def summary(runs: dict, ratios: dict, rates) -> None:
    med = lambda key, field: float(np.median([g[field] for g in runs[key]]))  # noqa: E731
    for rate_hz in rates:
        r = np.array(ratios[rate_hz])
        fed, unfed = (rate_hz, True), (rate_hz, False)
        print(f"{rate_hz:4d} Hz: frame rate fed {med(fed, 'fps'):.1f}, unfed "
              f"{med(unfed, 'fps'):.1f} frames/s (medians); ratio fed/unfed of back-to-back "
              f"pairs: median {np.median(r):.2f} (range {r.min():.2f}-{r.max():.2f}, {r.size} "
              f"pairs); browser CPU fed {med(fed, 'browser_ms_per_frame'):.1f}, unfed "
              f"{med(unfed, 'browser_ms_per_frame'):.1f} ms/frame; loop fed "
              f"{med(fed, 'rate_hz'):.1f}, unfed {med(unfed, 'rate_hz'):.1f} samples/s")
    lat = np.concatenate([g["latency_ms"] for g in runs[100, True]])
    if lat.size:
        print(f"latency at 100 Hz, arrival -> frame: median {np.median(lat):.1f} ms, 95 % "
              f"{np.percentile(lat, 95):.1f} ms, max {lat.max():.1f} ms over {lat.size} frames "
              "(target < 50 ms)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="length of each run (s)")
    parser.add_argument("--rounds", type=int, default=4, help="fed/unfed pairs at each rate")
    args = parser.parse_args()
    from tests._browser import open_browser

    rates = (100, 1000)
    print(f"machine: {os.cpu_count()} cores, {load_average()}")
    alone = stream(LiveFeed(), 1000, args.seconds)
    print(f"1 kHz, no page: loop {alone['rate_hz']:7.1f} samples/s, dropped "
          f"{alone['dropped']}, publish_block {alone['publish_us_per_sample']:.2f} µs/sample")
    runs: dict[tuple[int, bool], list] = {}
    ratios: dict[int, list[float]] = {r: [] for r in rates}
    with tempfile.TemporaryDirectory() as profile:
        try:
            browser = open_browser(Path(profile))
        except BaseException as exc:  # pytest's skip: no browser here
            print(f"no browser: {exc}")
            return 1
        try:
            for k in range(args.rounds):
                for rate_hz in rates:
                    print(f"round {k + 1}, {rate_hz} Hz, {load_average()}")
                    pair = {}
                    for connected in ((False, True) if k % 2 == 0 else (True, False)):
                        pair[connected] = with_page(browser, rate_hz, args.seconds, connected)
                        runs.setdefault((rate_hz, connected), []).append(pair[connected])
                        report(rate_hz, connected, pair[connected])
                    ratios[rate_hz].append(pair[True]["fps"] / max(pair[False]["fps"], 1e-9))
        finally:
            browser.quit()
    summary(runs, ratios, rates)
    print(f"at the end: {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
