"""``ahrskit noise FILE``: noise figures of a still recording and the filter parameters they give.

Finds the still part (``--still auto``: the longest still run of
:func:`ahrskit.calibration.detect_still` with :data:`STILL_LIMITS`; or ``--still
START:END`` in seconds), computes the overlapping Allan deviation of every gyro and
accelerometer axis, fits the IEEE 952 noise model (white noise, bias instability, rate
random walk, quantisation where visible) with uncertainties, compares the white noise with
the chip's datasheet, and writes ``--out params.json`` (``{"methods": {...}}`` for every
method with noise parameters, read by ``ahrskit evaluate --params``). See docs/noise.md.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from ahrskit.calibration.still import StillLimits
from ahrskit.cli.common import add_input_arguments

#: Still detection for noise: looser than calibration's (a chip noisier than its datasheet
#: must still count as still), over 1 s windows.
STILL_LIMITS = StillLimits(window_s=1.0, max_gyr_std_rad_s=0.05, max_acc_std_m_s2=0.5,
                           min_duration_s=10.0)
_SHOWN = {
    "gyro": ("arw_rad_s_sqrt_hz", "bias_instability_rad_s", "rrw_rad_s_sqrt_s", "quantisation_rad"),
    "accel": ("vrw_m_s2_sqrt_hz", "bias_instability_m_s2", "rrw_m_s2_sqrt_s", "quantisation_m_s"),
}


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``noise``."""
    p = subparsers.add_parser(
        "noise",
        help="Allan deviation and noise model of a still recording -> filter parameters",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("file", metavar="FILE", help="recording (.h5, .csv, .mat) holding still data")
    p.add_argument("--still", default="auto", metavar="auto|START:END",
                   help="still span: auto (longest still run) or START:END in s")
    p.add_argument("--out", metavar="FILE", help="write the parameter file (JSON)")
    p.add_argument("--plot", metavar="DIR", help="write gyro and accel Allan plots to DIR")
    p.add_argument("--chip", choices=("MPU6050", "MPU9250"), default=None,
                   help="datasheet to compare with (default: the recording's device, if known)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    p.add_argument("--json", action="store_true", help="print the document as JSON")
    add_input_arguments(p)
    p.set_defaults(func=run)
    return p


def still_span(rec, spec: str) -> tuple[int, int]:
    """Sample range [start, stop) of the still part of ``rec`` (``auto`` or ``START:END`` s)."""
    from ahrskit.calibration.still import detect_still, runs

    n = len(rec)
    if spec == "auto":
        found = runs(detect_still(rec.gyr, rec.acc, rec.rate_hz, STILL_LIMITS))
        if not found:
            raise ValueError("no still part found; give it with --still START:END (seconds)")
        return max(found, key=lambda r: r[1] - r[0])
    start_text, sep, end_text = spec.partition(":")
    try:
        start_s, end_s = float(start_text), float(end_text)
    except ValueError:
        start_s = end_s = float("nan")
    if not sep or not (0.0 <= start_s < end_s):
        raise ValueError(f"--still {spec!r}: expected auto or START:END in s with START < END")
    start, stop = round(start_s * rec.rate_hz), min(round(end_s * rec.rate_hz), n)
    if stop - start < 2:
        duration = n / rec.rate_hz
        raise ValueError(f"--still {spec!r}: the span holds no samples of the {duration:g} s")
    return start, stop


def _chip(args, rec) -> str | None:
    if args.chip:
        return args.chip
    name = (rec.meta.get("device") or {}).get("name") if isinstance(rec.meta, dict) else None
    return name if name in ("MPU6050", "MPU9250") else None


def run(args) -> int:
    """Run ``ahrskit noise``."""
    from ahrskit.calibration.noise_params import analyse_still, datasheet_ratio, params_document
    from ahrskit.cli.common import load_from_args

    out = Path(args.out) if args.out else None
    if out is not None and out.exists() and not args.force:
        raise ValueError(f"{out} exists; add --force to overwrite it")
    rec = load_from_args(args, args.file)
    if rec.rate_hz is None:
        raise ValueError(f"{args.file}: the Allan deviation needs a uniform rate_hz")
    start, stop = still_span(rec, args.still)
    noise = analyse_still(rec.gyr[start:stop], rec.acc[start:stop], rec.rate_hz)
    chip = _chip(args, rec)
    doc = params_document(
        noise,
        file=str(args.file),
        still_s=[start / rec.rate_hz, stop / rec.rate_hz],
        samples=stop - start,
        rate_hz=rec.rate_hz,
        chip=chip,
        datasheet_ratio=None if chip is None else datasheet_ratio(noise, chip),
        command=" ".join(shlex.quote(a) for a in ["ahrskit", "noise", *sys.argv[2:]]),
    )
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    plots = _plots(args, noise) if args.plot else []
    if args.json:
        print(json.dumps({**doc, "plots": plots}, indent=2, allow_nan=False))
    else:
        _print_report(doc, noise, out, plots)
    return 0


def _plots(args, noise) -> list[str]:
    from ahrskit.calibration.noise_plot import plot_allan

    folder = Path(args.plot)
    return [
        str(plot_allan(noise.gyro_allan, noise.gyro, folder / "allan_gyro.png")),
        str(plot_allan(noise.accel_allan, noise.accel, folder / "allan_accel.png")),
    ]


def _print_report(doc, noise, out, plots) -> None:
    src = doc["source"]
    print(f"noise of {src['file']}: still {src['still_s'][0]:.1f}–{src['still_s'][1]:.1f} s "
          f"({src['samples']} samples at {src['rate_hz']:g} Hz)")
    for sensor, model in (("gyro", noise.gyro), ("accel", noise.accel)):
        print(f"  {sensor} (axes pooled; χ²/dof {model.residual_chi2_dof:.2f}, "
              f"rms misfit {100 * model.residual_rms_rel:.1f} %):")
        for key in _SHOWN[sensor]:
            f = model.figures[key]
            state = "" if f.visible else "  (not visible)"
            print(f"    {key:26s} {f.value:.4g} ± {f.sigma:.2g}  "
                  f"[{f.lo:.4g}, {f.hi:.4g}]{state}")
        print(f"    {'bias_instability_tau_s':26s} {model.bias_instability_tau_s:.3g}")
    ratio = src.get("datasheet_ratio")
    if ratio:
        print(f"  white noise / {src['chip']} datasheet: gyro ×{ratio['gyro']:.2f}, "
              f"accel ×{ratio['accel']:.2f}")
    if out is not None:
        print(f"  parameters for {', '.join(doc['methods'])} written to {out}")
    for p in plots:
        print(f"  plot: {p}")
