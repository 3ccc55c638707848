"""Feeding a :class:`~ahrskit.view.feed.LiveFeed` from the commands' device loops.

:func:`publish_block` is what ``live --view`` calls after each block (the estimator's
quaternions, its flags and the stream counters); :class:`CalibrationTap` wraps the device
session of ``calibrate --view`` so that every magnetometer sample read reaches the page.
Both only store references and counters: the device loop never waits for a page.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

from ahrskit.view.feed import LiveFeed, stream_flags

__all__ = ["FLAGS_PERIOD_S", "CalibrationTap", "publish_block", "stream_counters"]

#: Wall-clock seconds between two refreshes of the flags and counters a page shows.
FLAGS_PERIOD_S = 0.05


def stream_counters(session, rate_hz: float | None = None) -> dict[str, Any]:
    """The reader's received/dropped/CRC-error/resync counts, and the sample rate (Hz)."""
    stats = session.reader.stats
    counters: dict[str, Any] = {
        "received": int(stats.received),
        "dropped": int(stats.dropped),
        "crc_errors": int(stats.crc_errors),
        "resyncs": int(stats.resyncs),
    }
    if rate_hz is not None:
        counters["rate_hz"] = round(float(rate_hz), 2)
    return counters


def publish_block(feed: LiveFeed, estimator, items, block, session,
                  rate_hz: float | None = None) -> None:
    """Hand one block to the page: ``items`` are the ``(t_s, quat)`` of its samples.

    The flags and counters (tens of µs to format) are refreshed at most every
    ``FLAGS_PERIOD_S`` of wall time; the samples always go.
    """
    now = time.monotonic()
    if now - feed.flags_time >= FLAGS_PERIOD_S:
        feed.flags_time = now
        feed.flags = stream_flags(estimator, block.mag is not None)
        feed.counters = stream_counters(session, rate_hz)
    feed.push(items)


class CalibrationTap:
    """A device session whose blocks also go to ``feed`` (magnetometer points, counters).

    Everything else is the wrapped session's.
    """

    def __init__(self, session, feed: LiveFeed) -> None:
        self._session = session
        self._feed = feed

    def blocks(self, *args: Any, **kwargs: Any) -> Iterator[Any]:
        """The session's blocks, unchanged."""
        for block in self._session.blocks(*args, **kwargs):
            self._feed.add_points(block.mag)
            self._feed.counters = stream_counters(self._session, self._session.reader.rate_hz)
            yield block

    def __getattr__(self, name: str) -> Any:
        return getattr(self._session, name)
