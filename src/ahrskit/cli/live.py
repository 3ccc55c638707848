"""``ahrskit live``: roll, pitch and yaw of a board (or the simulator), live in the terminal.

A rich Live panel shows the attitude in degrees, the received rate and the problem
counters; ``--plot`` adds a matplotlib window of the last seconds; ``--json`` prints a
summary at the end (with the last attitude).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import deque
from typing import Any

import numpy as np

from ahrskit.cli.common import add_device_arguments, add_method_arguments
from ahrskit.cli.record import sigterm_as_interrupt
from ahrskit.cli.view import add_view_arguments, start_view
from ahrskit.view.publish import publish_block

#: Panel refreshes per second.
REFRESH_HZ = 4.0
#: Seconds of history in the --plot window.
PLOT_WINDOW_S = 10.0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``live``."""
    p = subparsers.add_parser(
        "live",
        help="show live roll, pitch, yaw of a device (or --simulate)",
        description="Stream a device through an estimator and show roll, pitch and yaw "
        "(degrees, ZYX, ENU) with the sample rate and the drop count.",
    )
    add_device_arguments(p)
    add_method_arguments(p, many=False)
    p.add_argument("--plot", action="store_true", help="also plot the angles (matplotlib)")
    p.add_argument("--json", action="store_true", help="print a JSON summary at the end")
    p.add_argument(
        "--calibration", metavar="JSON", help="calibration (ahrskit calibrate's JSON) to apply"
    )
    add_view_arguments(p)
    p.set_defaults(func=run)
    return p


def method_overrides(method: str, items: list[str]) -> dict[str, Any]:
    """Parameters of ``method`` from ``--param M.name=value`` items (others are ignored)."""
    params: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        m, dot, name = key.rpartition(".")
        if not sep or not dot or not name:
            raise ValueError(f"bad --param {item!r}; expected METHOD.name=value")
        if m != method:
            continue
        try:
            params[name] = float(value)
        except ValueError:
            params[name] = value
    return params


class _Attitude:
    """The estimator fed sample by sample, with the device time steps."""

    def __init__(
        self, method: str, rate_hz: float, params: dict[str, Any], calibration=None
    ) -> None:
        from ahrskit import Estimator

        self.estimator = Estimator(method, rate_hz=rate_hz, **params)
        self.calibration = calibration
        self.period_s = 1.0 / rate_hz
        self.last_t: float | None = None
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.updates = 0

    def feed(self, block) -> list[tuple[float, np.ndarray]]:
        out = []
        gyr, acc, mag_block = block.gyr, block.acc, block.mag
        if self.calibration is not None:
            gyr, acc, mag_block = self.calibration.apply(gyr=gyr, acc=acc, mag=mag_block)
        for k in range(len(block)):
            t = float(block.t_s[k])
            dt = self.period_s if self.last_t is None else t - self.last_t
            self.last_t = t
            mag = None if mag_block is None else mag_block[k]
            self.quat = self.estimator.update(gyr[k], acc[k], mag, dt=dt)
            self.updates += 1
            out.append((t, self.quat))
        return out

    @property
    def euler_deg(self) -> np.ndarray:
        from ahrskit.quaternion import to_euler

        return np.degrees(to_euler(self.quat))


class _RateMeter:
    """Samples received per second of device time, over the last second of device time."""

    def __init__(self) -> None:
        self.t: deque[float] = deque()

    def add(self, t_s: np.ndarray) -> None:
        self.t.extend(float(t) for t in t_s)
        while self.t and self.t[-1] - self.t[0] > 1.0:
            self.t.popleft()

    @property
    def rate_hz(self) -> float:
        if len(self.t) < 2:
            return 0.0
        span = self.t[-1] - self.t[0]
        return (len(self.t) - 1) / span if span > 0 else 0.0


def _panel(att: _Attitude | None, rate: _RateMeter, session, method: str):
    from rich.table import Table

    stats = session.reader.stats
    table = Table(title=f"ahrskit live — {method}", show_header=False, min_width=40)
    angles = att.euler_deg if att is not None else np.full(3, np.nan)
    for name, value in zip(("roll", "pitch", "yaw"), angles, strict=True):
        table.add_row(f"{name} (°)", f"{value:8.2f}")
    table.add_row("rate (Hz)", f"{rate.rate_hz:8.1f}")
    table.add_row("received", str(stats.received))
    table.add_row("dropped", str(stats.dropped))
    table.add_row("crc errors", str(stats.crc_errors))
    table.add_row("resyncs", str(stats.resyncs))
    return table


class _Plot:
    """A matplotlib window of the last PLOT_WINDOW_S seconds of roll, pitch, yaw."""

    def __init__(self) -> None:
        import matplotlib.pyplot as plt

        self.plt = plt
        plt.ion()
        self.fig, self.ax = plt.subplots()
        self.lines = [self.ax.plot([], [], label=n)[0] for n in ("roll", "pitch", "yaw")]
        self.ax.set_xlabel("time (s)")
        self.ax.set_ylabel("angle (°)")
        self.ax.set_ylim(-180, 180)
        self.ax.legend(loc="upper left")
        self.t: deque[float] = deque()
        self.angles: deque[np.ndarray] = deque()

    def add(self, items) -> None:
        from ahrskit.quaternion import to_euler

        for t, q in items:
            self.t.append(t)
            self.angles.append(np.degrees(to_euler(q)))
        while self.t and self.t[-1] - self.t[0] > PLOT_WINDOW_S:
            self.t.popleft()
            self.angles.popleft()

    def draw(self) -> None:
        if not self.t:
            return
        t = np.asarray(self.t)
        a = np.asarray(self.angles)
        for k, line in enumerate(self.lines):
            line.set_data(t, a[:, k])
        self.ax.set_xlim(t[0], max(t[-1], t[0] + 1e-3))
        self.fig.canvas.draw_idle()
        self.plt.pause(0.001)


def run(args: argparse.Namespace) -> int:
    """Show the live attitude until --seconds, Ctrl-C, the end of a simulation or a disconnect."""
    from rich.console import Console
    from rich.live import Live

    from ahrskit.devices.session import session_from_args

    params = method_overrides(args.method, args.param)
    calibration = None
    if args.calibration:
        from ahrskit.calibration import as_calibration

        calibration = as_calibration(args.calibration)
    console = Console(stderr=args.json)
    rate = _RateMeter()
    att: _Attitude | None = None
    plot = _Plot() if args.plot else None
    interrupted = False
    view = start_view(args, "live", f"live — {args.method}")
    with sigterm_as_interrupt():
        session = session_from_args(args)
        try:
            with Live(
                _panel(att, rate, session, args.method),
                console=console,
                refresh_per_second=REFRESH_HZ,
                transient=args.json,
            ) as live:
                last_draw = 0.0
                for block in session.blocks(seconds=args.seconds):
                    if att is None:
                        att = _Attitude(args.method, session.reader.rate_hz or 100.0, params,
                                        calibration)
                    items = att.feed(block)
                    rate.add(block.t_s)
                    if plot is not None:
                        plot.add(items)
                    if view is not None:
                        publish_block(view.feed, att.estimator, items, block, session,
                                      rate.rate_hz)
                    now = time.monotonic()
                    if now - last_draw >= 1.0 / REFRESH_HZ:
                        last_draw = now
                        live.update(_panel(att, rate, session, args.method))
                        if plot is not None:
                            plot.draw()
                live.update(_panel(att, rate, session, args.method))
        except KeyboardInterrupt:
            interrupted = True
        finally:
            session.close()
            if view is not None:
                view.close()
    summary = session.summary()
    summary.update(
        {
            "method": args.method,
            "updates": 0 if att is None else att.updates,
            "euler_deg": None if att is None else [round(float(v), 3) for v in att.euler_deg],
            "interrupted": interrupted,
        }
    )
    if args.json:
        print(json.dumps(summary))
    if att is None:
        print("no samples were received: check the port, baud rate and wiring", file=sys.stderr)
        return 1
    return 0
