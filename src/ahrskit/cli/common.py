"""Argument helpers shared by subcommands."""

from __future__ import annotations

import argparse
import re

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
    g.add_argument("--baud", type=int, default=115200, help="serial baud rate (default 115200)")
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
    g.add_argument("--seconds", type=float, default=None, help="stop after this many seconds")
    g.add_argument(
        "--stream-format",
        choices=("auto", "binary", "text"),
        default="auto",
        help="serial stream: ahrskit binary frames, or text lines of raw counts (CSV, "
        "i2cdevlib 'a/g:'); default: detect",
    )
    g.add_argument(
        "--sim-speed",
        type=float,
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
