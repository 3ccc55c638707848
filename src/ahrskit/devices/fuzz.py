"""Byte-level fuzzing of the frame parser: a known stream, damaged, parsed, compared with the truth.

:func:`fuzz_parser` builds a firmware-like stream (a boot hello, sample frames at 100 Hz with a
stats frame every 100 samples and a hello on request every 1000), damages it with
:class:`ByteFaults` — bytes lost, bits flipped, runs of garbage inserted (some holding a sync
pattern or a complete false header), which also cuts frames short — and feeds it to a
:class:`~ahrskit.devices.parser.FrameParser` in chunks. A sample frame is *intact* when none of
its bytes was lost or flipped and no garbage was inserted inside it. The parser must output
exactly the intact frames: no invented sample, no device-time jump, ``dropped`` equal to the
frames lost between them. ``benchmarks/fuzz_protocol.py`` runs it on 10⁷ frames; the tests
on fewer.
"""

from __future__ import annotations

import binascii
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ahrskit.devices.parser import FrameParser
from ahrskit.devices.protocol import (
    SYNC,
    TYPE_SAMPLE,
    TYPE_V2,
    Hello,
    RawSample,
    Stats,
    encode_hello,
    encode_stats,
)

__all__ = ["ByteFaults", "FuzzResult", "fuzz_parser"]

PERIOD_US = 10_000
T0_US = 250_000
#: Sample payload as numpy packs it (the layout of ``protocol.SAMPLE_STRUCT``).
SAMPLE_DTYPE = np.dtype(
    [
        ("seq", "<u2"),
        ("t", "<u4"),
        ("acc", "<i2", 3),
        ("temp", "<i2"),
        ("gyr", "<i2", 3),
        ("mag", "<i2", 3),
        ("status", "u1"),
    ]
)
_HEADER = {
    2: SYNC + bytes((TYPE_SAMPLE | TYPE_V2, SAMPLE_DTYPE.itemsize)),
    1: SYNC + bytes((TYPE_SAMPLE, SAMPLE_DTYPE.itemsize)),
}


@dataclass(frozen=True)
class ByteFaults:
    """Per-byte fault probabilities: loss, one flipped bit, a garbage run inserted before it."""

    loss: float = 0.01
    flip: float = 0.001
    garbage: float = 0.001


@dataclass
class FuzzResult:
    """What a fuzz run found (``invented``, ``time_jumps`` and ``dropped_error`` must be 0).

    ``missed``: intact frames not output (0); ``recovered``: frames output with exactly the
    values sent although a byte of theirs was lost — when the lost last byte equals the next
    frame's first (``A5``), the bytes received are those of this frame intact and of the next
    one without its first byte (which :func:`damage` therefore does not count intact).
    """

    frames: int
    intact: int
    received: int
    invented: int
    missed: int
    recovered: int
    time_jumps: int
    dropped: int
    dropped_truth: int
    crc_errors: int
    implausible: int
    rejected_hellos: int
    device_resets: int
    bytes_in: int
    parse_s: float

    @property
    def dropped_error(self) -> int:
        """``dropped`` minus the true number of frames lost between the received ones."""
        return self.dropped - self.dropped_truth


def sample_frames(
    start: int, n: int, rng: np.random.Generator, version: int = 2
) -> tuple[np.ndarray, list[bytes]]:
    """``n`` sample payloads from frame index ``start``, and their frames."""
    k = np.arange(start, start + n, dtype=np.int64)
    p = np.zeros(n, SAMPLE_DTYPE)
    p["seq"] = k & 0xFFFF
    p["t"] = (T0_US + PERIOD_US * k) & 0xFFFFFFFF
    p["acc"] = rng.integers(-32768, 32768, (n, 3))
    p["gyr"] = rng.integers(-32768, 32768, (n, 3))
    p["mag"] = rng.integers(-32760, 32761, (n, 3))
    p["temp"] = rng.integers(-32768, 32768, n)
    p["status"] = rng.choice([1, 1, 1, 0, 3, 9], n)
    raw = p.tobytes()
    size = SAMPLE_DTYPE.itemsize
    head = _HEADER[version][2:]
    bodies = [head + raw[j * size : (j + 1) * size] for j in range(n)]
    if version == 2:
        return p, [SYNC + b + zlib.crc32(b).to_bytes(4, "little") for b in bodies]
    return p, [SYNC + b + binascii.crc_hqx(b, 0xFFFF).to_bytes(2, "big") for b in bodies]


def damage(data: bytes, starts: np.ndarray, faults: ByteFaults, rng: np.random.Generator):
    """``data`` damaged by ``faults``; and for each frame (``starts``: offsets) whether intact."""
    arr = np.frombuffer(data, np.uint8).copy()
    n = arr.size
    lost = rng.random(n) < faults.loss
    flipped = np.flatnonzero(rng.random(n) < faults.flip)
    arr[flipped] ^= (1 << rng.integers(0, 8, flipped.size)).astype(np.uint8)
    ins = np.flatnonzero(rng.random(n) < faults.garbage)
    bad = lost.copy()
    bad[flipped] = True
    inside = np.ones(n, bool)
    inside[starts] = False
    bad[ins[inside[ins]]] = True  # garbage inside a frame breaks it
    intact = np.add.reduceat(bad, starts) == 0
    # a frame whose lost last byte equals the next frame's first (A5) takes that byte: the
    # bytes received are the same as if the next frame had lost its first byte
    before = starts[1:] - 1
    intact[1:] &= ~(lost[before] & (arr[before] == SYNC[0]))
    gap = np.zeros(n, np.int64)
    gap[ins] = rng.integers(1, 33, ins.size)
    sizes = (~lost) + gap
    ends = np.cumsum(sizes)
    out = rng.integers(0, 256, int(ends[-1]) if n else 0, dtype=np.uint8)
    keep = np.flatnonzero(~lost)
    out[ends[keep] - 1] = arr[keep]
    run_starts = (ends - sizes)[ins]
    planted = run_starts[(gap[ins] >= 4) & (rng.random(ins.size) < 0.5)]
    out[planted], out[planted + 1] = SYNC[0], SYNC[1]
    false_header = planted[rng.random(planted.size) < 0.5]
    out[false_header + 2], out[false_header + 3] = data[2], data[3]  # the first frame's type
    return out.tobytes(), intact


def fuzz_parser(
    n_frames: int,
    faults: ByteFaults,
    seed: int = 0,
    block: int = 100_000,
    progress: Callable[[FuzzResult], None] | None = None,
    version: int = 2,
) -> FuzzResult:
    """Damage a stream of ``n_frames`` sample frames and check the parser's output.

    The stream (protocol ``version``) is made, damaged and parsed ``block`` frames at a time
    (bounded memory); ``progress`` gets the result so far after each block.
    """
    rng = np.random.default_rng(seed)
    parser = FrameParser()
    tally = _Tally()
    data = encode_hello(Hello(version=version))  # the boot hello arrives intact
    for start in range(0, n_frames, block):
        n = min(block, n_frames - start)
        truth, frames = sample_frames(start, n, rng, version)
        chunk, starts, is_sample = _with_other_frames(frames, start, version)
        damaged, intact = damage(chunk, starts, faults, rng)
        data += damaged
        t0 = time.process_time()
        items = parser.feed(data)
        if start + n >= n_frames:
            items += parser.finish()
        tally.parse_s += time.process_time() - t0
        tally.bytes_in += len(data)
        data = b""
        got = [i for i in items if isinstance(i, RawSample)]
        tally.add(got, start, truth, intact[is_sample])
        if progress is not None:
            progress(tally.result(start + n, parser, final=False))
    return tally.result(n_frames, parser)


class _Tally:
    """Running comparison of the parser's output with the frames sent.

    A frame may come out one block late (the parser holds bytes behind a false header with a
    long length until its CRC can be checked), so outputs are matched against the current
    and the previous block, and a block's intact frames count as missed only after the next.
    """

    def __init__(self) -> None:
        self.parse_s = 0.0
        self.bytes_in = self.intact = self.invented = self.missed = self.recovered = 0
        self.jumps = self.received = 0
        self.last: tuple[int, int] | None = None  # (frame index, output t_us) of the last
        self._prev: tuple[int, np.ndarray, np.ndarray] | None = None  # start, truth, expected

    def add(self, got: list[RawSample], start: int, truth: np.ndarray, intact: np.ndarray):
        t_out = np.array([s.t_us for s in got], dtype=np.int64)
        idx = (t_out - T0_US) // PERIOD_US  # the frame each output claims to be
        ok = _matches(got, idx - start, truth)
        expected = start + np.flatnonzero(intact)
        if self._prev is not None:
            p_start, p_truth, p_expected = self._prev
            ok |= _matches(got, idx - p_start, p_truth)
            expected = np.concatenate([p_expected, expected])
        self.invented += int((~ok).sum())
        self.recovered += int(np.setdiff1d(idx[ok], expected).size)
        left = np.setdiff1d(expected, idx[ok])
        self.missed += int(np.sum(left < start))  # the previous block's: final now
        self._prev = (start, truth, left[left >= start])
        self.intact += int(intact.sum())
        self.received += len(got)
        if got:
            first = self.last or (int(idx[0]), int(t_out[0]))
            steps = np.diff(np.concatenate([[first[1]], t_out]))
            truth_steps = np.diff(np.concatenate([[first[0]], idx])) * PERIOD_US
            self.jumps += int(np.sum(steps != truth_steps))
            self.last = (int(idx[-1]), int(t_out[-1]))

    def missed_so_far(self) -> int:
        """Missed frames, counting the last block's as final."""
        return self.missed + (0 if self._prev is None else int(self._prev[2].size))

    def result(self, frames: int, parser: FrameParser, final: bool = True) -> FuzzResult:
        st = parser.stats
        missed = self.missed_so_far() if final else self.missed
        return FuzzResult(
            frames=frames, intact=self.intact, received=self.received, invented=self.invented,
            missed=missed, recovered=self.recovered, time_jumps=self.jumps,
            dropped=st.dropped,
            dropped_truth=0 if self.last is None else self.last[0] + 1 - self.received,
            crc_errors=st.crc_errors, implausible=st.implausible,
            rejected_hellos=st.rejected_hellos, device_resets=st.device_resets,
            bytes_in=self.bytes_in, parse_s=self.parse_s,
        )  # fmt: skip


def _with_other_frames(frames: list[bytes], start: int, version: int):
    """Sample frames with a stats frame every 100 and a hello on request every 1000 samples.

    Returns the bytes, the offset of every frame, and which frames are samples.
    """
    pieces: list[bytes] = []
    is_sample: list[bool] = []
    for j, sample in enumerate(frames):
        k = start + j
        pieces.append(sample)
        is_sample.append(True)
        if k % 100 == 99:
            pieces.append(encode_stats(Stats(k, 0, 0), version))
            is_sample.append(False)
        if k % 1000 == 999:
            pieces.append(
                encode_hello(Hello(boot=False, next_seq=(k + 1) & 0xFFFF, version=version))
            )
            is_sample.append(False)
    sizes = np.array([len(x) for x in pieces])
    return b"".join(pieces), np.cumsum(sizes) - sizes, np.array(is_sample)


def _matches(got: list[RawSample], local: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Which output samples equal the sample sent as frame ``local`` of this block."""
    ok = (local >= 0) & (local < truth.size)
    if not got:
        return ok
    p = truth[np.where(ok, local, 0)]
    ok &= np.array([s.seq for s in got]) == p["seq"]
    ok &= np.array([s.temp for s in got]) == p["temp"]
    ok &= np.array([s.status for s in got]) == p["status"]
    for name in ("acc", "gyr", "mag"):
        values = np.array([getattr(s, name) or (1 << 20,) * 3 for s in got])
        ok &= np.all(values == p[name], axis=1)
    return ok
