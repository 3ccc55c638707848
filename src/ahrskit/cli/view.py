"""``ahrskit view FILE``: replay a recording (estimated with ``--method``) or an estimate file
in the browser; and the ``--view`` options of ``live`` and ``calibrate``.

The page is served on loopback (``--host 127.0.0.1``) unless asked otherwise; the HTTP port
is ``--view-port`` (``--port`` is the serial port of the device commands). See docs/view.md.
"""

from __future__ import annotations

import argparse
import sys
import time

from ahrskit.cli.common import add_input_arguments, parse_column_map
from ahrskit.view.server import DEFAULT_HOST, DEFAULT_PORT


def add_view_arguments(parser: argparse.ArgumentParser, *, switch: bool = True) -> None:
    """``[--view] [--host H] [--view-port P]`` (``switch=False``: the page is always served)."""
    g = parser.add_argument_group("browser view")
    if switch:
        g.add_argument("--view", action="store_true",
                       help="also show it in the browser (prints the address)")
    g.add_argument("--host", default=DEFAULT_HOST,
                   help=f"address the page is served on (default {DEFAULT_HOST}: this machine "
                   "only; 0.0.0.0 exposes it to the network)")
    g.add_argument("--view-port", type=int, default=DEFAULT_PORT, metavar="N",
                   help=f"HTTP port of the page (default {DEFAULT_PORT}; 0 picks a free one)")


def start_view(args: argparse.Namespace, mode: str, title: str = "", **kwargs):
    """The :class:`~ahrskit.view.ViewServer` asked for by ``args`` (None without ``--view``);
    its address is printed on stderr."""
    if mode != "replay" and not getattr(args, "view", False):
        return None
    from ahrskit.view import ViewServer

    server = ViewServer(mode, host=args.host, port=args.view_port, title=title, **kwargs)
    print(server.notice(), file=sys.stderr, flush=True)
    return server


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``view``."""
    p = subparsers.add_parser(
        "view",
        help="replay a recording or an estimate in the browser (3-D board, plots)",
        description="Serve a page that plays FILE: a recording (estimated with --method; its "
        "reference orientation, if any, is drawn as a second board with the error plot) or "
        "an estimate file (ahrskit.io.save_estimate's .csv/.h5).",
    )
    p.add_argument("file", metavar="FILE", help="recording or estimate file")
    p.add_argument("--method", default="mekf",
                   help="method that estimates a recording (default mekf)")
    p.add_argument("--param", action="append", default=[], metavar="M.name=value",
                   help="override one parameter of method M (repeatable)")
    p.add_argument("--reference", metavar="RECORDING", default=None,
                   help="with an estimate FILE: the recording whose reference to show")
    p.add_argument("--seconds", type=float, default=None,
                   help="stop serving after this many seconds (default: until Ctrl-C)")
    add_view_arguments(p, switch=False)
    add_input_arguments(p)
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Serve the replay until Ctrl-C (or ``--seconds``)."""
    from ahrskit.cli.live import method_overrides
    from ahrskit.view import load_replay, replay_payload

    params = method_overrides(args.method, args.param)
    options = {"columns": parse_column_map(args.map) or None, "strict": args.strict}
    rep = load_replay(args.file, args.method, args.reference, load_options=options, **params)
    title = f"{rep.name} — {rep.method}" + (" vs reference" if rep.quat_ref is not None else "")
    server = start_view(args, "replay", title, replay=replay_payload(rep))
    try:
        end = None if args.seconds is None else time.monotonic() + args.seconds
        while end is None or time.monotonic() < end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0
