"""The browser view under load: frame rate, stream rate and latency (headless Chromium).

Run ``.venv/bin/python benchmarks/view_latency.py [--seconds S]`` (needs selenium,
``chromium`` and ``chromium-driver``; see docs/view.md). Three runs of the simulated board
(MPU9250 on a pseudo-terminal, random motion, ``mekf``):

* **1 kHz, no page** — the device loop alone: its sample rate (samples / wall s) and the
  cost of :func:`ahrskit.view.publish.publish_block` per sample (the feed, no reader);
* **1 kHz, page open** — the same loop with a page in the browser: the loop's sample rate,
  the page's frame rate (``window.ahrskitView.frameTimes()``), the last sample shown;
* **100 Hz, page open** — latency from a block's arrival on the host (``time.time()`` when
  the loop hands it over) to the end of the animation frame that shows it (the page's
  ``performance.timeOrigin + performance.now()``; same machine, same clock). Target < 50 ms.

An idle page's frame rate is printed first, as the reference for "unchanged".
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


def frame_rate(browser, since_ms: float) -> float:
    t = [v for v in browser.execute_script("return window.ahrskitView.frameTimes()")
         if v >= since_ms]
    return (len(t) - 1) / ((t[-1] - t[0]) / 1e3) if len(t) > 1 else 0.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0, help="length of each run (s)")
    args = parser.parse_args()
    from tests._browser import open_browser, wait_for

    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    alone = stream(LiveFeed(), 1000, args.seconds)
    print(f"1 kHz, no page:   loop {alone['rate_hz']:7.1f} samples/s, dropped "
          f"{alone['dropped']}, publish_block {alone['publish_us_per_sample']:.2f} µs/sample")
    with tempfile.TemporaryDirectory() as profile:
        try:
            browser = open_browser(Path(profile))
        except BaseException as exc:  # pytest's skip: no browser here
            print(f"no browser: {exc}")
            return 1
        try:
            for rate_hz in (1000, 100):
                with ViewServer("live", port=0) as server:
                    browser.get(server.url)
                    wait_for(lambda: browser.execute_script("return window.ahrskitView.ready"))
                    time.sleep(2.0)
                    idle_from = time.time() * 1e3
                    time.sleep(2.0)
                    idle_fps = frame_rate(browser, idle_from)
                    start_ms = time.time() * 1e3
                    got = stream(server.feed, rate_hz, args.seconds)
                    fps = frame_rate(browser, start_ms)
                    shown = browser.execute_script("return window.ahrskitView.lastSampleIndex()")
                    cost = np.median(browser.execute_script(
                        "return window.ahrskitView.frameCosts()"))
                    lat = np.array([v for _, v in browser.execute_script(
                        "return window.ahrskitView.latencies()")])
                    print(f"{rate_hz:4d} Hz, page open: loop {got['rate_hz']:7.1f} samples/s, "
                          f"dropped {got['dropped']}; page {fps:5.1f} frames/s (idle "
                          f"{idle_fps:5.1f}; {cost:.1f} ms of work a frame), last sample shown "
                          f"{shown + 1}/{got['samples']}")
                    if rate_hz == 100 and lat.size:
                        print(f"     latency arrival -> frame: median {np.median(lat):5.1f} ms, "
                              f"95 % {np.percentile(lat, 95):5.1f} ms, max {lat.max():5.1f} ms "
                              f"over {lat.size} frames (target < 50 ms)")
        finally:
            browser.quit()
    return 0


if __name__ == "__main__":
    sys.exit(main())
