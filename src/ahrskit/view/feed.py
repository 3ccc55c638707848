"""The live state feed: written by the estimator's thread, read by the page's server thread.

The writer never waits: :meth:`LiveFeed.push` stores each sample in a fixed ring (a slot
per sample, overwritten after ``capacity`` samples) and bumps a counter; there is no lock.
The reader (:class:`FeedCursor`, one per open page) takes what arrived since its last look,
checks each slot's own index (a slot overwritten meanwhile is skipped, and counted), and
decimates it to the plot rate. One message per look (the server looks at most about once a
display frame), so a 1 kHz stream costs the page only its display rate. A message is small:
the newest state, the plot rows since the last message as quaternions (the page computes
the angles), and the flags and counters only when they changed.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

__all__ = ["PLOT_HZ", "FeedCursor", "LiveFeed", "stream_flags"]

#: Rows of the scrolling plots per second of sample time (samples between are skipped).
PLOT_HZ = 100.0
#: Decimals of a plot row's time (s) and quaternion (enough for a pixel: 1e-6 rad).
PLOT_T_DIGITS, PLOT_Q_DIGITS = 4, 6
#: Seconds between two coverage figures sent to a page (each costs ~1 ms per 4000 points).
COVERAGE_PERIOD_S = 0.25
#: Samples the ring holds (8 s at 1 kHz): a page more than this behind skips the rest.
RING_CAPACITY = 8192


class LiveFeed:
    """Latest samples of a stream, its flags and counters, and magnetometer points.

    Samples are ``(index, t_s, quat, arrival_s)``: ``index`` counts from 0 in push order,
    ``t_s`` is the device time (s), ``quat`` the estimator's ``[w, x, y, z]`` (kept, not
    copied: :meth:`ahrskit.Estimator.update` returns a new array each time) and
    ``arrival_s`` the host's wall-clock time (s, ``time.time()``) of the block's arrival.
    """

    def __init__(self, capacity: int = RING_CAPACITY) -> None:
        self.capacity = int(capacity)
        self._ring: list[tuple[int, float, Any, float] | None] = [None] * self.capacity
        self.count = 0
        self.flags: dict[str, Any] = {}
        self.counters: dict[str, Any] = {}
        self.flags_time = -math.inf  # time.monotonic() of the last flags/counters refresh
        self.points: list[list[float]] = []
        self.ended = False

    def push(self, items, arrival_s: float | None = None) -> None:
        """Append ``(t_s, quat)`` pairs (one block) that arrived at ``arrival_s`` (default now)."""
        arrival = time.time() if arrival_s is None else arrival_s
        ring, cap, k = self._ring, self.capacity, self.count
        for t, q in items:
            ring[k % cap] = (k, t, q, arrival)
            k += 1
        self.count = k

    def add_points(self, mag_ut) -> None:
        """Append magnetometer samples (N, 3) in µT (``None`` is ignored)."""
        if mag_ut is not None:
            self.points.extend(np.asarray(mag_ut, dtype=np.float64).tolist())

    def since(self, index: int) -> tuple[list[tuple[int, float, Any, float]], int]:
        """Samples from ``index`` on still in the ring, and how many were lost before them."""
        end = self.count
        start = max(index, end - self.capacity + 1)
        ring, cap = self._ring, self.capacity
        got = [ring[i % cap] for i in range(start, end)]
        # a slot the writer refilled meanwhile holds a later index: not this sample
        return [s for i, s in enumerate(got, start) if s is not None and s[0] == i], start - index


class FeedCursor:
    """One page's position in a :class:`LiveFeed`; :meth:`next_message` builds its updates."""

    def __init__(self, feed: LiveFeed, plot_hz: float = PLOT_HZ) -> None:
        self.feed = feed
        self.next_index = max(0, feed.count - 1)  # a page that opens late starts at the newest
        self.next_point = 0
        self.plot_period_s = 1.0 / plot_hz
        self.last_plot_t = -math.inf
        self.skipped = 0
        self.last_coverage = -math.inf
        self.sent: dict[str, Any] = {}  # the flags and counters the page has

    def next_message(self) -> dict[str, Any] | None:
        """What arrived since the last message (None when nothing did).

        Keys: ``state`` (the newest sample: ``i``, ``t`` s, ``q`` exact ``[w, x, y, z]``,
        ``arrival_ms``), ``plot`` (rows ``[t_s, w, x, y, z]``, at most ``plot_hz`` per
        second of sample time), ``skipped``; ``flags`` and ``counters`` when they changed;
        ``points``, ``point_total`` and (every ``COVERAGE_PERIOD_S``) ``coverage`` when
        magnetometer points arrived.
        """
        samples, lost = self.feed.since(self.next_index)
        points = self.feed.points[self.next_point:]
        if not samples and not points:
            return None
        self.skipped += lost
        self.next_point += len(points)
        msg: dict[str, Any] = {}
        for key in ("flags", "counters"):
            value = getattr(self.feed, key)
            if value != self.sent.get(key):
                msg[key] = self.sent[key] = value
        if points:
            msg["points"] = points
            msg["point_total"] = self.next_point
            now = time.monotonic()
            if now - self.last_coverage >= COVERAGE_PERIOD_S:
                self.last_coverage = now
                msg["coverage"] = mag_coverage(self.feed.points)
        if samples:
            self.next_index = samples[-1][0] + 1
            msg["state"] = self._state(samples[-1])
            msg["plot"] = self._plot_rows(samples)
            msg["skipped"] = self.skipped
        return msg

    @staticmethod
    def _state(sample) -> dict[str, Any]:
        index, t, q, arrival = sample
        return {"i": index, "t": float(t), "q": [float(v) for v in q], "arrival_ms": arrival * 1e3}

    def _plot_rows(self, samples) -> list[list[float]]:
        rows = []
        for _, t, q, _ in samples:
            if t - self.last_plot_t >= self.plot_period_s * 0.999:
                self.last_plot_t = t
                rows.append([round(float(t), PLOT_T_DIGITS),
                             *(round(float(v), PLOT_Q_DIGITS) for v in q)])
        return rows


def mag_coverage(points_ut) -> float:
    """Fraction (0..1) of the sphere's 100 direction bins holding a sample, directions taken
    about the mid-range centre ``(max + min) / 2`` (:func:`ahrskit.calibration.sphere_coverage`:
    the coverage of the calibration's quality report)."""
    from ahrskit.calibration import sphere_coverage

    m = np.asarray(points_ut, dtype=np.float64)
    if m.shape[0] < 2:
        return 0.0
    return sphere_coverage(m - 0.5 * (m.max(axis=0) + m.min(axis=0)))


def stream_flags(estimator, mag_given: bool) -> dict[str, Any]:
    """The method's flags after the last :meth:`~ahrskit.Estimator.update`, for display.

    ``mag_used`` (a magnetometer sample was given, the method fuses it and has not flagged
    it disturbed), and where the method reports them ``rest``, ``mag_disturbed``,
    ``acc_rejected`` (bool) and ``gyr_bias_deg_s`` (3 floats, °/s), all from
    :attr:`ahrskit.Estimator.diagnostics` (``gyr_bias`` there is in rad/s).
    """
    diag = estimator.diagnostics  # the public, named view of the last sample's diagnostics
    flags: dict[str, Any] = {}
    for name in ("rest", "mag_disturbed", "acc_rejected"):
        if name in diag:
            flags[name] = bool(diag[name])
    uses_mag = bool(estimator.spec.uses_mag)
    flags["mag_used"] = bool(mag_given and uses_mag and not flags.get("mag_disturbed", False))
    if "gyr_bias" in diag:
        flags["gyr_bias_deg_s"] = [round(float(v), 4) for v in np.degrees(diag["gyr_bias"])]
    return flags
