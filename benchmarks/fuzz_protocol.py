"""Fuzz the serial parser with byte loss, bit flips and garbage; print what it believed.

    .venv/bin/python benchmarks/fuzz_protocol.py [--frames 10000000] [--loss 0.01]
        [--flip 0.001] [--garbage 0.001] [--seed 0] [--block 100000] [--version 2]

A firmware-like protocol-v2 stream (100 Hz samples, a stats frame a second, a hello on
request every 10 s) is damaged per byte (see ``ahrskit.devices.fuzz``) and parsed in blocks.
Printed: invented samples (must be 0), device-time jumps (0), ``dropped`` against the truth
(difference 0), intact frames missed (0), CRC errors, frames the plausibility gate refused,
and the parser's throughput (frames and MB of damaged stream per second of parser CPU time).
``--version 1`` fuzzes the old CRC-16 frames, which a damaged frame passes once in 65,536:
the plausibility gate must then refuse what the CRC let through.
Exit status 1 if anything was invented, jumped, missed or miscounted.
"""

from __future__ import annotations

import argparse
import sys
import time

from ahrskit.devices.fuzz import ByteFaults, FuzzResult, fuzz_parser


def report(r: FuzzResult, final: bool) -> None:
    rate = r.frames / r.parse_s if r.parse_s else 0.0
    line = (
        f"frames {r.frames:>10}  intact {r.intact:>10}  received {r.received:>10}  "
        f"invented {r.invented}  time_jumps {r.time_jumps}  "
        f"missed {r.missed} (recovered {r.recovered})  "
        f"dropped {r.dropped} (truth {r.dropped_truth}, error {r.dropped_error})  "
        f"crc_errors {r.crc_errors}  implausible {r.implausible}  "
        f"rejected_hellos {r.rejected_hellos}  device_resets {r.device_resets}  "
        f"parser {rate:,.0f} frames/s, {r.bytes_in / 1e6 / max(r.parse_s, 1e-9):.2f} MB/s"
    )
    print(("RESULT " if final else "") + line, flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--frames", type=int, default=10_000_000)
    p.add_argument("--loss", type=float, default=0.01, help="probability a byte is lost")
    p.add_argument("--flip", type=float, default=0.001, help="probability a byte has a bit flip")
    p.add_argument("--garbage", type=float, default=0.001, help="probability of a garbage run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--block", type=int, default=100_000)
    p.add_argument("--version", type=int, choices=(1, 2), default=2, help="protocol version")
    p.add_argument("--quiet", action="store_true", help="print only the result")
    a = p.parse_args(argv)
    faults = ByteFaults(loss=a.loss, flip=a.flip, garbage=a.garbage)
    print(f"protocol v{a.version}; faults per byte: {faults}; seed {a.seed}", flush=True)
    t0 = time.perf_counter()
    progress = None if a.quiet else (lambda r: report(r, final=False))
    r = fuzz_parser(a.frames, faults, a.seed, a.block, progress, a.version)
    report(r, final=True)
    print(f"wall {time.perf_counter() - t0:.1f} s", flush=True)
    bad = r.invented or r.time_jumps or r.missed or r.dropped_error
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
