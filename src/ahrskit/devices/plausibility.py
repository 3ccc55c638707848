r"""Which CRC-valid frames are believed: sequence number, device time and configuration checks.

A CRC only makes a damaged frame unlikely to pass (2⁻³² for CRC-32, 2⁻¹⁶ for CRC-16); a frame
that passed by chance carries random values. :class:`StreamGate` accepts a sample frame only
when it *continues* the accepted stream: with the sequence gap :math:`m = (s - s_{prev} - 1)
\bmod 2^{16}` and the device-time step :math:`\Delta t = (t - t_{prev}) \bmod 2^{32}` µs, a
frame continues its predecessor when

.. math::

    0 < \Delta t \le T_{max}, \qquad m \le T_{max} / T, \qquad
    \left| \frac{\Delta t}{T} - 1 - m \right| \le k + 0.05\,(m + 1)

(:math:`T` the nominal period from the hello frame, :math:`T_{max}` = ``MAX_GAP_S``,
:math:`k` = ``SLACK_PERIODS`` periods but at least ``SLACK_S``: the firmware stamps a sample
when it *sees* data-ready, up to a 25 ms bus hang late, and the Linux I2C driver with the
host's clock; 5 % for the chip's clock error. Without a known period only the first two bounds
apply, with :math:`m \le` ``MAX_GAP_FRAMES``). A frame that does not continue the stream is
held. It is believed with the next frame that continues the stream when it lies between the
two in sequence number and in time (it was stamped late); or when the next
``CONFIRM_FRAMES - 1`` frames continue *it*, and then the jump is a real one (frames lost for
longer than ``MAX_GAP_S``, or a device reset when the time went backwards). Held frames that
are never confirmed are counted in ``implausible``, never output.

Static checks (:func:`sample_problem`, :func:`hello_problem`) refuse frames whose fields are
impossible for the configuration: status bits the device never sets, magnetometer counts
beyond the AK8963's ±32760 (or non-zero without a magnetometer), hello fields out of range.
A hello frame changes the configuration only when the next sample frame agrees with it
(its sequence number follows ``next_seq``, its magnetometer fields match ``has_mag``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

from ahrskit.devices.protocol import (
    STATUS_DEVICE_BITS,
    STATUS_MAG_I2C_ERROR,
    STATUS_MAG_NEW,
    STATUS_MAG_OVERFLOW,
    Hello,
    RawSample,
    Stats,
)

__all__ = [
    "CONFIRM_FRAMES",
    "MAX_GAP_FRAMES",
    "MAX_GAP_S",
    "StreamGate",
    "hello_problem",
    "sample_problem",
]

SEQ_MOD = 1 << 16
TIME_MOD = 1 << 32
#: Longest device-time step believed from one frame, s.
MAX_GAP_S = 2.0
#: Largest sequence gap believed from one frame when the period is unknown.
MAX_GAP_FRAMES = 200
#: Timestamp latency tolerated between two frames, in periods (a 25 ms bus hang at 100 Hz)
SLACK_PERIODS = 3.0
#: ... and at least this much, s (the Linux I2C driver stamps with a loaded host's clock).
SLACK_S = 0.1
#: Frames that must agree before a jump (or the start of a stream) is believed.
CONFIRM_FRAMES = 3
#: AK8963 16-bit output range, counts (±4912 µT).
AK8963_MAX_COUNTS = 32760
_MAG_STATUS = STATUS_MAG_NEW | STATUS_MAG_OVERFLOW | STATUS_MAG_I2C_ERROR


def hello_problem(hello: Hello, version: int) -> str | None:
    """Why ``hello`` cannot come from a device speaking protocol ``version`` (None: it can)."""
    if hello.version != version:
        return f"hello says version {hello.version} in a version-{version} frame"
    if hello.gyro_fs_sel > 3 or hello.accel_fs_sel > 3 or hello.dlpf_cfg > 7:
        return "FS_SEL / AFS_SEL / DLPF_CFG out of range"
    if hello.who_am_i != 0 and not 1 <= hello.rate_hz <= 8000:
        return f"rate {hello.rate_hz} Hz"
    if hello.has_mag != (hello.mag_wia == 0x48):
        return "HAS_MAG flag disagrees with the AK8963 WIA"
    return None


def sample_problem(sample: RawSample, has_mag: bool | None) -> str | None:
    """Why ``sample`` is impossible for a device with(out) magnetometer (None: possible).

    ``has_mag`` None: not known yet (only the device-independent checks apply).
    """
    if sample.status & ~STATUS_DEVICE_BITS:
        return "status bits the device never sets"
    mag = sample.mag
    if mag is None:
        return None
    if has_mag is False and (any(mag) or sample.status & _MAG_STATUS):
        return "magnetometer data from a device without magnetometer"
    if max(mag) > AK8963_MAX_COUNTS or min(mag) < -AK8963_MAX_COUNTS:
        return "magnetometer counts beyond the AK8963 range"
    return None


def continues(prev: RawSample, seq: int, raw_t: int, period_us: float | None) -> int | None:
    """Frames missing between ``prev`` and a frame ``(seq, raw_t)`` that continues it, or None.

    ``prev.t_us`` is the raw (wrapped) device time, µs; ``period_us`` the nominal period.
    """
    dt = (raw_t - prev.t_us) % TIME_MOD
    missing = (seq - prev.seq - 1) % SEQ_MOD
    if dt == 0 or dt > MAX_GAP_S * 1e6:
        return None
    if period_us is None:
        return missing if missing <= MAX_GAP_FRAMES else None
    by_time = dt / period_us - 1.0
    slack = max(SLACK_PERIODS, SLACK_S * 1e6 / period_us) + 0.05 * (missing + 1)
    if missing > MAX_GAP_S * 1e6 / period_us or abs(by_time - missing) > slack:
        return None
    return missing


@dataclass
class Accepted:
    """Samples believed by :meth:`StreamGate.offer`, with the hello frames they confirmed."""

    items: list[Hello | RawSample | Stats] = field(default_factory=list)
    dropped: int = 0
    duplicates: int = 0
    implausible: int = 0
    resets: int = 0
    jumps: int = 0
    rejected_hellos: int = 0


class StreamGate:
    """Decides which sample frames (and hello frames) are believed; unwraps device time.

    Output samples carry ``t_us`` unwrapped past the 32-bit wrap and kept increasing across
    device resets (a new epoch starts 1 µs + the device's time after the last output).
    """

    def __init__(self, hello: Hello | None = None) -> None:
        self.hello = hello  # the configuration believed
        self.pending_hello: Hello | None = None
        self._last: RawSample | None = None  # last believed sample, t_us raw
        self._t_us = 0  # unwrapped output time of the last believed sample
        self._offset_us = 0  # added to the raw time of a new epoch
        self._chain: list[RawSample] = []  # held frames that agree with each other

    @property
    def period_us(self) -> float | None:
        """Nominal sample period of the believed configuration, µs."""
        h = self.hello
        return 1e6 / h.rate_hz if h is not None and h.rate_hz else None

    @property
    def held(self) -> int:
        """Frames held, waiting for confirmation."""
        return len(self._chain)

    def offer_hello(self, hello: Hello, out: Accepted) -> None:
        """A CRC-valid hello: believed at once when it continues the stream, else held."""
        last = self._last
        if hello.who_am_i == 0:
            out.items.append(hello)  # "no MPU found": changes no decoding; the reader reports it
            return
        if not hello.boot and last is not None:
            # an answer to "h": the stream goes on, with the configuration it had
            follows = (hello.next_seq - last.seq - 1) % SEQ_MOD <= MAX_GAP_FRAMES
            same = self.hello is None or _configuration(hello) == _configuration(self.hello)
            if follows and same:
                self._apply_hello(hello, out)
            else:
                out.rejected_hellos += 1
            return
        if self.pending_hello is not None:
            out.rejected_hellos += 1
        self.pending_hello = hello

    def offer(self, sample: RawSample, out: Accepted) -> None:
        """A CRC-valid sample frame (``t_us`` raw): output it, hold it, or refuse it."""
        hello = self.pending_hello
        if hello is not None:
            self.pending_hello = None
            if self._confirms(hello, sample):
                self._restart(hello, sample, out)
                return
            out.rejected_hellos += 1
        has_mag = None if self.hello is None else self.hello.has_mag
        if sample_problem(sample, has_mag) is not None:
            out.implausible += 1
            return
        latest = self._chain[-1] if self._chain else self._last
        if latest is not None and (sample.seq, sample.t_us) == (latest.seq, latest.t_us):
            out.duplicates += 1
            return
        last = self._last
        if last is not None:
            missing = continues(last, sample.seq, sample.t_us, self.period_us)
            if missing is not None:
                self._release_between(sample, out)
                last = self._last
                assert last is not None  # _release_between keeps a last sample
                missing = (sample.seq - last.seq - 1) % SEQ_MOD
                self._emit(sample, missing, (sample.t_us - last.t_us) % TIME_MOD, out)
                return
        self._hold(sample, out)

    def finish(self, out: Accepted) -> None:
        """End of stream: a held chain of at least two agreeing frames is believed."""
        if len(self._chain) >= 2:
            self._believe_chain(out)
        out.implausible += len(self._chain)
        self._chain = []
        if self.pending_hello is not None:
            out.rejected_hellos += 1
            self.pending_hello = None

    # -- internals ------------------------------------------------------------------------
    def _confirms(self, hello: Hello, sample: RawSample) -> bool:
        if (sample.seq - hello.next_seq) % SEQ_MOD > MAX_GAP_FRAMES:
            return False
        if sample_problem(sample, hello.has_mag) is not None:
            return False
        last = self._last  # a boot hello is a reset: the time must not continue the old stream
        return last is None or continues(last, sample.seq, sample.t_us, self.period_us) is None

    def _apply_hello(self, hello: Hello, out: Accepted) -> None:
        self.hello = hello
        out.items.append(hello)

    def _restart(self, hello: Hello, sample: RawSample, out: Accepted) -> None:
        """A boot (or first) hello confirmed by ``sample``: a new epoch from it."""
        if self._last is not None:
            out.resets += 1
            self._offset_us = self._t_us + 1
        out.implausible += len(self._chain)
        self._chain = []
        self._apply_hello(hello, out)
        self._t_us = self._offset_us
        self._emit(sample, (sample.seq - hello.next_seq) % SEQ_MOD, sample.t_us, out)

    def _release_between(self, sample: RawSample, out: Accepted) -> None:
        """``sample`` continues the stream: held frames between it and the last one, in both
        sequence number and time, are real (stamped late); the others are refused."""
        chain, self._chain = self._chain, []
        for held in chain:
            last = self._last
            assert last is not None  # called with a last sample only
            gap = (sample.seq - last.seq) % SEQ_MOD
            dt = (sample.t_us - last.t_us) % TIME_MOD
            step = (held.t_us - last.t_us) % TIME_MOD
            if 0 < (held.seq - last.seq) % SEQ_MOD < gap and 0 < step < dt:
                self._emit(held, (held.seq - last.seq - 1) % SEQ_MOD, step, out)
            else:
                out.implausible += 1

    def _hold(self, sample: RawSample, out: Accepted) -> None:
        chain = self._chain
        if chain and continues(chain[-1], sample.seq, sample.t_us, self.period_us) is not None:
            chain.append(sample)
        else:
            out.implausible += len(chain)
            self._chain = [sample]
        if len(self._chain) >= CONFIRM_FRAMES:
            self._believe_chain(out)

    def _believe_chain(self, out: Accepted) -> None:
        """The held frames agree: the stream jumped (or started, or the device reset)."""
        chain, self._chain = self._chain, []
        first, last = chain[0], self._last
        if last is None:
            self._t_us = self._offset_us
            self._emit(first, 0, first.t_us, out)
        else:
            dt = (first.t_us - last.t_us) % TIME_MOD
            if dt >= TIME_MOD // 2 or dt == 0:  # time went back: a reset whose hello was lost
                out.resets += 1
                self._offset_us = self._t_us + 1
                self._t_us = self._offset_us
                self._emit(first, 0, first.t_us, out)
            else:  # a long real gap: the device time says how many frames were lost
                out.jumps += 1
                missing = (first.seq - last.seq - 1) % SEQ_MOD
                if self.period_us:
                    by_time = dt / self.period_us - 1.0
                    missing += round((by_time - missing) / SEQ_MOD) * SEQ_MOD
                self._emit(first, max(missing, 0), dt, out)
        for prev, sample in itertools.pairwise(chain):
            missing = (sample.seq - prev.seq - 1) % SEQ_MOD
            self._emit(sample, missing, (sample.t_us - prev.t_us) % TIME_MOD, out)

    def _emit(self, sample: RawSample, missing: int, dt_us: int, out: Accepted) -> None:
        """Output ``sample`` ``dt_us`` after the previous one (mag dropped without magnetometer)."""
        self._t_us += dt_us
        self._last = sample
        out.dropped += missing
        if self.hello is None or self.hello.has_mag:
            out.items.append(sample._replace(t_us=self._t_us))
        else:
            out.items.append(sample._replace(t_us=self._t_us, mag=None))


def _configuration(hello: Hello) -> Hello:
    """``hello`` without the fields that change from one hello to the next."""
    return replace(hello, next_seq=0, boot=False)
