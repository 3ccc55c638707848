"""From a byte source to blocks of SI samples: format detection, parsing, conversion.

:class:`DeviceReader` is what the ``record``, ``calibrate`` and ``live`` commands use. It
detects the stream format (ahrskit binary frames, or text lines of third-party sketches),
waits for the hello frame to learn the chip, its ranges and the magnetometer's ASA, and
converts counts to rad/s, m/s² and µT with :func:`ahrskit.sensors.counts_to_si`.

In ``auto`` mode both parsers read every byte: the stream is binary as soon as the binary
parser believes a frame, text only after ``_AUTO_TEXT_SAMPLES`` text samples with no binary
frame (so a few leftover text lines or kilobytes of boot noise decide nothing), and it
switches over when the other format takes over the stream later (a ``t``/``b`` command, a
re-flashed board); the output time keeps increasing across a switch.

A device reset mid-stream (a confirmed boot hello) is logged and counted in
``device_resets``; the samples after it are converted with the new configuration. The
magnetometer layout of the first block stays: samples of a device that came back without
magnetometer get zero mag fields flagged ``STATUS_MAG_ABSENT``.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ahrskit.devices.parser import FrameParser, ParserStats
from ahrskit.devices.protocol import STATUS_IMU_I2C_ERROR, STATUS_MAG_ABSENT, Hello, RawSample
from ahrskit.devices.text_parser import TextLineParser

if TYPE_CHECKING:
    from ahrskit.sensors import DeviceConfig

__all__ = ["FORMATS", "DeviceReader", "SampleBlock"]

#: Stream formats: auto-detected, the binary protocol, or text lines (CSV, i2cdevlib).
FORMATS = ("auto", "binary", "text")
#: Text samples (with no binary frame among them) that decide an "auto" stream as text, or
#: switch a binary stream to text.
_AUTO_TEXT_SAMPLES = 10

log = logging.getLogger("ahrskit.devices")


@dataclass
class SampleBlock:
    """Consecutive samples in SI units.

    Attributes
    ----------
    t_s : ndarray (n,)
        Device time in s (unwrapped µs / 1e6), or host time for text streams without time.
    gyr : ndarray (n, 3)
        rad/s, sensor frame.
    acc : ndarray (n, 3)
        m/s², sensor frame.
    mag : ndarray (n, 3) or None
        µT, remapped into the accel frame, ASA applied.
    seq : ndarray (n,) int64
        Frame sequence numbers (16-bit).
    status : ndarray (n,) int64
        Status bytes (:mod:`~ahrskit.devices.protocol` ``STATUS_*``).
    """

    t_s: NDArray[np.float64]
    gyr: NDArray[np.float64]
    acc: NDArray[np.float64]
    mag: NDArray[np.float64] | None
    seq: NDArray[np.int64]
    status: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


class DeviceReader:
    """Reads a source and returns :class:`SampleBlock` objects.

    Parameters
    ----------
    source : SerialSource, I2CSource or any object with ``read()``, ``write()``
        Where the bytes come from.
    fmt : {"auto", "binary", "text"}
        Stream format.
    fallback : DeviceConfig
        Chip and ranges assumed when no hello frame arrives (text streams never send one;
        i2cdevlib's example runs the MPU6050 at ±250 °/s and ±2 g).
    hello_timeout_s : float
        How long binary samples wait for a hello frame before ``fallback`` is used; a hello
        is requested (command byte ``h``) at the start and once a second. Text streams use
        ``fallback`` at once unless ahrskit's text-mode hello line came first.
    """

    def __init__(
        self,
        source,
        *,
        fmt: str = "auto",
        fallback=None,
        hello_timeout_s: float = 2.0,
        clock=time.monotonic,
    ) -> None:
        if fmt not in FORMATS:
            raise ValueError(f"unknown stream format {fmt!r}; expected one of {FORMATS}")
        from ahrskit.sensors import device

        self.source = source
        self.fallback = fallback if fallback is not None else device("MPU9250")
        self.fmt = fmt
        self.hello_timeout_s = float(hello_timeout_s)
        self._clock = clock
        self._binary = FrameParser() if fmt in ("auto", "binary") else None
        self._text = TextLineParser() if fmt in ("auto", "text") else None
        self._pending: list[tuple[RawSample, str]] = []  # samples, and the parser of each
        self._ready: list[SampleBlock] = []  # converted before a configuration change
        self._text_run: list[RawSample] = []  # text samples since the last binary one
        self._shift_us = {"binary": 0, "text": 0}  # keeps time increasing across switches
        self._last_t_us: int | None = None
        self._with_mag: bool | None = None  # mag layout of the output, fixed by the first block
        self._t0 = clock()
        self._last_request = -np.inf
        self.config: DeviceConfig | None = None
        self.hello: Hello | None = None
        self.i2c_error_samples = 0
        self.config_assumed = False
        self.format_switches = 0
        self.no_chip_reports = 0
        self.last_read_bytes = 0
        self._request_hello()

    # -- public -------------------------------------------------------------------------
    @property
    def stats(self) -> ParserStats:
        """Counters of the parser in use (the binary one while undecided)."""
        parser = self._text if self.fmt == "text" else self._binary
        assert parser is not None
        return parser.stats

    @property
    def rate_hz(self) -> float | None:
        """Nominal rate from the hello frame (None when unknown)."""
        return float(self.hello.rate_hz) if self.hello is not None else None

    @property
    def has_mag(self) -> bool:
        """Whether samples carry magnetometer data (fixed by the first block)."""
        if self._with_mag is not None:
            return self._with_mag
        if self.config is not None:
            return self.config.has_mag and (self.hello is None or self.hello.has_mag)
        return self.fallback.has_mag

    def poll(self) -> SampleBlock | None:
        """Read what the source has, return the new samples (None when there are none yet)."""
        data = self.source.read()
        self.last_read_bytes = len(data)
        return self._process(data)

    def finish(self) -> SampleBlock | None:
        """End of stream: the samples still buffered (with the fallback config if no hello)."""
        binary = [] if self._binary is None else self._binary.finish()
        text = [] if self._text is None else self._text.feed(b"\n", self._clock())
        self._take(binary, text)
        if self.fmt == "auto":  # never decided: the format that produced samples
            if self._text is not None and not self._pending and self._text_run:
                self._switch("text")
        if self._pending and self.config is None:
            self._assume_fallback()
        return self._convert()

    def summary(self) -> dict[str, Any]:
        """Counters for the command summaries."""
        d: dict[str, Any] = self.stats.as_dict()
        d["i2c_error_samples"] = self.i2c_error_samples
        d["stream_format"] = self.fmt
        d["config_assumed"] = self.config_assumed
        d["format_switches"] = self.format_switches
        d["no_chip_reports"] = self.no_chip_reports
        dev = getattr(self._binary, "device_stats", None)
        if dev is not None:
            d["device"] = {
                "i2c_errors": dev.i2c_errors,
                "i2c_timeouts": dev.i2c_timeouts,
                "data_ready_misses": dev.data_ready_misses,
            }
        return d

    def meta(self) -> dict[str, Any]:
        """Metadata for a recording: the hello frame and the stream format."""
        return {
            "recorded_by": "ahrskit.devices",
            "stream_format": self.fmt,
            "hello": None if self.hello is None else self.hello.to_dict(),
            "config_assumed": self.config_assumed,
        }

    # -- internals ----------------------------------------------------------------------
    def _request_hello(self) -> None:
        now = self._clock()
        if self._binary is None:
            return
        if now - self._last_request >= 1.0:
            self._last_request = now
            try:
                self.source.write(b"h")
            except OSError:
                pass

    def _process(self, data: bytes) -> SampleBlock | None:
        now = self._clock()
        if data:
            binary = [] if self._binary is None else self._binary.feed(data)
            text = [] if self._text is None else self._text.feed(data, now)
            self._take(binary, text)
        if self.config is None:
            # text streams of third-party sketches have no hello: do not wait for one
            waited = now - self._t0 > self.hello_timeout_s
            if self._pending and (waited or self.fmt == "text"):
                self._assume_fallback()
            else:
                self._request_hello()
                return None
        return self._convert()

    def _take(self, binary: list, text: list[RawSample]) -> None:
        """Route the items of both parsers by the stream format, deciding / switching it."""
        if self._text is not None and self._text.hello is not None and self.hello is None:
            self._on_hello(self._text.hello)
        binary_seen = any(isinstance(i, RawSample | Hello) for i in binary)
        if self.fmt == "text":
            if binary_seen:
                self._switch("binary")
            else:
                self._pending += [(s, "text") for s in text]
                return
        if binary_seen:
            self._text_run = []
            if self.fmt == "auto":
                self.fmt = "binary"
        self._route(binary)
        self._text_run += text
        if self._text is not None and len(self._text_run) >= _AUTO_TEXT_SAMPLES:
            self._switch("text")

    def _switch(self, fmt: str) -> None:
        """The stream is (now) in format ``fmt``."""
        if self.fmt != "auto":
            self.format_switches += 1
            log.warning("the stream switched from %s to %s", self.fmt, fmt)
        self.fmt = fmt
        if fmt == "text":
            self._pending += [(s, "text") for s in self._text_run]
        self._text_run = []

    def _route(self, items) -> None:
        for item in items:
            if isinstance(item, RawSample):
                self._pending.append((item, "binary"))
            elif isinstance(item, Hello):
                self._on_hello(item)

    def _on_hello(self, hello: Hello) -> None:
        if hello.who_am_i == 0:
            if self._with_mag is None and not self._pending:
                raise ValueError(
                    "the board found no MPU6050/MPU9250 on its I2C bus (no answer at 0x68/0x69):"
                    " check SDA/SCL, VCC, GND and AD0 wiring (see the README, section Wiring)"
                )
            self.no_chip_reports += 1
            log.warning("the board reports no MPU on its I2C bus (WHO_AM_I 0); waiting for it")
            return
        new = hello.device_config()
        if self.config is not None and self._pending:
            self._ready += self._blocks()  # samples before the hello: the old configuration
        if self.hello is not None and new != self.config:
            log.warning("device reset: new configuration %s", new.to_dict())
        self.hello = hello
        self.config = new
        self.config_assumed = False

    def _assume_fallback(self) -> None:
        self.config = self.fallback
        self.config_assumed = True

    def _convert(self) -> SampleBlock | None:
        blocks, self._ready = self._ready + self._blocks(), []
        if not blocks:
            return None
        if len(blocks) == 1:
            return blocks[0]
        mag = None if blocks[0].mag is None else np.concatenate([b.mag for b in blocks])
        return SampleBlock(
            t_s=np.concatenate([b.t_s for b in blocks]),
            gyr=np.concatenate([b.gyr for b in blocks]),
            acc=np.concatenate([b.acc for b in blocks]),
            mag=mag,
            seq=np.concatenate([b.seq for b in blocks]),
            status=np.concatenate([b.status for b in blocks]),
        )

    def _blocks(self) -> list[SampleBlock]:
        """The pending samples in SI units with the current configuration."""
        from ahrskit.sensors import counts_to_si

        pending, self._pending = self._pending, []
        good = [(s, src) for s, src in pending if not s.status & STATUS_IMU_I2C_ERROR]
        self.i2c_error_samples += len(pending) - len(good)
        if not good:
            return []
        cfg = self.config
        assert cfg is not None  # samples are held until a configuration is known
        acc = np.array([s.acc for s, _ in good], dtype=np.float64)
        gyr = np.array([s.gyr for s, _ in good], dtype=np.float64)
        status = np.array([s.status for s, _ in good], dtype=np.int64)
        has = np.array([s.mag is not None for s, _ in good]) & bool(cfg.has_mag)
        if self._with_mag is None:
            self._with_mag = bool(has.any())
        counts = np.array([s.mag if s.mag is not None else (0, 0, 0) for s, _ in good], float)
        si = counts_to_si(cfg, gyr, acc, counts if cfg.has_mag else None)
        mag = None
        if self._with_mag:
            mag = (
                np.zeros((len(good), 3)) if si.mag is None else np.where(has[:, None], si.mag, 0.0)
            )
            status[~has] |= STATUS_MAG_ABSENT
        return [
            SampleBlock(
                t_s=self._times_us([(s.t_us, src) for s, src in good]) * 1e-6,
                gyr=si.gyr,
                acc=si.acc,
                mag=mag,
                seq=np.array([s.seq for s, _ in good], dtype=np.int64),
                status=status,
            )
        ]

    def _times_us(self, stamps: list[tuple[int, str]]) -> np.ndarray:
        """Sample times, µs, shifted where a format switch would make time go back."""
        out = np.empty(len(stamps), dtype=np.float64)
        step = round(1e6 / self.rate_hz) if self.rate_hz else 1
        for k, (t_us, src) in enumerate(stamps):
            t = t_us + self._shift_us[src]
            if self._last_t_us is not None and t <= self._last_t_us:
                self._shift_us[src] += self._last_t_us + step - t
                t = self._last_t_us + step
            out[k] = t
            self._last_t_us = t
        return out
