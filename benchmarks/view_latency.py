"""The browser view under load: frame rate, stream rate and latency (headless Chromium).

Run ``.venv/bin/python benchmarks/view_latency.py [--seconds S] [--rounds R]`` (needs
selenium, ``chromium`` and ``chromium-driver``; see docs/view.md). The simulated board
(MPU9250 on a pseudo-terminal, random motion) runs through ``mekf`` in this process:

* **1 kHz, no page** — the device loop alone: its sample rate (samples / wall s) and the
  cost of :func:`ahrskit.view.publish.publish_block` per sample;
* **100 Hz and 1 kHz, page fed / unfed** — a page is open in the browser, and the stream
  feeds it or (unfed) runs into another feed: the same load on the machine, nothing for the
  page. For each: the loop's sample rate and CPU, the page's frame rate
  (``window.ahrskitView.frameTimes()``), its work per frame, the messages it received and
  the last sample it showed. "Unchanged" compares fed with unfed at the same input rate;
  runs alternate, R rounds, medians printed;
* **latency** (100 Hz, fed) — from a block's arrival on the host (``time.time()`` when the
  loop hands it over) to the end of the animation frame that shows it (the page's
  ``performance.timeOrigin + performance.now()``; same machine, same clock). Target < 50 ms.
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


def with_page(browser, rate_hz: int, seconds: float, connected: bool) -> dict[str, float]:
    """One run with the page open, fed by the stream (``connected``) or not (the same stream
    runs into another feed: the same load on the machine, nothing for the page)."""
    from tests._browser import wait_for

    with ViewServer("live", port=0) as server:
        browser.get(server.url)
        wait_for(lambda: browser.execute_script("return window.ahrskitView.ready"))
        time.sleep(1.0)
        view = "window.ahrskitView"
        start_ms, cpu0, wall0 = time.time() * 1e3, time.process_time(), time.monotonic()
        got = stream(server.feed if connected else LiveFeed(), rate_hz, seconds)
        got["cpu"] = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        got["fps"] = frame_rate(browser, start_ms)
        got["messages"] = browser.execute_script(f"return {view}.messages()")
        got["shown"] = browser.execute_script(f"return {view}.lastSampleIndex()") + 1
        got["cost_ms"] = float(np.median(browser.execute_script(f"return {view}.frameCosts()")))
        got["latency_ms"] = [v for _, v in browser.execute_script(f"return {view}.latencies()")]
    return got


def report(rate_hz: int, connected: bool, got: dict) -> None:
    fed = "page fed   " if connected else "page unfed "
    print(f"{rate_hz:4d} Hz, {fed}: loop {got['rate_hz']:6.1f} samples/s, dropped "
          f"{got['dropped']}, python {100 * got['cpu']:3.0f} % CPU; page {got['fps']:5.1f} "
          f"frames/s, {got['cost_ms']:.1f} ms work/frame, {got['messages']} messages, "
          f"last sample shown {got['shown']}/{got['samples']}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=6.0, help="length of each run (s)")
    parser.add_argument("--rounds", type=int, default=2, help="runs at each rate, alternated")
    args = parser.parse_args()
    from tests._browser import open_browser

    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    alone = stream(LiveFeed(), 1000, args.seconds)
    print(f"1 kHz, no page:   loop {alone['rate_hz']:7.1f} samples/s, dropped "
          f"{alone['dropped']}, publish_block {alone['publish_us_per_sample']:.2f} µs/sample")
    runs: dict[tuple[int, bool], list] = {}
    with tempfile.TemporaryDirectory() as profile:
        try:
            browser = open_browser(Path(profile))
        except BaseException as exc:  # pytest's skip: no browser here
            print(f"no browser: {exc}")
            return 1
        try:
            for _ in range(args.rounds):
                for rate_hz in (100, 1000):
                    for connected in (False, True):
                        got = with_page(browser, rate_hz, args.seconds, connected)
                        runs.setdefault((rate_hz, connected), []).append(got)
                        report(rate_hz, connected, got)
        finally:
            browser.quit()
    fps = {key: float(np.median([g["fps"] for g in v])) for key, v in runs.items()}
    for rate_hz in (100, 1000):
        print(f"median frame rate at {rate_hz:4d} Hz: fed {fps[rate_hz, True]:.1f}, unfed "
              f"{fps[rate_hz, False]:.1f} frames/s (ratio "
              f"{fps[rate_hz, True] / fps[rate_hz, False]:.2f})")
    lat = np.concatenate([g["latency_ms"] for g in runs[100, True]])
    print(f"latency at 100 Hz, arrival -> frame: median {np.median(lat):.1f} ms, 95 % "
          f"{np.percentile(lat, 95):.1f} ms, max {lat.max():.1f} ms over {lat.size} frames "
          f"(target < 50 ms); load average now {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
