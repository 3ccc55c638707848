"""``ahrskit calibrate``: calibrate one sensor from a recording, or run the guided procedure.

File mode: ``ahrskit calibrate FILE --kind mag|accel|gyro [--method M] [--out calib.json]
[--plot DIR] [--json]`` reads FILE with :func:`ahrskit.io.load`, fits with
:func:`ahrskit.calibration.calibrate_recording`, writes the calibration JSON (accepted by
``ahrskit.estimate(calibration=...)``) and prints the quality report. Exit status 0 when the
calibration was written (its verdict may still be doubtful: read it), 2 when the capture could
not determine the fit (nothing written) or the input is bad.

Device mode (``--port``, ``--simulate`` or ``--i2c-bus``): the paper's guided procedure, in
:mod:`ahrskit.cli.calibrate_device`.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import warnings
from pathlib import Path
from typing import Any

from ahrskit.cli.common import add_device_arguments
from ahrskit.cli.view import add_view_arguments

KINDS = ("mag", "accel", "gyro")
METHODS = ("ellipsoid", "minmax", "mean", "diagonal")


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``calibrate``."""
    p = subparsers.add_parser(
        "calibrate",
        help="calibrate from a recording (FILE --kind ...) or a device (--port/--simulate)",
        description="Calibrate the magnetometer (hard/soft iron), accelerometer (six-position) "
        "or gyro (bias and noise) from a recording; with a device option, run the paper's "
        "guided procedure (still, 360° about Z, 360° about Y).",
    )
    p.add_argument("file", nargs="?", metavar="FILE", help="recording (.h5/.hdf5/.csv/.mat)")
    p.add_argument("--kind", choices=KINDS, help="sensor to calibrate (file mode; required)")
    p.add_argument(
        "--method",
        choices=METHODS,
        default=None,
        help="mag: ellipsoid (default), minmax, diagonal; accel: ellipsoid (six-position, "
        "default), minmax or mean (paper, flat still); gyro: mean (default) or minmax",
    )
    p.add_argument(
        "--expected-field-ut",
        type=float,
        default=None,
        metavar="B",
        help="mag: local field magnitude in µT (sets the calibrated norm; checked)",
    )
    p.add_argument(
        "--out", default="calibration.json", metavar="JSON", help="output calibration JSON"
    )
    p.add_argument("--plot", dest="plots", default=None, metavar="DIR", help="write plots into DIR")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    add_device_arguments(p)
    add_view_arguments(p)  # device mode: --view shows the magnetometer sphere filling
    p.set_defaults(func=run)
    return p


def _device_mode(args: argparse.Namespace) -> bool:
    return bool(
        getattr(args, "port", None)
        or getattr(args, "simulate", False)
        or getattr(args, "i2c_bus", None) is not None
    )


def run(args: argparse.Namespace) -> int:
    """Dispatch to the device procedure or calibrate FILE; returns the exit status."""
    if _device_mode(args):
        return int(importlib.import_module("ahrskit.cli.calibrate_device").run(args) or 0)
    if not args.file:
        raise ValueError("give a recording FILE (with --kind), or a device (--port/--simulate)")
    if args.kind is None:
        raise ValueError("--kind mag|accel|gyro is required with a FILE")
    from ahrskit.calibration import UnfitCaptureError, calibrate_recording
    from ahrskit.io import load

    rec = load(args.file)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            cal = calibrate_recording(
                rec, args.kind, args.method, expected_field_ut=args.expected_field_ut
            )
        except UnfitCaptureError as exc:
            _print_report(args, exc.report, None, caught)
            return 2
    report = cal.quality[args.kind]
    out = cal.save(args.out)
    plots = _write_plots(args, rec, cal) if args.plots else []
    _print_report(args, report, out, caught, plots)
    return 0


def _write_plots(args: argparse.Namespace, rec: Any, cal: Any) -> list[str]:
    from ahrskit.calibration import plot_coverage, plot_magnetometer

    folder = Path(args.plots)
    if args.kind != "mag":
        print(f"note: --plot draws the magnetometer only; nothing drawn for {args.kind}")
        return []
    calibrated = cal.mag.apply(rec.mag)
    written = [
        plot_magnetometer(
            rec.mag, calibrated, folder / "magnetometer.png", field_ut=cal.mag.field_ut
        ),
        plot_coverage(calibrated, folder / "coverage.png"),
    ]
    return [str(p) for p in written]


def _print_report(args, report, out, caught, plots=()) -> None:
    notes = [str(w.message) for w in caught]
    if args.json:
        doc = {
            "kind": args.kind,
            "file": str(args.file),
            "out": None if out is None else str(out),
            "plots": list(plots),
            "warnings": notes,
            "quality": report.to_dict(),
        }
        print(json.dumps(doc, indent=2, allow_nan=False))
        return
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    print(f"{args.kind} calibration ({report.method}) of {args.file}")
    print(f"  verdict: {report.verdict}")
    for key, value in report.metrics.items():
        print(f"  {key:30s} {value:.6g}")
    for advice in report.advice:
        print(f"  advice: {advice}")
    if out is not None:
        print(f"  written: {out}")
    else:
        print("  nothing written: the capture cannot determine the fit")
    for p in plots:
        print(f"  plot: {p}")
