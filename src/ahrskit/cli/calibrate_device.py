"""``ahrskit calibrate --port P`` (or ``--simulate``): the paper's procedure, guided live.

Three captures, each with a progress bar: hold still (the paper's 100 samples, flat, face
up), rotate 360° about Z for 20 s, rotate 360° about Y for 20 s. Each capture is checked as
soon as it ends (a bad one can be repeated when a person is at the keyboard); then
:func:`ahrskit.calibration.calibrate_paper` gives the calibration, saved as JSON, and the
Fig. 7 plots are written. With ``--simulate`` the simulated board performs the motions.

``ahrskit.cli.calibrate`` dispatches here when a device option is given; :func:`run` reads
``args.out`` (calibration JSON, default ``calibration.json``), ``args.plots`` (folder of
the plots, default: beside the JSON), ``args.json``, ``args.method`` and
``args.expected_field_ut`` when they exist. ``--method minmax`` is the paper literally
((max+min)/2 offsets and min/max hard/soft iron); otherwise (default) the offsets are
(max+min)/2 (``mean``: the mean) and the magnetometer gets the axis-aligned ellipsoid fit of
the same two rotations, free of min/max's bias from the field's dip.
"""

from __future__ import annotations

import argparse
import json
import queue
import sys
import threading
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ahrskit.cli.common import add_device_arguments
from ahrskit.cli.record import sigterm_as_interrupt
from ahrskit.cli.view import add_view_arguments, start_view

#: Samples of the still capture (the paper's 100).
STILL_SAMPLES = 100
#: Duration of each rotation capture, s (the paper's 20 s).
ROTATION_S = 20.0
#: Length of the still blocks the simulated board streams between motions, s.
SIM_IDLE_S = 0.25


@dataclass(frozen=True)
class Step:
    """One capture of the procedure."""

    key: str
    motion: str  # simulator motion
    instruction: str
    seconds: float | None  # None: STILL_SAMPLES samples


STEPS = (
    Step("still", "still", "Lay the board flat, face up, and do not touch it.", None),
    Step(
        "rot_z",
        "rot_z",
        f"Keep it flat and turn it one full circle (360°) about Z, evenly, over "
        f"{ROTATION_S:.0f} s.",
        ROTATION_S,
    ),
    Step(
        "rot_y",
        "rot_y",
        f"Stand it on its side (Y horizontal) and turn it one full circle about Y over "
        f"{ROTATION_S:.0f} s.",
        ROTATION_S,
    ),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of a stand-alone device calibration (``ahrskit.cli.calibrate`` has its own)."""
    add_device_arguments(parser)
    parser.add_argument("--out", default="calibration.json", help="calibration JSON to write")
    parser.add_argument("--plots", default=None, help="folder of the Fig. 7 plots")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    add_view_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the guided calibration; 0 when every capture passed its checks, 1 otherwise."""
    from rich.console import Console

    as_json = bool(getattr(args, "json", False))
    console = Console(stderr=as_json)
    out = Path(getattr(args, "out", None) or "calibration.json")
    plots = Path(getattr(args, "plots", None) or out.parent)
    interactive = not args.simulate and sys.stdin.isatty()
    with sigterm_as_interrupt():
        view = start_view(args, "calibrate", "magnetometer calibration")
        session, sim = _open(args)
        if view is not None:
            from ahrskit.view.publish import CalibrationTap

            session = CalibrationTap(session, view.feed)
        try:
            captures = _captures(session, sim, console, interactive)
        finally:
            session.close()
            if view is not None:
                view.close()
    cal, advice = _calibrate(
        captures,
        session,
        getattr(args, "method", None),
        getattr(args, "expected_field_ut", None),
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    cal.save(out)
    plot_paths = _plots(cal, captures, plots)
    summary = _summary(cal, captures, session, out, plot_paths, advice)
    _report(console, summary, as_json)
    return 0 if summary["all_ok"] else 1


# -- device ----------------------------------------------------------------------------------
class _SimulatedMotions:
    """The simulated board's motions: still blocks between steps, a step's motion on cue."""

    def __init__(self, cfg, seed: int) -> None:
        from ahrskit import sim

        self.cfg = cfg
        self.rng = np.random.default_rng(seed + 1)
        self.errors = sim.datasheet_errors(cfg.name, self.rng)
        field = sim.MagneticField().with_random_distortion(self.rng) if cfg.has_mag else None
        self.field = field

    def counts(self, motion: str, seconds: float):
        from ahrskit.devices.simulator import simulated_counts

        return simulated_counts(
            self.cfg, seconds, 100, self.rng, motion, errors=self.errors, field=self.field
        )

    def idle(self, _n: int):
        return self.counts("still", SIM_IDLE_S)


def _open(args):
    from ahrskit.devices.faults import FaultSpec
    from ahrskit.devices.session import (
        open_simulated_session,
        session_from_args,
        simulated_config,
    )

    if not args.simulate:
        return session_from_args(args), None
    spec = FaultSpec.parse(getattr(args, "faults", ""))
    cfg = simulated_config(getattr(args, "device", "MPU9250"), np.random.default_rng(spec.seed))
    motions = _SimulatedMotions(cfg, spec.seed)
    session = open_simulated_session(
        cfg,
        idle=motions.idle,
        faults=spec,
        speed=getattr(args, "sim_speed", 1.0) or 1.0,
        fmt=getattr(args, "stream_format", "auto") or "auto",
    )
    return session, motions


class _Pump:
    """Reads the device in a thread, so that nothing overflows while a person reads a prompt."""

    def __init__(self, session) -> None:
        self.session = session
        self.items: queue.Queue = queue.Queue()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ahrskit-pump", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            for block in self.session.blocks(stop=self._stop.is_set):
                self.items.put((time.monotonic(), block))
        except BaseException as exc:  # handed to the main thread
            self.items.put(exc)
        self.items.put(None)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)


def _captures(session, sim, console, interactive: bool) -> dict[str, dict[str, Any]]:
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    captures: dict[str, dict[str, Any]] = {}
    pump = _Pump(session)
    try:
        k = 0
        while k < len(STEPS):
            step = STEPS[k]
            console.print(f"[bold]Step {k + 1}/{len(STEPS)}[/bold]: {step.instruction}")
            if interactive:
                input("Press Enter to start... ")
            start = time.monotonic()
            ticket = None
            if sim is not None and step.seconds is not None:
                ticket = session.simulator.queue(sim.counts(step.motion, step.seconds))
            rate = session.reader.rate_hz or 100.0
            n = STILL_SAMPLES if step.seconds is None else round(step.seconds * rate)
            with Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                TextColumn("{task.completed}/{task.total} samples"),
                TimeRemainingColumn(),
                console=console,
            ) as progress:
                task = progress.add_task(step.key, total=n)
                capture = _collect(
                    pump, n, start, ticket, lambda m, t=task: progress.update(t, completed=m)
                )
            captures[step.key] = capture
            report = _check(step, capture, rate, captures["still"]["gyr"])
            if report is not None and not report.fit_ok:
                for line in report.advice:
                    console.print(f"[yellow]{line}[/yellow]")
                if interactive and input("Repeat this step? [Y/n] ").strip().lower() != "n":
                    continue
            k += 1
    finally:
        pump.stop()
    return captures


def _collect(pump: _Pump, n: int, start: float, ticket, progress) -> dict[str, Any]:
    """``n`` samples that arrived after host time ``start`` (with the simulator: that belong
    to the queued motion ``ticket``)."""
    parts = []
    got = 0
    while got < n:
        item = pump.items.get()
        if item is None:
            raise ValueError(f"the device stopped after {got} of {n} samples of a capture")
        if isinstance(item, BaseException):
            raise item
        arrival, block = item
        if ticket is not None:
            keep = ticket.started.is_set() & (block.t_s >= ticket.start_t_s)
        else:
            keep = np.full(len(block), arrival >= start)
        if not keep.any():
            continue
        parts.append({k: getattr(block, k)[keep] for k in ("gyr", "acc", "t_s")})
        parts[-1]["mag"] = None if block.mag is None else block.mag[keep]
        got += int(keep.sum())
        progress(min(got, n))
    out: dict[str, Any] = {k: np.concatenate([p[k] for p in parts])[:n]
                           for k in ("gyr", "acc", "t_s")}
    out["mag"] = None if parts[0]["mag"] is None else np.concatenate([p["mag"] for p in parts])[:n]
    return out


def _check(step: Step, capture: dict[str, Any], rate: float, still_gyr):
    from ahrskit.calibration import check_rotation_capture, check_still_capture, gyro_offset

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if step.seconds is None:
            return check_still_capture(capture["gyr"], capture["acc"])
        if capture["mag"] is None:
            return None
        m = capture["mag"]
        center = 0.5 * (m.max(axis=0) + m.min(axis=0))
        return check_rotation_capture(
            m,
            step.key[-1],
            center_ut=center,
            gyr=capture["gyr"],
            rate_hz=rate,
            gyro_offset_rad_s=gyro_offset(still_gyr),
        )


# -- results ---------------------------------------------------------------------------------
def _calibrate(captures, session, method=None, expected_field_ut=None):
    from ahrskit.calibration import calibrate_paper

    rate = session.reader.rate_hz or 100.0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cal = calibrate_paper(
            captures["still"],
            captures["rot_z"],
            captures["rot_y"],
            method=method if method in ("minmax", "mean") else "minmax",
            mag_method="minmax" if method == "minmax" else "diagonal",
            rate_hz=rate,
            expected_field_ut=expected_field_ut,
            device=session.reader.config.to_dict(),
        )
    return cal, [str(w.message) for w in caught]


def _plots(cal, captures, folder: Path) -> list[str]:
    if cal.mag is None or captures["rot_z"]["mag"] is None:
        return []
    from ahrskit.calibration import plot_magnetometer

    raw = np.concatenate([captures["rot_z"]["mag"], captures["rot_y"]["mag"]])
    _, _, calibrated = cal.apply(mag=raw)
    folder.mkdir(parents=True, exist_ok=True)
    path = plot_magnetometer(raw, calibrated, folder / "magnetometer_calibration.png")
    return [str(path)]


def _summary(cal, captures, session, out, plot_paths, advice) -> dict[str, Any]:
    quality = {k: q.to_dict() for k, q in cal.quality.items()}
    return {
        "out": str(out),
        "plots": plot_paths,
        "samples": {k: len(c["gyr"]) for k, c in captures.items()},
        "gyro_offset_rad_s": [float(v) for v in cal.gyro_offset_rad_s],
        "accel_offset_m_s2": [float(v) for v in cal.accel_offset_m_s2],
        "mag": None if cal.mag is None else cal.mag.to_dict(),
        "quality": {
            k: {"fit_ok": q["fit_ok"], "verdict": q["verdict"]} for k, q in quality.items()
        },
        "advice": advice,
        "all_ok": all(q["fit_ok"] for q in quality.values()),
        "device": session.summary(),
    }


def _report(console, summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary))
        return
    for line in fitted_lines(summary):
        console.print(line, highlight=False)
    for key, q in summary["quality"].items():
        colour = "green" if q["fit_ok"] else "yellow"
        console.print(f"[{colour}]{key}: {q['verdict']}[/{colour}]")
    for line in summary["advice"]:
        console.print(f"[yellow]{line}[/yellow]")
    console.print(f"calibration saved to {summary['out']}")
    for path in summary["plots"]:
        console.print(f"plot: {path}")


def fitted_lines(summary: dict[str, Any]) -> list[str]:
    """The fitted values of ``summary``, one line each, unit in the name."""
    def fmt(values) -> str:
        return "[" + ", ".join(f"{v:.4g}" for v in values) + "]"

    lines = [f"gyro_offset_rad_s        {fmt(summary['gyro_offset_rad_s'])}",
             f"accel_offset_m_s2        {fmt(summary['accel_offset_m_s2'])}"]
    mag = summary["mag"]
    if mag is not None:
        lines.append(f"mag hard_iron_ut         {fmt(mag['hard_iron_ut'])}")
        lines.append("mag soft_iron_unitless   "
                     + fmt(v for row in mag["soft_iron_unitless"] for v in row))
        if mag.get("field_ut") is not None:
            lines.append(f"mag field_ut             {mag['field_ut']:.4g}")
    return lines
