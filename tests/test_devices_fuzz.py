"""Fuzzing of the frame parser: it never crashes, and it never yields a sample that was not sent
intact; with garbage, lost bytes, flipped bits and damaged frames in between, it still finds
every intact frame and counts the gaps (hypothesis, and the byte-level fuzz of
``ahrskit.devices.fuzz``)."""

from __future__ import annotations

import binascii
import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ahrskit.devices import FrameParser
from ahrskit.devices.fuzz import ByteFaults, fuzz_parser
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


@pytest.mark.parametrize("version", [1, 2])
def test_byte_loss_bit_flips_and_garbage_invent_nothing(version):
    """The benchmark's fuzz (benchmarks/fuzz_protocol.py runs 10⁷ frames) on a few thousand
    frames with harsher faults: no invented sample, no time jump, ``dropped`` exact."""
    r = fuzz_parser(4000, ByteFaults(loss=0.03, flip=0.01, garbage=0.01), seed=version, block=1500,
                    version=version)  # fmt: skip
    assert r.invented == 0 and r.time_jumps == 0 and r.missed == 0
    assert r.dropped == r.dropped_truth > 1000
    assert r.received == r.intact + r.recovered > 500
    assert r.crc_errors > 1000 and r.device_resets == 0


def test_the_gate_refuses_what_a_weak_crc_lets_through():
    """CRC-16 passes one damaged frame in 65,536: frames damaged so that their CRC still
    passes (random seq, time and values, the CRC recomputed) must never come out."""
    rng = np.random.default_rng(4)
    data = bytearray(encode_hello(Hello(version=1)))
    sent = []
    for k in range(600):
        t = 1000 + 10_000 * k
        if k % 7 == 3:  # a false frame in place of a lost one
            seq, t = int(rng.integers(0, 65536)), int(rng.integers(0, 1 << 32))
            data += encode_sample(seq, t, (1, 2, 3), (4, 5, 6), (7, 8, 9), 1, version=1)
            continue
        data += encode_sample(k, t, (k, 0, 0), (0, 0, 0), (0, 0, 0), 1, version=1)
        sent.append(k)
    parser = FrameParser()
    got = [s for s in parser.feed(bytes(data)) + parser.finish() if isinstance(s, RawSample)]
    assert [s.seq for s in got] == sent
    assert [s.t_us for s in got] == [1000 + 10_000 * k for k in sent]
    assert parser.stats.dropped == 600 - len(sent) and parser.stats.time_jumps == 0
    assert parser.stats.implausible >= 80


def test_a_v1_frame_that_lost_a_byte_and_still_passes_its_crc_is_refused():
    """A CRC-16 frame that lost a payload byte ends with the next frame's ``A5``: the one in
    65,536 of them whose CRC then matches keeps its seq and time, with shifted values."""
    before = [encode_sample(k, 1000 + 10_000 * k, (k, 0, 0), (0, 0, 0), (0, 0, 0), 1, version=1)
              for k in range(3)]  # fmt: skip
    after = [encode_sample(k, 1000 + 10_000 * k, (k, 0, 0), (0, 0, 0), (0, 0, 0), 1, version=1)
             for k in range(4, 8)]  # fmt: skip
    # acc (-32649, 123, 0) was found by a search over acc x and y: with the mag x low byte
    # lost, frame 3's bytes and the next frame's A5 as last CRC byte pass CRC-16
    frame = encode_sample(3, 31_000, (-32649, 123, 0), (0, 0, 0), (0, 0, 0), 1, version=1)
    damaged = frame[:20] + frame[21:]
    read_as = damaged + after[0][:1]
    assert binascii.crc_hqx(read_as[2:-2], 0xFFFF) == int.from_bytes(read_as[-2:], "big")
    parser = FrameParser()
    data = encode_hello(Hello(version=1)) + b"".join(before) + damaged + b"".join(after)
    got = [s for s in parser.feed(data) + parser.finish() if isinstance(s, RawSample)]
    assert [s.seq for s in got] == [0, 1, 2, 4, 5, 6, 7]
    assert parser.stats.implausible == 1 and parser.stats.dropped == 1


def test_a_crc16_valid_unknown_v1_type_does_not_swallow_the_frames_behind_it():
    """The 10⁷-frame fuzz missed one intact frame: a sample frame that lost its type byte reads
    as an unknown type whose length field is the next byte; once in 65,536 its CRC-16 passes
    and the parser skipped that many bytes — the intact frames behind it included."""
    frames = [encode_sample(k, 1000 + 10_000 * k, (k, 0, 0), (0, 0, 0), (0, 0, 0), 1)
              for k in range(6)]  # fmt: skip
    body = bytes((0x1B, len(frames[3]))) + frames[3]  # unknown v1 type 0x1B around frame 3
    crc = binascii.crc_hqx(body, 0xFFFF).to_bytes(2, "big")  # the 1-in-65,536 chance
    parser = FrameParser()
    data = b"".join(frames[:3]) + b"\xa5\x5a" + body + crc + b"".join(frames[4:])
    data = encode_hello(Hello()) + data
    got = [s for s in parser.feed(data) + parser.finish() if isinstance(s, RawSample)]
    assert [s.seq for s in got] == list(range(6))
    assert parser.stats.unknown_types == 0 and parser.stats.dropped == 0
