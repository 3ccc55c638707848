"""The page's HTTP server: standard library only, one thread per open page.

Routes: ``/`` the page, ``/static/NAME`` its files (package data, nothing from a CDN),
``/config.json`` what the page shows (mode, title, whether the server is reachable from
other machines), ``/events`` Server-Sent Events of a :class:`~ahrskit.view.feed.LiveFeed`
(live and calibrate modes) and ``/replay.json`` the arrays of a replay.
"""

from __future__ import annotations

import ipaddress
import json
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any

from ahrskit.view.feed import FeedCursor, LiveFeed

__all__ = ["DEFAULT_HOST", "DEFAULT_PORT", "ViewServer", "is_loopback"]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
#: The server looks for new samples this often, s (bounds the latency it adds).
POLL_S = 0.004
#: Fewest seconds between two messages to one page: about one per display frame (60 Hz),
#: each with everything since the last one.
MIN_MESSAGE_GAP_S = 1.0 / 60.0
#: A comment line keeps an idle event stream open this often, s.
KEEPALIVE_S = 1.0

_TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css",
          ".png": "image/png", ".LICENSE": "text/plain"}


def is_loopback(host: str) -> bool:
    """True when ``host`` (name or address) only accepts connections from this machine."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _static_files() -> dict[str, bytes]:
    folder = resources.files("ahrskit.view") / "static"
    return {f.name: f.read_bytes() for f in folder.iterdir() if f.is_file()}


class ViewServer:
    """Serve the view page in a background thread until :meth:`close`.

    Parameters
    ----------
    mode : {"live", "calibrate", "replay"}
        What the page shows.
    host, port : str, int
        Address to bind; port 0 picks a free one. Anything but loopback exposes the page
        (and the data) to the network: the page says so.
    feed : LiveFeed, optional
        The stream of the live and calibrate modes (a new one when omitted).
    replay : dict, optional
        The replay payload (:func:`ahrskit.view.replay.replay_payload`).
    title : str
        Shown at the top of the page.
    """

    def __init__(self, mode: str, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT,
                 feed: LiveFeed | None = None, replay: dict[str, Any] | None = None,
                 title: str = "") -> None:
        if mode not in ("live", "calibrate", "replay"):
            raise ValueError(f"view mode must be live, calibrate or replay; got {mode!r}")
        self.mode = mode
        self.feed = feed if feed is not None else LiveFeed()
        self.files = _static_files()
        self.replay_body = None if replay is None else json.dumps(replay, allow_nan=False).encode()
        self.stopping = threading.Event()
        try:
            self.httpd = ThreadingHTTPServer((host, port), _handler_for(self))
        except OSError as exc:
            raise ValueError(f"cannot serve the view on {host}:{port} ({exc.strerror}); "
                             "choose another --view-port (0 picks a free one)") from None
        self.httpd.daemon_threads = True
        self.host = host
        self.port = int(self.httpd.server_address[1])
        self.config = {"mode": mode, "title": title, "host": host, "port": self.port,
                       "exposed": not is_loopback(host)}
        self._thread = threading.Thread(target=self.httpd.serve_forever, name="ahrskit-view",
                                        kwargs={"poll_interval": 0.1}, daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        """The page's address (``0.0.0.0`` shown as this machine's loopback)."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        host = f"[{host}]" if ":" in host else host
        return f"http://{host}:{self.port}/"

    def notice(self) -> str:
        """The line to print: the address, and a warning when reachable from the network."""
        text = f"view: open {self.url} in a browser"
        if self.config["exposed"]:
            text += f" (bound to {self.host}: reachable from other machines on the network)"
        return text

    def close(self) -> None:
        """Stop serving (open pages see the stream end)."""
        self.feed.ended = True
        self.stopping.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        self._thread.join(timeout=5.0)

    def __enter__(self) -> ViewServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _handler_for(view: ViewServer) -> type[BaseHTTPRequestHandler]:
    class Handler(_Handler):
        server_view = view

    return Handler


class _Handler(BaseHTTPRequestHandler):
    server_view: ViewServer
    protocol_version = "HTTP/1.1"

    def log_message(self, format: str, *args: Any) -> None:
        """Quiet: the terminal belongs to the command's own output."""

    def do_GET(self) -> None:
        view = self.server_view
        path = self.path.split("?", 1)[0]
        if path == "/":
            self._send(view.files["index.html"], "text/html")
        elif path.startswith("/static/") and path[8:] in view.files:
            name = path[8:]
            suffix = name[name.rfind("."):]
            self._send(view.files[name], _TYPES.get(suffix, "application/octet-stream"))
        elif path == "/config.json":
            self._send(json.dumps(view.config).encode(), "application/json")
        elif path == "/replay.json" and view.replay_body is not None:
            self._send(view.replay_body, "application/json")
        elif path == "/events" and view.mode != "replay":
            self._events(view)
        else:
            self.send_error(HTTPStatus.NOT_FOUND)

    def _send(self, body: bytes, content_type: str) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _events(self, view: ViewServer) -> None:
        self.send_response(HTTPStatus.OK)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.close_connection = True
        cursor = FeedCursor(view.feed)
        last_sent = 0.0
        try:
            while True:
                ended = view.feed.ended or view.stopping.is_set()  # read before the feed
                now = time.monotonic()
                if now - last_sent < MIN_MESSAGE_GAP_S:
                    time.sleep(last_sent + MIN_MESSAGE_GAP_S - now)
                    continue
                msg = cursor.next_message()
                if msg is not None:
                    self._write_event(msg)
                    last_sent = now
                elif ended:
                    self._write_event({"ended": True})
                    return
                elif now - last_sent >= KEEPALIVE_S:
                    self.wfile.write(b": keep-alive\n\n")
                    self.wfile.flush()
                    last_sent = now
                time.sleep(POLL_S)
        except (BrokenPipeError, ConnectionResetError):
            return

    def _write_event(self, msg: dict[str, Any]) -> None:
        self.wfile.write(b"data: " + json.dumps(msg, allow_nan=False).encode() + b"\n\n")
        self.wfile.flush()
