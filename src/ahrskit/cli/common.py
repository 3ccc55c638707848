"""Argument helpers shared by subcommands."""

from __future__ import annotations

import argparse
import json
import math
import re
from collections.abc import Callable, Sequence


def _positive_number(what: str, unit: str):
    """An argparse ``type``: a finite number > 0 (``what`` and ``unit`` name it in errors)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{what} must be a number of {unit}; got {text!r}"
            ) from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(
                f"{what} must be a positive finite number of {unit}; got {text!r}"
            )
        return value

    return parse


def _positive_int(what: str):
    """An argparse ``type``: an integer > 0."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be an integer; got {text!r}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"{what} must be positive; got {text!r}")
        return value

    return parse


#: reST roles (``:func:`x```) and inline literals (````x````) of docstrings.
_REST = (re.compile(r":[a-z]+:`~?([^`]+)`"), re.compile(r"``([^`]+)``"))


def plain_text(doc: str | None) -> str:
    """A module docstring as plain help text: reST roles and double backquotes dropped."""
    text = doc or ""
    for pattern in _REST:
        text = pattern.sub(r"\1", text)
    return text


def add_device_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of every command that talks to a device (record, calibrate, live)."""
    g = parser.add_argument_group("device")
    g.add_argument("--port", help="serial port of the board (e.g. /dev/ttyUSB0)")
    g.add_argument(
        "--baud",
        type=_positive_int("--baud"),
        default=115200,
        help="serial baud rate (default 115200)",
    )
    g.add_argument(
        "--i2c-bus", type=int, default=None, help="read the IMU directly on this Linux I2C bus"
    )
    g.add_argument(
        "--simulate",
        action="store_true",
        help="use the built-in simulator behind a pseudo-terminal instead of hardware",
    )
    g.add_argument("--device", default="MPU9250", help="simulated chip: MPU6050 or MPU9250")
    g.add_argument(
        "--faults",
        default="",
        help="with --simulate: drop=P,corrupt=P,garbage=P,seed=N (probabilities per frame)",
    )
    g.add_argument(
        "--seconds",
        type=_positive_number("--seconds", "seconds"),
        default=None,
        help="stop after this many seconds (> 0; default: until Ctrl-C or the end)",
    )
    g.add_argument(
        "--stream-format",
        choices=("auto", "binary", "text"),
        default="auto",
        help="serial stream: ahrskit binary frames, or text lines of raw counts (CSV, "
        "i2cdevlib 'a/g:'); default: detect",
    )
    g.add_argument(
        "--sim-speed",
        type=_positive_number("--sim-speed", "times real time"),
        default=1.0,
        help="with --simulate: real-time factor of the simulated board (default 1)",
    )


def add_method_arguments(parser: argparse.ArgumentParser, *, many: bool) -> None:
    """``--method`` (repeatable when ``many``) and ``--param M.name=value``."""
    if many:
        parser.add_argument(
            "--method", action="append", dest="methods", metavar="M", help="method (repeatable)"
        )
    else:
        parser.add_argument("--method", default="mekf", help="method (default mekf)")
    parser.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="M.name=value",
        help="override one parameter of method M (repeatable)",
    )


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """``--map NAME=COLUMN`` (repeatable) and ``--strict``: how input files are read."""
    g = parser.add_argument_group("input files (see docs/formats.md)")
    g.add_argument(
        "--map",
        action="append",
        default=[],
        metavar="NAME=COLUMN",
        help="read the file's column COLUMN as ahrskit's column NAME, which names its unit "
        "(e.g. --map acc_x_g=AccX --map t_ms='Computer time'); repeatable",
    )
    g.add_argument(
        "--strict",
        action="store_true",
        help="fail on the first broken row (default: skip and report broken rows)",
    )


def parse_column_map(items: list[str]) -> dict[str, str]:
    """``["acc_x_g=AccX", ...]`` → ``{"acc_x_g": "AccX", ...}``; raise on a malformed item."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, column = item.partition("=")
        if not sep or not name.strip() or not column.strip():
            raise ValueError(f"--map {item!r}: expected NAME=COLUMN, e.g. --map acc_x_g=AccX")
        out[name.strip()] = column.strip()
    return out


def load_from_args(args: argparse.Namespace, path):
    """:func:`ahrskit.io.load` of ``path`` with the ``--map``/``--strict`` options of ``args``.

    Commands without those options (``getattr`` defaults) load as ``ahrskit.io.load(path)``.
    """
    from ahrskit.io import load

    columns = parse_column_map(getattr(args, "map", None) or [])
    return load(path, columns=columns or None, strict=bool(getattr(args, "strict", False)))


def print_listing(
    rows: Sequence[dict[str, object]],
    as_json: bool,
    title: str,
    columns: Sequence[str],
    cells: Callable[[dict[str, object]], Sequence[str]],
    *,
    notes: Sequence[str] = (),
    width: int | None = None,
    highlight_notes: bool = True,
) -> int:
    """Print ``rows`` as a JSON list (``as_json``) or as a rich table, then ``notes``.

    ``cells(row)`` gives a row's cells as rich markup (text from data must be escaped with
    ``rich.markup.escape``); ``notes`` are plain text lines printed below the table. Returns
    0, the command's exit status.
    """
    if as_json:
        print(json.dumps(list(rows), indent=2))
        return 0
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=title)
    for col in columns:
        table.add_column(col)
    for row in rows:
        table.add_row(*cells(row))
    console = Console(width=width)
    console.print(table)
    for note in notes:
        console.print(escape(note), highlight=highlight_notes)
    return 0
