"""``ahrskit calibrate``: calibrate one sensor from a recording, or run the guided procedure.

File mode: ``ahrskit calibrate FILE --kind mag|accel|gyro [--method M] [--out calib.json]
[--force] [--plot DIR] [--json]`` reads FILE with :func:`ahrskit.io.load`, fits with
:func:`ahrskit.calibration.calibrate_recording`, writes the calibration JSON (accepted by
``ahrskit.estimate(calibration=...)``) and prints the fitted values and the quality report
(``--json``: one JSON object on stdout, nothing else). ``--out`` is checked before any work
and an existing file is replaced only with ``--force``.

Exit status, the same rule for every kind: 0 when the calibration was written and its
report is good; 1 when it was written but the report is doubtful (``fit_ok`` false: read
the advice); 2 when nothing was written: the capture cannot determine the fit, or bad input.

Device mode (``--port``, ``--simulate`` or ``--i2c-bus``): the paper's guided procedure, in
:mod:`ahrskit.cli.calibrate_device`.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
import warnings
from pathlib import Path
from typing import Any

from ahrskit.cli.common import add_device_arguments, add_input_arguments, load_from_args
from ahrskit.cli.view import add_view_arguments

#: Exit statuses of file mode (see the module docstring).
EXIT_GOOD, EXIT_DOUBTFUL, EXIT_UNFIT = 0, 1, 2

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
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument("--plot", dest="plots", default=None, metavar="DIR", help="write plots into DIR")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    add_input_arguments(p)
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

    out_path = _usable_output(args.out, args.force)
    rec = load_from_args(args, args.file)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            cal = calibrate_recording(
                rec, args.kind, args.method, expected_field_ut=args.expected_field_ut
            )
        except UnfitCaptureError as exc:
            _print_report(args, exc.report, None, None, caught)
            return EXIT_UNFIT
    report = cal.quality[args.kind]
    out = cal.save(out_path)
    notes: list[str] = []
    plots = _write_plots(args, rec, cal, notes) if args.plots else []
    _print_report(args, report, cal, out, caught, plots, notes)
    return EXIT_GOOD if report.fit_ok else EXIT_DOUBTFUL


def _usable_output(out: str, force: bool) -> Path:
    """``out`` as a path that can be written, checked before any work, or ``ValueError``."""
    path = Path(out)
    if path.is_dir():
        raise ValueError(f"--out {out} is a folder: give a file name, e.g. {path / 'calib.json'}")
    if path.exists() and not force:
        raise ValueError(f"--out {out} exists: choose another name, or add --force to replace it")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"--out {out}: folder {parent} does not exist: create it first")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"--out {out}: folder {parent} is not writable: choose another place")
    return path


def _write_plots(args: argparse.Namespace, rec: Any, cal: Any, notes: list[str]) -> list[str]:
    from ahrskit.calibration import plot_coverage, plot_magnetometer

    folder = Path(args.plots)
    if args.kind != "mag":
        notes.append(f"--plot draws the magnetometer only; nothing drawn for {args.kind}")
        return []
    calibrated = cal.mag.apply(rec.mag)
    written = [
        plot_magnetometer(
            rec.mag, calibrated, folder / "magnetometer.png", field_ut=cal.mag.field_ut
        ),
        plot_coverage(calibrated, folder / "coverage.png"),
    ]
    return [str(p) for p in written]


def fitted_values(kind: str, cal: Any) -> dict[str, Any]:
    """The fitted parameters of ``kind`` in ``cal`` (JSON-able; unit in every key)."""
    if kind == "mag":
        return {
            "hard_iron_ut": cal.mag.hard_iron_ut.tolist(),
            "soft_iron_unitless": cal.mag.soft_iron.tolist(),
            "field_ut": cal.mag.field_ut,
        }
    if kind == "accel":
        return {
            "accel_offset_m_s2": cal.accel_offset_m_s2.tolist(),
            "accel_matrix_unitless": cal.accel_matrix.tolist(),
        }
    values: dict[str, Any] = {"gyro_offset_rad_s": cal.gyro_offset_rad_s.tolist()}
    if cal.gyro_temp_coeff_rad_s_per_c is not None:
        values["gyro_temp_coeff_rad_s_per_c"] = cal.gyro_temp_coeff_rad_s_per_c.tolist()
        values["gyro_temp_ref_c"] = cal.gyro_temp_ref_c
    return values


def _print_report(args, report, cal, out, caught, plots=(), notes=()) -> None:
    notes = [str(w.message) for w in caught] + list(notes)
    fitted = None if cal is None else fitted_values(args.kind, cal)
    if args.json:
        doc = {
            "kind": args.kind,
            "file": str(args.file),
            "out": None if out is None else str(out),
            "fitted": fitted,
            "plots": list(plots),
            "warnings": notes,
            "quality": report.to_dict(),
        }
        print(json.dumps(doc, indent=2, allow_nan=False))
        return
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)
    print(f"{args.kind} calibration ({report.method}) of {args.file}")
    for key, value in (fitted or {}).items():
        print(f"  {key:30s} {_format_value(value)}")
    print(f"  verdict: {report.verdict}")
    for key, value in report.metrics.items():
        print(f"  {key:30s} {value:.6g}")
    for advice in report.advice:
        print(f"  advice: {advice}")
    if out is not None:
        print(f"  written: {out}" + ("" if report.fit_ok else " (doubtful: read the advice)"))
    else:
        print("  nothing written: the capture cannot determine the fit")
    for p in plots:
        print(f"  plot: {p}")


def _format_value(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}"
    rows = value if isinstance(value[0], list) else [value]
    text = "; ".join(" ".join(f"{x:+.6g}" for x in row) for row in rows)
    return f"[{text}]"
