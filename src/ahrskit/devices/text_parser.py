"""Streaming parser of text lines of raw counts (third-party sketches, ahrskit's text mode).

Text lines carry no CRC: a line is a sample only when it has the expected number of integers,
each within the int16 range of the chip's registers; every other line is counted.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from ahrskit.devices.parser import ParserStats
from ahrskit.devices.protocol import Hello, RawSample

__all__ = ["TextLineParser"]

_SEQ_MOD = 1 << 16
_TIME_MOD = 1 << 32


class _SequenceTracker:
    """Sequence gaps (16-bit wrap) and device time unwrapping (32-bit µs wrap)."""

    def __init__(self) -> None:
        self.expected_seq: int | None = None
        self.last_raw_t: int | None = None
        self.t_us = 0  # unwrapped time of the last sample
        self.offset_us = 0
        self.period_us: float | None = None
        self.started = False

    def accept(self, seq: int, raw_t: int) -> tuple[int, int] | None:
        """``(missing, t_us)`` for a new sample, or None when it is a duplicate / stale."""
        if self.last_raw_t is None:
            t_us = self.offset_us + raw_t
            dt_us = None
        else:
            dt_us = (raw_t - self.last_raw_t) % _TIME_MOD
            t_us = self.t_us + dt_us
        missing = 0
        if self.expected_seq is not None:
            missing = (seq - self.expected_seq) % _SEQ_MOD
            if dt_us is not None and self.period_us:
                # more than 65535 lost frames, or a repeated frame: the clock tells
                frames_by_time = round(dt_us / self.period_us) - 1
                wraps = round((frames_by_time - missing) / _SEQ_MOD)
                missing += wraps * _SEQ_MOD
            if missing < 0 or (dt_us == 0 and self.started):
                return None
        self.expected_seq = (seq + 1) % _SEQ_MOD
        self.last_raw_t = raw_t
        self.t_us = t_us
        self.started = True
        return missing, t_us


_FIELD_ALIASES = {
    "ax": "ax", "ay": "ay", "az": "az", "gx": "gx", "gy": "gy", "gz": "gz",
    "mx": "mx", "my": "my", "mz": "mz", "seq": "seq", "t_us": "t_us", "status": "status",
    "accx": "ax", "accy": "ay", "accz": "az", "gyrx": "gx", "gyry": "gy", "gyrz": "gz",
    "magx": "mx", "magy": "my", "magz": "mz", "us": "t_us", "micros": "t_us",
}  # fmt: skip
_SPLIT = re.compile(r"[,;\s]+")
_I2CDEVLIB_PREFIX = "a/g:"
_POSITIONAL = {
    6: ("ax", "ay", "az", "gx", "gy", "gz"),
    9: ("ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"),
}


@dataclass
class _Layout:
    columns: tuple[str, ...]
    index: dict[str, int] = field(init=False)

    def __post_init__(self) -> None:
        self.index = {name: k for k, name in enumerate(self.columns)}


class TextLineParser:
    """Samples from text lines of raw counts, with host arrival times.

    Understood lines:

    * the i2cdevlib MPU6050_raw example: ``a/g:\\tax\\tay\\taz\\tgx\\tgy\\tgz``;
    * plain CSV (or ``;``/whitespace separated) of 6 integers ``ax,ay,az,gx,gy,gz`` or
      9 with ``mx,my,mz`` (AK8963 axes) appended;
    * any of these after a header line naming the columns (``ax``, ``gx``, ``mx``, ``seq``,
      ``t_us``, ``status``; aliases ``accX``, ``gyrX``, ``magX``, ``micros``) — ahrskit's
      own text mode prints ``seq,t_us,ax,ay,az,gx,gy,gz,mx,my,mz,status``.

    Lines starting with ``#`` are comments; the firmware's text-mode hello
    (``# ahrskit who_am_i=113 mag_wia=72 asa=176,177,165 gyro_dps=500 accel_g=4
    rate_hz=100``) sets :attr:`hello`. Every other line is counted in
    ``stats.unparseable_lines``. Without a ``t_us`` column the time is the host arrival
    time given to :meth:`feed`; without ``seq`` no drop can be detected.

    Parameters
    ----------
    has_mag : bool, optional
        Force whether mag columns are expected (default: decided per layout).
    """

    def __init__(self, has_mag: bool | None = None) -> None:
        self.stats = ParserStats()
        self.has_mag = has_mag
        self._buf = b""
        self.hello: Hello | None = None
        self._layout: _Layout | None = None
        self._seq = _SequenceTracker()
        self._last_t_us: int | None = None

    def feed(self, data: bytes, now_s: float = 0.0) -> list[RawSample]:
        """Parse complete lines in ``data`` (plus what is buffered); host time ``now_s`` in s."""
        self._buf += bytes(data)
        *lines, self._buf = self._buf.split(b"\n")
        out = []
        for raw in lines:
            sample = self._line(raw.decode("ascii", "replace").strip(), now_s)
            if sample is not None:
                out.append(sample)
        return out

    def _line(self, line: str, now_s: float) -> RawSample | None:
        if not line:
            return None
        self.stats.lines += 1
        if line.startswith("#"):
            self._comment(line)
            return None
        if line.startswith(_I2CDEVLIB_PREFIX):
            line = line[len(_I2CDEVLIB_PREFIX) :]
            layout = _Layout(_POSITIONAL[6])
        else:
            layout = None
        tokens = [t for t in _SPLIT.split(line.strip(",; \t")) if t]
        if layout is None and self._is_header(tokens):
            self._layout = _Layout(tuple(_FIELD_ALIASES[t.lower()] for t in tokens))
            return None
        values = self._ints(tokens)
        if values is None:
            self.stats.unparseable_lines += 1
            return None
        if layout is None:
            layout = self._layout or (_Layout(_POSITIONAL[len(values)]) if len(values) in
                                      _POSITIONAL else None)  # fmt: skip
        if layout is None or len(values) != len(layout.columns) or not self._in_range(values):
            self.stats.unparseable_lines += 1
            return None
        return self._sample(layout, values, now_s)

    def _comment(self, line: str) -> None:
        """``# ahrskit who_am_i=.. mag_wia=.. asa=a,b,c gyro_dps=.. accel_g=.. rate_hz=..``."""
        fields = dict(t.split("=", 1) for t in line[1:].split() if "=" in t)
        if not line[1:].split()[:1] == ["ahrskit"]:
            return
        try:
            asa = tuple(int(v) for v in fields.get("asa", "128,128,128").split(","))
            mag_wia = int(fields.get("mag_wia", "0"))
            self.hello = Hello(
                who_am_i=int(fields["who_am_i"]),
                mag_wia=mag_wia,
                has_mag=mag_wia == 0x48,
                asa=(asa[0], asa[1], asa[2]),
                gyro_fs_sel=(int(fields["gyro_dps"]) // 250).bit_length() - 1,
                accel_fs_sel=(int(fields["accel_g"]) // 2).bit_length() - 1,
                rate_hz=int(fields["rate_hz"]),
                boot=False,
            )
        except (KeyError, ValueError, IndexError):
            self.stats.unparseable_lines += 1

    @staticmethod
    def _is_header(tokens: list[str]) -> bool:
        names = [t.lower() for t in tokens]
        return (
            bool(names)
            and all(n in _FIELD_ALIASES for n in names)
            and "ax" in [_FIELD_ALIASES[n] for n in names]
        )

    @staticmethod
    def _ints(tokens: list[str]) -> list[int] | None:
        try:
            return [int(t) for t in tokens]
        except ValueError:
            return None

    @staticmethod
    def _in_range(values: list[int]) -> bool:
        return all(-(1 << 31) <= v < (1 << 32) for v in values)

    def _sample(self, layout: _Layout, values: list[int], now_s: float) -> RawSample | None:
        ix = layout.index

        def get(name: str, default: int = 0) -> int:
            return values[ix[name]] if name in ix else default

        for name in ("ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"):
            if name in ix and not -32768 <= values[ix[name]] <= 32767:
                self.stats.unparseable_lines += 1
                return None
        has_mag = ("mx" in ix) if self.has_mag is None else self.has_mag
        seq = get("seq", -1)
        if "t_us" in ix:
            raw_t = get("t_us") % _TIME_MOD
        else:
            raw_t = round(now_s * 1e6) % _TIME_MOD
            if self._last_t_us is not None and raw_t <= self._last_t_us:
                raw_t = self._last_t_us + 1  # a burst of lines in one chunk: keep order
        self._last_t_us = raw_t
        if seq < 0:
            self._seq.expected_seq = None
            seq = 0
        accepted = self._seq.accept(seq, raw_t)
        if accepted is None:
            self.stats.duplicates += 1
            return None
        missing, t_us = accepted
        if "seq" in ix:
            self.stats.dropped += missing
        self.stats.received += 1
        return RawSample(
            seq=seq,
            t_us=t_us,
            acc=(get("ax"), get("ay"), get("az")),
            temp=0,
            gyr=(get("gx"), get("gy"), get("gz")),
            mag=(get("mx"), get("my"), get("mz")) if has_mag else None,
            status=get("status"),
        )
