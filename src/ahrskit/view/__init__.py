"""A live 3-D view of the attitude in the browser, and replays of recordings and estimates.

* :class:`ViewServer` — the page's HTTP server (standard library), in a background thread.
* :class:`LiveFeed` — the lock-free state slot and ring the estimator's thread writes.
* :func:`load_replay`, :func:`replay_payload` — what ``ahrskit view FILE`` plays.

See docs/view.md.
"""

from ahrskit.view.feed import LiveFeed, stream_flags
from ahrskit.view.replay import load_replay, replay_payload
from ahrskit.view.server import DEFAULT_HOST, DEFAULT_PORT, ViewServer

__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "LiveFeed",
    "ViewServer",
    "load_replay",
    "replay_payload",
    "stream_flags",
]
