"""Fault injection for the simulated device: dropped frames, corrupted frames, garbage.

``--faults drop=P,corrupt=P,garbage=P,seed=N`` gives per-frame probabilities. For each
sample frame, independently: with probability ``garbage`` a run of 1–32 random bytes is sent
before it (half of the runs carry a planted sync pattern ``A5 5A`` to exercise the
parser's resynchronisation); then with probability ``drop`` the frame is not sent; otherwise
with probability ``corrupt`` one byte, or two adjacent bytes, of its payload or CRC are
XORed with a non-zero pattern — a burst of at most 16 bits, which the CRC of either protocol
version always detects, so a corrupted frame can never pass as valid.

Injected garbage never contains a complete header of a known frame type (sync, type and
the matching length): such runs are drawn again. So the parser's counters follow exactly::

    dropped    == injected.dropped + injected.corrupt
    crc_errors == injected.corrupt

Protected frames (the hello frame, the last sample of a finite stream) are never dropped or
corrupted: a gap after the last received frame could not be seen by any receiver.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ahrskit.devices.protocol import HEADER_BYTES, PAYLOAD_LENGTHS, SYNC

__all__ = ["FaultInjector", "FaultSpec"]

GARBAGE_MAX_BYTES = 32


@dataclass(frozen=True)
class FaultSpec:
    """Per-frame fault probabilities and the seed of the injector's generator."""

    drop: float = 0.0
    corrupt: float = 0.0
    garbage: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("drop", "corrupt", "garbage"):
            p = getattr(self, name)
            if not (isinstance(p, int | float) and 0.0 <= p <= 1.0):
                raise ValueError(f"fault probability {name}={p!r} must lie in [0, 1]")

    @classmethod
    def parse(cls, text: str | None) -> FaultSpec:
        """Parse ``"drop=0.01,corrupt=0.01,garbage=0.01,seed=1"`` (any subset, any order)."""
        values: dict[str, float | int] = {}
        for item in (text or "").split(","):
            item = item.strip()
            if not item:
                continue
            key, sep, value = item.partition("=")
            key = key.strip().lower()
            if not sep or key not in ("drop", "corrupt", "garbage", "seed"):
                raise ValueError(
                    f"bad fault {item!r}; expected drop=P, corrupt=P, garbage=P or seed=N"
                )
            try:
                values[key] = int(value) if key == "seed" else float(value)
            except ValueError:
                raise ValueError(f"bad value in fault {item!r}") from None
        return cls(**values)  # type: ignore[arg-type]

    @property
    def any(self) -> bool:
        """True when some fault has a non-zero probability."""
        return self.drop > 0 or self.corrupt > 0 or self.garbage > 0


@dataclass
class Injected:
    """What the injector did: frames not sent, frames corrupted, garbage runs and bytes."""

    dropped: int = 0
    corrupt: int = 0
    garbage_bytes: int = 0
    garbage_runs: int = 0
    dropped_seq: list[int] = field(default_factory=list)
    corrupt_seq: list[int] = field(default_factory=list)

    def summary(self) -> dict[str, int]:
        """The counts (without the sequence lists)."""
        d = asdict(self)
        del d["dropped_seq"], d["corrupt_seq"]
        return d


class FaultInjector:
    """Applies a :class:`FaultSpec` to frames one at a time (deterministic for a seed)."""

    def __init__(self, spec: FaultSpec) -> None:
        self.spec = spec
        self.rng = np.random.default_rng(spec.seed)
        self.injected = Injected()

    def apply(self, frame: bytes, *, protect: bool = False, seq: int | None = None) -> bytes:
        """The bytes to send for ``frame`` (possibly garbage before it, nothing, or damaged)."""
        spec, rng = self.spec, self.rng
        out = b""
        if spec.garbage > 0 and rng.random() < spec.garbage:
            junk = self._garbage()
            self.injected.garbage_runs += 1
            self.injected.garbage_bytes += len(junk)
            out += junk
        if protect:
            return out + frame
        if spec.drop > 0 and rng.random() < spec.drop:
            self.injected.dropped += 1
            if seq is not None:
                self.injected.dropped_seq.append(seq)
            return out
        if spec.corrupt > 0 and rng.random() < spec.corrupt:
            self.injected.corrupt += 1
            if seq is not None:
                self.injected.corrupt_seq.append(seq)
            return out + self._corrupt(frame)
        return out + frame

    def _garbage(self) -> bytes:
        rng = self.rng
        while True:
            n = int(rng.integers(1, GARBAGE_MAX_BYTES + 1))
            junk = bytearray(rng.integers(0, 256, n, dtype=np.uint8).tobytes())
            if n >= 2 and rng.random() < 0.5:
                k = int(rng.integers(0, n - 1))
                junk[k : k + 2] = SYNC
            if not _has_known_header(bytes(junk)):
                return bytes(junk)

    def _corrupt(self, frame: bytes) -> bytes:
        rng = self.rng
        damaged = bytearray(frame)
        k = int(rng.integers(HEADER_BYTES, len(frame)))
        damaged[k] ^= int(rng.integers(1, 256))
        if k + 1 < len(frame) and rng.random() < 0.5:
            damaged[k + 1] ^= int(rng.integers(0, 256))
        return bytes(damaged)


def _has_known_header(data: bytes) -> bool:
    """True when ``data`` holds a sync, a known type and its payload length (a full header)."""
    i = data.find(SYNC)
    while 0 <= i <= len(data) - HEADER_BYTES:
        if PAYLOAD_LENGTHS.get(data[i + 2]) == data[i + 3]:
            return True
        i = data.find(SYNC, i + 1)
    return False
