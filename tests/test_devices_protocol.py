"""Protocol round trip, streaming parser (chunks, resync, CRC, sequence and time wraps), text."""

from __future__ import annotations

import itertools
import struct

import numpy as np
import pytest

from ahrskit.devices import FrameParser, Hello, TextLineParser, crc16_ccitt_false
from ahrskit.devices.faults import FaultInjector, FaultSpec
from ahrskit.devices.plausibility import MAX_GAP_S
from ahrskit.devices.protocol import (
    SAMPLE_STRUCT,
    STATUS_IMU_I2C_ERROR,
    RawSample,
    Stats,
    encode_frame,
    encode_hello,
    encode_sample,
    encode_samples,
    encode_stats,
)
from ahrskit.devices.protocol import crc32 as crc32_ieee


def samples_of(items):
    return [i for i in items if isinstance(i, RawSample)]


def test_crc_check_values_and_known_frames():
    # check values of the catalogue of parametrised CRCs (CRC-16/CCITT-FALSE, CRC-32/ISO-HDLC)
    assert crc16_ccitt_false(b"123456789") == 0x29B1
    assert crc16_ccitt_false(b"") == 0xFFFF
    assert crc32_ieee(b"123456789") == 0xCBF43926
    v1 = encode_frame(0x02, b"\x01\x02", version=1)
    assert v1[:4] == b"\xa5\x5a\x02\x02"
    assert int.from_bytes(v1[-2:], "big") == crc16_ccitt_false(b"\x02\x02\x01\x02")
    v2 = encode_frame(0x02, b"\x01\x02")
    assert v2[:4] == b"\xa5\x5a\x82\x02" and len(v2) == 4 + 2 + 4
    assert int.from_bytes(v2[-4:], "little") == crc32_ieee(b"\x82\x02\x01\x02")


@pytest.mark.parametrize(("version", "crc_bytes"), [(1, 2), (2, 4)])
def test_sample_frame_layout_by_hand(version, crc_bytes):
    frame = encode_sample(
        0x1234, 0x89ABCDEF, (1, -2, 3), (-4, 5, -6), (7, 8, -9), 0x05, -10, version
    )
    assert len(frame) == 4 + 27 + crc_bytes
    payload = frame[4:-crc_bytes]
    assert payload[:2] == b"\x34\x12"  # seq little-endian
    assert payload[2:6] == b"\xef\xcd\xab\x89"  # t_us little-endian
    assert payload[6:8] == b"\x01\x00" and payload[8:10] == b"\xfe\xff"  # ax=1, ay=-2
    assert struct.unpack("<h", payload[12:14]) == (-10,)  # temperature
    assert payload[-1] == 0x05


def test_hello_round_trip_and_config():
    h = Hello(who_am_i=0x71, asa=(176, 177, 165), gyro_fs_sel=2, accel_fs_sel=3, next_seq=7)
    sample = encode_sample(7, 1000, (1, 2, 3), (4, 5, 6), (7, 8, 9), 1)
    parser = FrameParser()
    assert parser.feed(encode_hello(h)) == []  # believed once the next sample agrees
    items = parser.feed(sample)
    assert items[0] == h and parser.hello == h
    assert (items[1].seq, items[1].mag) == (7, (7, 8, 9))
    cfg = h.device_config()
    assert (cfg.name, cfg.gyro_range_dps, cfg.accel_range_g, cfg.mag_asa) == (
        "MPU9250",
        1000,
        16,
        (176, 177, 165),
    )
    assert Hello(who_am_i=0x68, has_mag=False).device_config().name == "MPU6050"


def stream(n, start_seq=0, t0=1000, period=10_000, version=2):
    seq = (start_seq + np.arange(n)) % 65536
    t = (t0 + period * np.arange(n)) % (1 << 32)
    acc = np.stack([np.arange(n), -np.arange(n), np.full(n, 8192)], axis=1)
    gyr = np.stack([np.arange(n) * 3, np.arange(n) % 7, -np.arange(n)], axis=1)
    mag = np.stack([np.full(n, 100), np.arange(n), np.full(n, -50)], axis=1)
    frames = encode_samples(seq, t, acc, gyr, mag, np.ones(n, int), version=version)
    return frames, acc, gyr, mag


@pytest.mark.parametrize(("chunk", "version"), [(1, 2), (2, 1), (7, 2), (33, 2), (1000, 1)])
def test_chunked_feeding_gives_every_sample(chunk, version):
    frames, acc, gyr, mag = stream(50, version=version)
    data = encode_hello(Hello(version=version)) + b"".join(frames)
    parser = FrameParser()
    items = []
    for k in range(0, len(data), chunk):
        items += parser.feed(data[k : k + chunk])
    got = samples_of(items)
    assert [s.seq for s in got] == list(range(50))
    assert np.array_equal([s.acc for s in got], acc)
    assert np.array_equal([s.gyr for s in got], gyr)
    assert np.array_equal([s.mag for s in got], mag)
    assert parser.stats.received == 50 and parser.stats.dropped == 0
    assert parser.stats.garbage_bytes == 0 and parser.stats.resyncs == 0
    assert parser.pending_bytes == 0


def test_garbage_with_false_sync_does_not_swallow_next_frame():
    frames, *_ = stream(3)
    # a false header of an unknown type announcing 200 bytes, right before a real frame
    junk = b"\x00\xa5\x5a\x77\xc8" + b"\x11" * 3
    parser = FrameParser()
    items = parser.feed(frames[0] + junk + frames[1] + frames[2])
    items += parser.finish()
    assert [s.seq for s in samples_of(items)] == [0, 1, 2]
    assert parser.stats.garbage_bytes == len(junk)
    assert parser.stats.resyncs == 1
    assert parser.stats.crc_errors == 0 and parser.stats.false_syncs >= 1


def test_known_header_with_wrong_length_is_a_false_sync():
    frames, *_ = stream(3)
    junk = b"\xa5\x5a\x82\x05"
    parser = FrameParser()
    got = samples_of(parser.feed(frames[0] + junk + frames[1] + frames[2]))
    assert [s.seq for s in got] == [0, 1, 2]
    assert parser.stats.false_syncs == 1 and parser.stats.garbage_bytes == 4


def test_corrupt_frame_is_rejected_and_counted_as_gap():
    frames, *_ = stream(5)
    bad = bytearray(frames[2])
    bad[10] ^= 0x40
    parser = FrameParser()
    got = samples_of(parser.feed(frames[0] + frames[1] + bytes(bad) + frames[3] + frames[4]))
    assert [s.seq for s in got] == [0, 1, 3, 4]
    assert parser.stats.crc_errors == 1
    assert parser.stats.dropped == 1
    assert parser.stats.garbage_bytes == len(bad)


def test_sequence_wrap_is_not_a_drop_and_gaps_across_wrap_are():
    frames, *_ = stream(10, start_seq=65530)
    kept = frames[:5] + frames[8:]  # drop seq 65535 (k=5), 0, 1
    parser = FrameParser()
    got = samples_of(parser.feed(b"".join(kept)))
    assert [s.seq for s in got] == [65530, 65531, 65532, 65533, 65534, 2, 3]
    assert parser.stats.dropped == 3


def test_more_than_65535_lost_frames_resolved_by_time_once_the_next_frames_agree():
    parser = FrameParser(Hello(rate_hz=100))
    before, *_ = stream(3, start_seq=8, t0=0)
    # 70000 samples later: seq 10 + 70001 mod 65536, time 70001 periods later
    after, *_ = stream(3, start_seq=(10 + 70001) % 65536, t0=70003 * 10_000)
    got = samples_of(parser.feed(b"".join(before) + after[0]))
    assert len(got) == 3 and parser.stats.dropped == 0  # one frame alone is not believed
    got = samples_of(parser.feed(after[1] + after[2]))
    assert [s.t_us for s in got] == [70003 * 10_000 + k * 10_000 for k in range(3)]
    assert parser.stats.dropped == 70000 and parser.stats.time_jumps == 1
    assert parser.stats.implausible == 0


@pytest.mark.parametrize("jump", ["seq", "time", "both", "backwards"])
def test_a_crc_valid_frame_that_jumps_alone_is_not_believed(jump):
    """The issue's fuzz finding: a damaged frame that passes its CRC carries a random seq and
    device time; it must not move every later sample nor inflate ``dropped``."""
    frames, *_ = stream(10)
    seq, t_us = 5, 1000 + 5 * 10_000
    if jump in ("seq", "both"):
        seq = 40_000
    if jump in ("time", "both"):
        t_us += round(3 * MAX_GAP_S * 1e6)
    if jump == "backwards":
        t_us = 7
    false = encode_sample(seq, t_us, (1, 2, 3), (4, 5, 6), (7, 8, 9), 1)
    parser = FrameParser(Hello())
    got = samples_of(parser.feed(b"".join(frames[:5]) + false + b"".join(frames[6:])))
    got += samples_of(parser.finish())
    assert [s.seq for s in got] == [0, 1, 2, 3, 4, 6, 7, 8, 9]
    assert [s.t_us for s in got] == [1000 + k * 10_000 for k in (0, 1, 2, 3, 4, 6, 7, 8, 9)]
    assert parser.stats.dropped == 1 and parser.stats.implausible == 1
    assert parser.stats.time_jumps == parser.stats.device_resets == 0


def test_impossible_counts_and_status_bits_are_not_believed():
    frames, *_ = stream(4)
    reserved = encode_sample(2, 21_000, (0, 0, 0), (0, 0, 0), (1, 1, 1), 0x41)
    beyond_ak8963 = encode_sample(2, 21_000, (0, 0, 0), (0, 0, 0), (32767, 0, 0), 1)
    parser = FrameParser(Hello())
    got = samples_of(parser.feed(b"".join(frames[:2]) + reserved + beyond_ak8963 + frames[3]))
    assert [s.seq for s in got] == [0, 1, 3]
    assert parser.stats.implausible == 2 and parser.stats.dropped == 1


def test_device_time_unwraps_past_32_bits():
    frames, *_ = stream(6, t0=(1 << 32) - 25_000)
    got = samples_of(FrameParser().feed(b"".join(frames)))
    t = np.array([s.t_us for s in got])
    assert np.all(np.diff(t) == 10_000)
    assert t[-1] == (1 << 32) - 25_000 + 50_000  # beyond 2^32: unwrapped


def test_duplicate_frame_is_skipped_and_counted():
    frames, *_ = stream(4)
    parser = FrameParser()
    got = samples_of(parser.feed(frames[0] + frames[1] + frames[1] + frames[2] + frames[3]))
    assert [s.seq for s in got] == [0, 1, 2, 3]
    assert parser.stats.duplicates == 1 and parser.stats.dropped == 0


def test_boot_hello_restarts_sequence_and_keeps_time_increasing():
    parser = FrameParser()
    first, *_ = stream(3, t0=5_000_000)
    second, *_ = stream(3, t0=200_000)  # the board reset: time restarts
    items = parser.feed(encode_hello(Hello()) + b"".join(first))
    items += parser.feed(encode_hello(Hello()) + b"".join(second))
    got = samples_of(items)
    t = [s.t_us for s in got]
    assert all(b > a for a, b in itertools.pairwise(t))
    assert parser.stats.device_resets == 1 and parser.stats.dropped == 0


def test_false_hello_changes_no_configuration():
    """A hello whose configuration the next samples contradict is not believed (the issue's
    fuzz run: two false hellos switched the magnetometer off for 40,225 real samples)."""
    frames, *_ = stream(8)
    no_mag_boot = encode_hello(Hello(who_am_i=0x70, mag_wia=0, has_mag=False, next_seq=4))
    other_range = encode_hello(Hello(gyro_fs_sel=3, boot=False, next_seq=6))
    parser = FrameParser()
    items = parser.feed(
        encode_hello(Hello()) + b"".join(frames[:4]) + no_mag_boot + b"".join(frames[4:6])
    )
    items += parser.feed(other_range + b"".join(frames[6:]))
    got = samples_of(items)
    assert [s.seq for s in got] == list(range(8)) and all(s.mag is not None for s in got)
    assert parser.hello == Hello() and parser.stats.rejected_hellos == 2
    assert parser.stats.device_resets == 0


def test_reset_without_magnetometer_goes_on_with_the_new_configuration():
    first, *_ = stream(3, t0=5_000_000)
    no_mag = Hello(who_am_i=0x70, mag_wia=0, has_mag=False)
    second = encode_samples(range(3), 250_000 + 10_000 * np.arange(3), np.ones((3, 3)),
                            np.ones((3, 3)))  # fmt: skip
    parser = FrameParser()
    items = parser.feed(encode_hello(Hello()) + b"".join(first))
    items += parser.feed(encode_hello(no_mag) + b"".join(second))
    got = samples_of(items)
    assert [s.mag is None for s in got] == [False] * 3 + [True] * 3
    assert parser.hello == no_mag and parser.stats.device_resets == 1
    t = [s.t_us for s in got]
    assert all(b > a for a, b in itertools.pairwise(t))


def test_reset_whose_hello_was_lost_is_seen_by_its_time_going_back():
    first, *_ = stream(4, t0=5_000_000)
    second, *_ = stream(4, t0=250_000)
    parser = FrameParser(Hello())
    got = samples_of(parser.feed(b"".join(first) + b"".join(second)))
    assert [s.seq for s in got] == [0, 1, 2, 3] * 2
    assert parser.stats.device_resets == 1 and parser.stats.dropped == 0
    t = [s.t_us for s in got]
    assert all(b > a for a, b in itertools.pairwise(t))


def test_hello_on_request_resumes_sequence():
    frames, *_ = stream(6)
    parser = FrameParser()
    mid = encode_hello(Hello(boot=False, next_seq=3))
    parser.feed(b"".join(frames[:3]) + mid + b"".join(frames[3:]))
    assert parser.stats.dropped == 0 and parser.stats.hello_frames == 1


def test_stats_and_unknown_frames():
    parser = FrameParser()
    items = parser.feed(encode_stats(Stats(3, 1, 2)) + encode_frame(0x42, b"future"))
    assert items == [Stats(3, 1, 2)]
    assert parser.device_stats == Stats(3, 1, 2)
    assert parser.stats.unknown_types == 1 and parser.stats.garbage_bytes == 0


def test_no_mag_device_yields_none_mag():
    parser = FrameParser()
    hello = Hello(who_am_i=0x70, mag_wia=0, has_mag=False)
    items = parser.feed(encode_hello(hello) + encode_sample(0, 10, (1, 2, 3), (4, 5, 6)))
    assert samples_of(items)[0].mag is None


def test_injector_corruption_always_detected_and_counts_exact():
    frames, *_ = stream(2000)
    injector = FaultInjector(FaultSpec(drop=0.05, corrupt=0.05, garbage=0.05, seed=3))
    data = b"".join(
        injector.apply(f, seq=k, protect=(k == len(frames) - 1)) for k, f in enumerate(frames)
    )
    parser = FrameParser()
    got = samples_of(parser.feed(data) + parser.finish())
    inj = injector.injected
    lost = set(inj.dropped_seq) | set(inj.corrupt_seq)
    assert [s.seq for s in got] == [k for k in range(2000) if k not in lost]
    assert parser.stats.crc_errors == inj.corrupt > 50
    assert parser.stats.dropped == inj.dropped + inj.corrupt
    assert inj.garbage_runs > 50


@pytest.mark.parametrize(
    "text",
    ["drop=2", "drop=-0.1", "lost=0.1", "drop", "seed=x"],
)
def test_fault_spec_rejects_bad_input(text):
    with pytest.raises(ValueError):
        FaultSpec.parse(text)


def test_fault_spec_parse():
    spec = FaultSpec.parse("drop=0.01, corrupt=0.02,garbage=0.5,seed=7")
    assert spec == FaultSpec(0.01, 0.02, 0.5, 7)
    assert not FaultSpec.parse("").any


def test_i2c_error_status_bit_value():
    # the status bit that the reader uses to exclude failed burst reads
    assert STATUS_IMU_I2C_ERROR == 0x04
    assert SAMPLE_STRUCT.size == 27


# -- text formats ------------------------------------------------------------------------------
def test_i2cdevlib_lines_and_garbage_lines():
    data = (
        b"Initializing I2C devices...\r\n"
        b"Testing device connections...\r\nMPU6050 connection successful\r\n"
        b"a/g:\t-1200\t340\t16002\t-12\t5\t-3\r\n"
        b"a/g:\t-1190\t338\t16010\t-11\t4\t-2\r\n"
        b"a/g:\t-11"  # incomplete, completed by the next chunk
    )
    parser = TextLineParser()
    got = parser.feed(data, now_s=1.0)
    got += parser.feed(b"90\t338\t16010\t-11\t4\t-2\r\n", now_s=1.01)
    assert [s.acc for s in got] == [(-1200, 340, 16002), (-1190, 338, 16010), (-1190, 338, 16010)]
    assert got[0].gyr == (-12, 5, -3) and got[0].mag is None
    assert parser.stats.unparseable_lines == 3 and parser.stats.received == 3
    assert got[1].t_us > got[0].t_us


def test_plain_csv_with_and_without_header():
    parser = TextLineParser()
    got = parser.feed(b"1,2,3,4,5,6\n7;8;9;10;11;12;13;14;15\nnot,a,sample\n", now_s=2.0)
    assert [s.acc for s in got] == [(1, 2, 3), (7, 8, 9)]
    assert got[0].mag is None and got[1].mag == (13, 14, 15)
    assert parser.stats.unparseable_lines == 1
    own = TextLineParser()
    text = b"# a comment\nseq,t_us,ax,ay,az,gx,gy,gz,mx,my,mz,status\n"
    text += b"0,1000,1,2,3,4,5,6,7,8,9,1\n2,21000,1,2,3,4,5,6,7,8,9,1\n"
    got = own.feed(text, now_s=0.0)
    assert [s.seq for s in got] == [0, 2] and [s.t_us for s in got] == [1000, 21000]
    assert own.stats.dropped == 1
    assert own.stats.unparseable_lines == 0


def test_text_counts_out_of_int16_range_are_rejected():
    parser = TextLineParser()
    assert parser.feed(b"40000,0,0,0,0,0\n") == []
    assert parser.stats.unparseable_lines == 1


def test_text_mode_hello_comment_sets_config():
    parser = TextLineParser()
    parser.feed(b"# ahrskit who_am_i=113 mag_wia=72 asa=176,177,165 gyro_dps=1000 accel_g=8 "
                b"rate_hz=200\r\n")  # fmt: skip
    h = parser.hello
    assert h is not None and h.has_mag and h.asa == (176, 177, 165)
    assert (h.gyro_range_dps, h.accel_range_g, h.rate_hz) == (1000, 8, 200)
    assert parser.stats.unparseable_lines == 0


def test_frames_stamped_late_by_a_loaded_host_are_kept():
    """The Linux I2C driver stamps samples with the host clock: after a 150 ms stall of the
    host every later stamp is late; the frames are real (seen in the full suite, loaded)."""
    t = [1000 + 10_000 * k + (150_000 if k >= 5 else 0) for k in range(10)]
    frames = [encode_sample(k, t[k], (k, 0, 0), (0, 0, 0), (0, 0, 0), 1) for k in range(10)]
    parser = FrameParser()
    got = samples_of(parser.feed(encode_hello(Hello()) + b"".join(frames)) + parser.finish())
    assert [s.seq for s in got] == list(range(10))
    assert [s.t_us for s in got] == t
    assert parser.stats.dropped == 0 and parser.stats.implausible == 0


def test_a_frame_stamped_late_between_its_neighbours_is_kept():
    t = [1000 + 10_000 * k for k in range(8)]
    t[4] = t[3] + 150_000  # polled late ...
    t[5] = t[4] + 300  # ... and the next one right after it, then on time again
    t[6], t[7] = t[5] + 200, t[5] + 10_200
    frames = [encode_sample(k, t[k], (k, 0, 0), (0, 0, 0), (0, 0, 0), 1) for k in range(8)]
    parser = FrameParser()
    got = samples_of(parser.feed(encode_hello(Hello()) + b"".join(frames)) + parser.finish())
    assert [s.seq for s in got] == list(range(8))
    assert parser.stats.dropped == 0 and parser.stats.implausible == 0


def test_a_held_frame_out_of_time_order_is_refused():
    t = [1000 + 10_000 * k for k in range(8)]
    frames = [encode_sample(k, t[k], (k, 0, 0), (0, 0, 0), (0, 0, 0), 1) for k in range(8)]
    late = encode_sample(4, t[3] + 150_000, (4, 0, 0), (0, 0, 0), (0, 0, 0), 1)
    parser = FrameParser()
    data = b"".join(frames[:4]) + late + b"".join(frames[5:])
    got = samples_of(parser.feed(encode_hello(Hello()) + data) + parser.finish())
    assert [s.seq for s in got] == [0, 1, 2, 3, 5, 6, 7]  # 4 claims a time after 5
    assert parser.stats.implausible == 1 and parser.stats.dropped == 1
