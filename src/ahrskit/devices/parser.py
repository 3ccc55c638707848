"""Streaming parser of the binary protocol: bytes in arbitrary chunks → believed samples.

:class:`FrameParser` reads the binary protocol of :mod:`ahrskit.devices.protocol`;
:class:`~ahrskit.devices.text_parser.TextLineParser` reads the text output of common
third-party sketches (CSV of raw counts, the i2cdevlib ``a/g:`` lines) and ahrskit's own
text mode. Both count in :class:`ParserStats`.

Neither invents a sample nor drops one silently: every byte that is not part of an
accepted frame is counted in ``garbage_bytes``, every rejected frame in ``crc_errors`` (a
sync pattern that starts no plausible frame is counted in ``false_syncs``), every CRC-valid
frame that :class:`~ahrskit.devices.plausibility.StreamGate` does not believe in
``implausible``, every gap of the 16-bit sequence counter in ``dropped``.
"""

from __future__ import annotations

import binascii
import zlib
from dataclasses import asdict, dataclass

from ahrskit.devices.plausibility import Accepted, StreamGate, hello_problem
from ahrskit.devices.protocol import (
    HEADER_BYTES,
    PAYLOAD_LENGTHS,
    SYNC,
    TYPE_HELLO,
    TYPE_SAMPLE,
    TYPE_STATS,
    TYPE_V2,
    Hello,
    RawSample,
    Stats,
    decode_hello,
    decode_sample_payload,
    decode_stats,
)

__all__ = ["FrameParser", "ParserStats"]


@dataclass
class ParserStats:
    """What a parser saw.

    Attributes
    ----------
    received : int
        Sample frames believed (CRC good, plausible) and handed on.
    dropped : int
        Samples missing from the sequence counter (frames never received or rejected).
    crc_errors : int
        Frames with a valid header (sync, known type, its length) whose CRC failed.
    false_syncs : int
        Sync patterns that started no frame: a known type with the wrong length, or an
        unknown type whose CRC failed.
    resyncs : int
        Times the parser lost frame alignment and scanned for the sync bytes again.
    garbage_bytes : int
        Bytes that belonged to no accepted frame (including bytes of rejected frames).
    hello_frames, stats_frames : int
        Hello / stats frames accepted.
    unknown_types : int
        Frames with a good CRC and a type this parser does not know (skipped).
    duplicates : int
        Sample frames whose sequence number was not ahead of the previous one (skipped).
    device_resets : int
        Device restarts after samples had arrived (a confirmed boot hello, or frames agreeing
        on a time that went back); the output time keeps increasing.
    implausible : int
        CRC-valid sample frames not believed: impossible fields, or a jump in sequence number
        or device time that the following frames did not confirm.
    rejected_hellos : int
        CRC-valid hello frames not believed (impossible fields, or not confirmed by the next
        sample frame); they changed no configuration.
    time_jumps : int
        Jumps of sequence number or device time beyond what one frame may claim, believed
        because the next frames confirmed them (a long loss, a stall of the sender).
    lines, unparseable_lines : int
        Text lines seen / text lines that were not a sample (text parser only).
    """

    received: int = 0
    dropped: int = 0
    crc_errors: int = 0
    false_syncs: int = 0
    resyncs: int = 0
    garbage_bytes: int = 0
    hello_frames: int = 0
    stats_frames: int = 0
    unknown_types: int = 0
    duplicates: int = 0
    device_resets: int = 0
    implausible: int = 0
    rejected_hellos: int = 0
    time_jumps: int = 0
    lines: int = 0
    unparseable_lines: int = 0

    def as_dict(self) -> dict[str, int]:
        """The counters as a plain dict."""
        return asdict(self)


class FrameParser:
    """Incremental decoder of the binary protocol (versions 1 and 2).

    Feed bytes as they arrive, in chunks of any size (one byte, a whole buffer); each call
    returns the items completed by those bytes, in order: :class:`~.protocol.Hello`,
    :class:`~.protocol.RawSample` (with the device time unwrapped to µs since the first
    boot seen) and :class:`~.protocol.Stats`. A CRC-valid frame is handed on only when
    :class:`~ahrskit.devices.plausibility.StreamGate` believes it, so a sample may come out
    a few frames later than its bytes (when it starts the stream or follows a jump).

    Resynchronisation: after a CRC failure or an impossible header the parser drops only
    the first byte of the failed frame and scans again from the next byte, so a false sync
    in garbage never swallows the real frame behind it.

    Parameters
    ----------
    hello : Hello, optional
        Configuration to assume until a hello frame is believed (it sets ``has_mag`` and the
        nominal period used to check sequence numbers against device time).
    """

    def __init__(self, hello: Hello | None = None) -> None:
        self.stats = ParserStats()
        self.device_stats: Stats | None = None
        self._buf = bytearray()
        self._gate = StreamGate(hello)
        self._lost = False
        self._final = False

    @property
    def hello(self) -> Hello | None:
        """The configuration believed (last confirmed hello frame)."""
        return self._gate.hello

    @property
    def pending_bytes(self) -> int:
        """Bytes buffered, waiting for the rest of a frame."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray | memoryview) -> list[Hello | RawSample | Stats]:
        """Parse ``data`` appended to what is buffered; return the completed items."""
        buf = self._buf
        buf += data
        out = Accepted()
        pos = 0
        n = len(buf)
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                # keep a trailing first sync byte: it may start a frame
                keep = n - 1 if n > pos and buf[n - 1] == SYNC[0] else n
                self._garbage(keep - pos)
                pos = keep
                break
            self._garbage(i - pos)
            pos = i
            if n - pos < HEADER_BYTES:
                break
            wire_type, length = buf[pos + 2], buf[pos + 3]
            expected = PAYLOAD_LENGTHS.get(wire_type)
            if expected is not None and length != expected:
                self.stats.false_syncs += 1
                self._garbage(1)
                pos += 1
                continue
            v2 = wire_type & TYPE_V2
            if expected is None and not v2:
                # version 1 is frozen: an unknown v1 type is a false sync, never a frame whose
                # CRC-16 (passed once in 65,536) would let it swallow the frames behind it
                self.stats.false_syncs += 1
                self._garbage(1)
                pos += 1
                continue
            body_end = pos + HEADER_BYTES + length
            end = body_end + (4 if v2 else 2)
            if n < end:
                break
            body = memoryview(buf)[pos + 2 : body_end]
            if v2:
                good = zlib.crc32(body) == int.from_bytes(buf[body_end:end], "little")
            else:
                good = binascii.crc_hqx(body, 0xFFFF) == (buf[body_end] << 8 | buf[body_end + 1])
            body.release()
            if good and not v2 and SYNC[0] in buf[end - 2 : end]:
                if end == n and not self._final:
                    break  # one more byte tells whether this frame ate the next one's sync
                if self._ate_next_sync(end):
                    self.stats.implausible += 1
                    self._garbage(1)
                    pos += 1
                    continue
            if not good:
                if expected is None:
                    self.stats.false_syncs += 1
                else:
                    self.stats.crc_errors += 1
                self._garbage(1)
                pos += 1
                continue
            payload = bytes(buf[pos + HEADER_BYTES : body_end])
            pos = end
            self._lost = False
            self._handle(wire_type, payload, out)
        del buf[:pos]
        return self._account(out)

    def finish(self) -> list[Hello | RawSample | Stats]:
        """End of stream: resolve what is buffered (bytes that can be no frame are garbage).

        A false sync with a long length field holds the frames behind it until enough bytes
        arrive to check its CRC; at the end of a stream those bytes never come, so the
        stalled header is dropped and the rest is scanned again. Held sample frames are
        believed only when at least two of them agree.
        """
        self._final = True
        items = self.feed(b"")
        while self._buf:
            self.stats.false_syncs += 1
            self._garbage(1)
            del self._buf[:1]
            items += self.feed(b"")
        out = Accepted()
        self._gate.finish(out)
        return items + self._account(out)

    def _ate_next_sync(self, end: int) -> bool:
        """A CRC-16 frame ending in ``A5 5A``, or in ``A5`` before a ``5A``, lost a byte.

        A frame that lost one byte (two) passes CRC-16 once in 65,536 with the next frame's
        sync byte (both) as its last CRC byte(s); the sequence number and time may survive
        while the values behind the loss are shifted. A frame sent so is refused with them
        (probability 2⁻¹⁶: counted in ``dropped``, never invented).
        """
        buf = self._buf
        return buf[end - 2 : end] == SYNC or (
            buf[end - 1] == SYNC[0] and end < len(buf) and buf[end] == SYNC[1]
        )

    def _garbage(self, count: int) -> None:
        if count <= 0:
            return
        if not self._lost:
            self.stats.resyncs += 1
            self._lost = True
        self.stats.garbage_bytes += count

    def _handle(self, wire_type: int, payload: bytes, out: Accepted) -> None:
        kind = wire_type & ~TYPE_V2
        if kind == TYPE_SAMPLE:
            self._gate.offer(decode_sample_payload(payload, True)[2], out)
        elif kind == TYPE_HELLO:
            hello = decode_hello(payload)
            if hello_problem(hello, 2 if wire_type & TYPE_V2 else 1) is not None:
                out.rejected_hellos += 1
                return
            self.stats.hello_frames += 1
            self._gate.offer_hello(hello, out)
        elif kind == TYPE_STATS:
            self.stats.stats_frames += 1
            self.device_stats = decode_stats(payload)
            out.items.append(self.device_stats)
        else:
            self.stats.unknown_types += 1

    def _account(self, out: Accepted) -> list[Hello | RawSample | Stats]:
        st = self.stats
        st.dropped += out.dropped
        st.duplicates += out.duplicates
        st.implausible += out.implausible
        st.device_resets += out.resets
        st.time_jumps += out.jumps
        st.rejected_hellos += out.rejected_hellos
        st.received += sum(isinstance(i, RawSample) for i in out.items)
        return out.items
