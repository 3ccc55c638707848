"""Hypothesis fuzzing of the frame parser: it never crashes, and it never yields a sample that
was not sent intact; with garbage and damaged frames in between, it still finds every intact
frame and counts the gaps."""

from __future__ import annotations

import itertools

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ahrskit.devices import FrameParser
from ahrskit.devices.protocol import Hello, RawSample, encode_hello, encode_sample

FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

int16 = st.integers(-32768, 32767)
vec = st.tuples(int16, int16, int16)
ak8963 = st.integers(-32760, 32760)  # the magnetometer's 16-bit output range
mag_vec = st.tuples(ak8963, ak8963, ak8963)


def feed_in_chunks(parser: FrameParser, data: bytes, cuts: list[int]):
    items = []
    points = sorted({c % (len(data) + 1) for c in cuts} | {0, len(data)})
    for a, b in itertools.pairwise(points):
        items += parser.feed(data[a:b])
    return items + parser.finish()


@FUZZ
@given(st.binary(max_size=3000), st.lists(st.integers(0, 4000), max_size=30))
def test_arbitrary_bytes_never_crash_nor_yield_samples(data, cuts):
    parser = FrameParser()
    items = feed_in_chunks(parser, data, cuts)
    # random bytes cannot carry a CRC-valid sample frame (hypothesis does not compute CRCs)
    assert not any(isinstance(i, RawSample) for i in items)
    assert parser.stats.garbage_bytes == len(data)
    assert parser.pending_bytes == 0


# One event between two consecutive sample numbers: the frame sent intact, not sent at all,
# sent with a burst error (≤ 16 bits in its payload/CRC), or preceded by garbage.
event = st.one_of(
    st.tuples(st.just("ok"), vec, vec, mag_vec),
    st.tuples(st.just("drop"), vec, vec, mag_vec),
    st.tuples(st.just("corrupt"), vec, vec, mag_vec, st.integers(0, 200), st.integers(1, 0xFFFF)),
    st.tuples(st.just("garbage"), st.binary(min_size=1, max_size=80), st.booleans()),
)


def build(events):
    """The byte stream and the samples sent intact (seq, acc, gyr, mag)."""
    data = bytearray(encode_hello(Hello()))
    intact, lost = [], 0
    seq = 0
    for ev in events:
        kind = ev[0]
        if kind == "garbage":
            junk = bytearray(ev[1])
            if ev[2] and len(junk) >= 2:  # plant a sync pattern
                junk[len(junk) // 2 : len(junk) // 2 + 2] = b"\xa5\x5a"
            data += junk
            continue
        acc, gyr, mag = ev[1], ev[2], ev[3]
        frame = bytearray(encode_sample(seq, 1000 + 10_000 * seq, acc, gyr, mag, 1))
        if kind == "ok":
            data += frame
            intact.append((seq, acc, gyr, mag))
        elif kind == "drop":
            lost += 1
        else:
            pos = 4 + ev[4] % (len(frame) - 5)  # two adjacent bytes of payload + CRC
            frame[pos] ^= ev[5] >> 8  # pattern ≠ 0: at least one bit flips
            frame[pos + 1] ^= ev[5] & 0xFF
            data += frame
            lost += 1
        seq += 1
    # a final intact frame makes trailing losses visible
    data += encode_sample(seq, 1000 + 10_000 * seq, (0, 0, 0), (0, 0, 0), (0, 0, 0), 1)
    intact.append((seq, (0, 0, 0), (0, 0, 0), (0, 0, 0)))
    return bytes(data), intact, lost


@FUZZ
@given(st.lists(event, max_size=60), st.lists(st.integers(0, 10_000), max_size=20))
def test_frames_with_faults_yield_exactly_the_intact_samples(events, cuts):
    data, intact, lost = build(events)
    parser = FrameParser()
    items = feed_in_chunks(parser, data, cuts)
    got = [(s.seq, s.acc, s.gyr, s.mag) for s in items if isinstance(s, RawSample)]
    assert got == intact
    assert parser.stats.dropped == lost
    n_corrupt = sum(ev[0] == "corrupt" for ev in events)
    assert parser.stats.crc_errors >= n_corrupt
    assert parser.stats.received == len(intact)
