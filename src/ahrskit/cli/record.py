"""``ahrskit record``: stream a board (or the simulator) into an HDF5 / CSV recording.

Every received sample is appended and flushed at once, so Ctrl-C, SIGTERM, a pulled cable
or even SIGKILL leave a file that :func:`ahrskit.io.load` reads. A summary follows (see
the README, "Summary fields", for each field).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ahrskit.cli.common import add_device_arguments


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``record``."""
    p = subparsers.add_parser(
        "record",
        help="record a device (or --simulate) to an HDF5 or CSV file",
        description="Record raw IMU samples, converted to SI units, to FILE (.h5 or .csv). "
        "Stops after --seconds, on Ctrl-C / SIGTERM, or when the device disconnects.",
    )
    add_device_arguments(p)
    p.add_argument("--out", required=True, metavar="FILE", help="output recording (.h5/.csv)")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace --out if it exists (it is replaced only once the first sample arrives)",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=run)
    return p


@contextmanager
def sigterm_as_interrupt():
    """Within the block, SIGTERM raises KeyboardInterrupt (so files are closed cleanly)."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def stop_on_signals():
    """Within the block, Ctrl-C and SIGTERM set the returned event instead of raising.

    The recording loop checks it between appends, so a signal never lands in the middle of
    a write (which could leave the datasets of an HDF5 file with different lengths).
    """
    stop = threading.Event()

    def handler(signum, frame):
        stop.set()

    previous = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    except ValueError:  # not the main thread: leave the handlers alone
        pass
    try:
        yield stop
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def run(args: argparse.Namespace) -> int:
    """Record; returns 0 when samples were written, 1 when none arrived."""
    from ahrskit.devices.session import session_from_args

    check_output_path(args.out, force=args.force)
    started = time.monotonic()
    writer = None
    times: list[np.ndarray] = []
    span = [np.nan, np.nan]  # first and last sample time, s
    with stop_on_signals() as stop:
        session = session_from_args(args)
        simulated = session.simulator is not None
        try:
            progress = _Progress(enabled=not args.json and sys.stderr.isatty())
            for block in session.blocks(seconds=args.seconds, stop=stop.is_set):
                if writer is None:
                    writer = _open_writer(args.out, session, overwrite=args.force)
                writer.append(
                    block.t_s, block.gyr, block.acc, block.mag, seq=block.seq, status=block.status
                )
                if simulated or not times:  # the simulator's truth needs every time
                    times.append(block.t_s)
                span[1:] = [float(block.t_s[-1])]
                progress.update(writer.n_samples, session.reader.stats)
        finally:
            if writer is not None:
                writer.close()
            session.close()
    reference = None
    if writer is not None and simulated:
        reference = session.true_orientation(np.concatenate(times))
        if reference is not None:
            store_reference(args.out, reference)
    if times:
        span[0] = float(times[0][0])
    interrupted = stop.is_set()
    summary = _summary(session, writer, span, interrupted, time.monotonic() - started, args.out)
    summary["reference"] = "simulator truth" if reference is not None else None
    _print_summary(summary, args.json)
    return 0 if summary["samples_written"] > 0 else 1


#: Suffixes ``record`` writes (the formats of :func:`ahrskit.io.writer.open_writer`).
RECORDING_SUFFIXES = (".h5", ".hdf5", ".csv")


def check_output_path(path: str | Path, *, force: bool) -> None:
    """Refuse an output ``path`` that cannot or must not be written, before any work starts.

    Raises ``ValueError`` naming the fix when the suffix is not a recording format, the
    folder is missing or not writable, the path is a folder, or the file exists and
    ``force`` is False.
    """
    path = Path(path)
    if path.suffix.lower() not in RECORDING_SUFFIXES:
        raise ValueError(
            f"--out {path}: unknown recording suffix {path.suffix!r}; use .h5, .hdf5 or .csv"
        )
    folder = path.parent
    if not folder.is_dir():
        raise ValueError(
            f"--out {path}: the folder {folder} does not exist; create it first "
            f"(mkdir -p {folder}) or choose another --out"
        )
    if path.is_dir():
        raise ValueError(f"--out {path} is a folder; give a file name such as {path / 'run.h5'}")
    if path.exists() and not force:
        raise ValueError(
            f"--out {path} exists; pass --force to replace it, or choose another --out"
        )
    target = path if path.exists() else folder
    if not os.access(target, os.W_OK):
        raise ValueError(f"--out {path}: {target} is not writable; choose another --out")


def _open_writer(path, session, *, overwrite: bool):
    from ahrskit.io.writer import open_writer

    reader = session.reader
    return open_writer(
        path, device=reader.config.to_dict(), rate_hz=reader.rate_hz, meta=reader.meta(),
        overwrite=overwrite,
    )


def store_reference(path: str | Path, quat: np.ndarray) -> None:
    """Add the reference orientation ``quat`` (N, 4), sensor-to-ENU, to a closed recording.

    HDF5: a dataset ``quat_ref`` (N, 4) beside the samples. CSV: columns ``quat_ref_w`` ..
    ``quat_ref_z`` appended to every row, written to a temporary file that then replaces
    the recording (a crash leaves the recording without the reference, never damaged).
    """
    path = Path(path)
    if path.suffix.lower() != ".csv":
        import h5py

        with h5py.File(path, "r+") as h5:
            ds = h5.create_dataset("quat_ref", data=np.asarray(quat, np.float64))
            ds.attrs["unit"] = "1"
            ds.attrs["frame"] = "sensor-to-ENU, Hamilton [w, x, y, z]"
        return
    tmp = path.with_name(path.name + ".tmp")
    rows = iter(np.asarray(quat, np.float64))
    with open(path, encoding="utf-8") as src, open(tmp, "w", encoding="utf-8") as dst:
        header_seen = False
        for line in src:
            line = line.rstrip("\n")
            if line.startswith("#") or not line:
                dst.write(line + "\n")
            elif not header_seen:
                header_seen = True
                dst.write(line + ",quat_ref_w,quat_ref_x,quat_ref_y,quat_ref_z\n")
            else:
                dst.write(line + "," + ",".join(repr(float(v)) for v in next(rows)) + "\n")
    os.replace(tmp, path)


def _summary(session, writer, times, interrupted, wall_s, out) -> dict[str, Any]:
    counters = session.summary()
    n = 0 if writer is None else writer.n_samples
    span = times[1] - times[0] if n > 1 else 0.0
    summary: dict[str, Any] = {
        "received": counters["received"],
        "samples_written": n,
        "dropped": counters["dropped"],
        "crc_errors": counters["crc_errors"],
        "resyncs": counters["resyncs"],
    }
    if "injected" in counters:
        summary["injected"] = counters.pop("injected")
    summary.update({k: v for k, v in counters.items() if k not in summary})
    summary.update(
        {
            "rate_hz": round((n - 1) / span, 3) if n > 1 and span > 0 else None,
            "nominal_rate_hz": session.reader.rate_hz,
            "duration_s": round(span, 6),
            "wall_s": round(wall_s, 3),
            "interrupted": interrupted,
            "out": str(out) if writer is not None else None,
        }
    )
    return summary


def _print_summary(summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title="ahrskit record", show_header=False)
    for key, value in summary.items():
        table.add_row(key, str(value))
    Console().print(table)
    if summary["samples_written"] == 0:
        print("no samples were received: check the port, baud rate and wiring", file=sys.stderr)


class _Progress:
    """One status line on stderr (only on a terminal)."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self._last = -np.inf

    def update(self, n: int, stats) -> None:
        now = time.monotonic()
        if not self.enabled or now - self._last < 0.5:
            return
        self._last = now
        sys.stderr.write(
            f"\r{n} samples  dropped {stats.dropped}  crc errors {stats.crc_errors}  "
            f"resyncs {stats.resyncs}   "
        )
        sys.stderr.flush()
