"""The Python I2C driver against an emulated register map (a fake smbus2 bus)."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from ahrskit.devices import DeviceReader, FrameParser, I2CSource, Mpu9250Driver
from ahrskit.devices.protocol import (
    STATUS_IMU_I2C_ERROR,
    STATUS_MAG_NEW,
    STATUS_MAG_OVERFLOW,
    Hello,
    RawSample,
    encode_hello,
)

ASA = (0xB0, 0xB1, 0xA5)


class FakeBus:
    """smbus2-like bus with an MPU (WHO_AM_I ``who``) and optionally an AK8963 at 0x0C."""

    def __init__(self, who=0x71, mag=True, address=0x68):
        self.who, self.address, self.mag_present = who, address, mag
        self.mpu = {0x75: who, 0x6B: 0x40}
        self.ak = {0x00: 0x48, 0x0A: 0x00, 0x02: 0x00, 0x09: 0x10}
        self.writes: list[tuple[int, int, int]] = []
        self.sample = 0
        self.measurement = 0
        self.fail_burst = set()
        self.bursts = 0

    def _check(self, addr):
        bypass = self.mpu.get(0x37, 0) & 0x02
        if addr == self.address or (addr == 0x0C and self.mag_present and bypass):
            return
        raise OSError(121, "Remote I/O error")

    def write_byte_data(self, addr, reg, value):
        self._check(addr)
        self.writes.append((addr, reg, value))
        regs = self.ak if addr == 0x0C else self.mpu
        if addr != 0x0C and reg == 0x6B and value & 0x80:
            self.mpu = {0x75: self.who, 0x6B: 0x40}
            return
        regs[reg] = value

    def read_byte_data(self, addr, reg):
        self._check(addr)
        if addr == 0x0C:
            if reg == 0x02 and self.ak.get(0x0A) == 0x16:
                return 0x01  # a new measurement every time it is asked
            return self.ak.get(reg, 0)
        if reg == 0x3A:
            return 0x01  # data ready
        return self.mpu.get(reg, 0)

    def read_i2c_block_data(self, addr, reg, n):
        self._check(addr)
        if addr == 0x0C and reg == 0x10:
            return list(ASA) if self.ak.get(0x0A) == 0x0F else [0, 0, 0]
        if addr == 0x0C and reg == 0x03 and n == 7:
            m = self.measurement
            self.measurement += 1
            st2 = 0x18 if m % 5 == 4 else 0x10
            return list(struct.pack("<3hB", 1000 + m, -1000 - m, 500, st2))
        if addr == self.address and reg == 0x3B and n == 14:
            self.bursts += 1
            if self.bursts in self.fail_burst:
                raise OSError(110, "timed out")
            k = self.sample
            self.sample += 1
            return list(struct.pack(">7h", 100 + k, -200 - k, 8192, 1000 + k, 3 * k, -k, 7))
        raise AssertionError(f"unexpected block read {addr:#x} {reg:#x} {n}")


class BytesSource:
    """A source handing over the bytes appended to ``data``."""

    finished = False

    def __init__(self, data=b""):
        self.data = data

    def read(self):
        out, self.data = self.data, b""
        return out

    def write(self, data):
        pass


def make_driver(bus, **kw):
    clock = iter(range(0, 10**9, 10_000))
    return Mpu9250Driver(bus, sleep=lambda s: None, clock_us=lambda: next(clock), **kw)


def test_configuration_writes_and_hello():
    bus = FakeBus()
    drv = make_driver(bus, gyro_fs_sel=2, accel_fs_sel=3, dlpf_cfg=4, smplrt_div=4)
    items = FrameParser().feed(drv.begin() + drv.poll())  # a hello is believed with a sample
    hello = items[0]
    assert isinstance(hello, Hello)
    assert hello.who_am_i == 0x71 and hello.has_mag and hello.mag_wia == 0x48
    assert hello.asa == ASA  # read in fuse ROM mode
    assert (hello.gyro_range_dps, hello.accel_range_g, hello.rate_hz) == (1000, 16, 200)
    mpu = {reg: v for a, reg, v in bus.writes if a == 0x68}
    assert mpu[0x1B] == 2 << 3 and mpu[0x1C] == 3 << 3
    assert mpu[0x1A] == 4 and mpu[0x19] == 4 and mpu[0x1D] == 4
    assert mpu[0x37] & 0x02 and mpu[0x6A] == 0 and mpu[0x6B] == 0x01
    ak_writes = [v for a, reg, v in bus.writes if a == 0x0C and reg == 0x0A]
    assert ak_writes == [0x00, 0x0F, 0x00, 0x16]


def test_burst_read_decodes_big_endian_and_mag_little_endian():
    bus = FakeBus()
    drv = make_driver(bus)
    parser = FrameParser()
    parser.feed(drv.begin())
    samples = [s for _ in range(6) for s in parser.feed(drv.poll()) if isinstance(s, RawSample)]
    assert [s.seq for s in samples] == list(range(6))
    for k, s in enumerate(samples):
        assert s.acc == (100 + k, -200 - k, 8192) and s.temp == 1000 + k
        assert s.gyr == (3 * k, -k, 7)
        assert s.status & STATUS_MAG_NEW
    # measurement 4 overflowed (HOFL): flagged, the last good value is kept afterwards
    assert samples[4].status & STATUS_MAG_OVERFLOW
    assert samples[3].mag == (1003, -1003, 500)
    assert not samples[5].status & STATUS_MAG_OVERFLOW and samples[5].mag == (1005, -1005, 500)


@pytest.mark.parametrize("who", [0x70, 0x73, 0x75])
def test_fake_mpu9250_without_magnetometer(who):
    bus = FakeBus(who=who, mag=False)
    drv = make_driver(bus)
    hello, sample = FrameParser().feed(drv.begin() + drv.poll())
    assert hello.who_am_i == who and not hello.has_mag and hello.mag_wia == 0
    assert hello.device_config().name == "MPU9250"
    assert sample.mag is None


def test_mpu6050_at_ad0_high_no_accel_config2():
    bus = FakeBus(who=0x68, mag=False, address=0x69)
    drv = make_driver(bus)
    hello = FrameParser().feed(drv.begin() + drv.poll())[0]
    assert hello.mpu_address == 0x69 and hello.device_config().name == "MPU6050"
    assert not any(reg == 0x1D for _, reg, _ in bus.writes)


def test_no_chip_is_a_clear_error():
    bus = FakeBus(address=0x50)
    with pytest.raises(ValueError, match="no MPU"):
        make_driver(bus).begin()


def test_failed_burst_read_is_flagged_and_excluded_by_the_reader():
    bus = FakeBus()
    bus.fail_burst = {3}
    drv = make_driver(bus)
    source = BytesSource(drv.begin())
    reader = DeviceReader(source, fmt="binary")
    blocks = []
    for _ in range(6):
        source.data += drv.poll()
        block = reader.poll()
        if block is not None:
            blocks.append(block)
    seq = np.concatenate([b.seq for b in blocks])
    assert list(seq) == [0, 1, 3, 4, 5]  # sample 2 (third burst) failed
    assert reader.i2c_error_samples == 1 and reader.stats.dropped == 0
    assert not np.any(np.concatenate([b.status for b in blocks]) & STATUS_IMU_I2C_ERROR)
    assert drv.i2c_errors == 1
    acc = np.concatenate([b.acc for b in blocks])
    cfg = reader.config
    assert cfg.accel_range_g == 4
    assert np.allclose(acc[0], np.array([100, -200, 8192]) / 8192 * 9.80665)


def test_bad_driver_options_rejected():
    with pytest.raises(ValueError, match="gyro_fs_sel"):
        Mpu9250Driver(FakeBus(), gyro_fs_sel=4)


def test_i2c_source_streams_frames_through_the_parser():
    source = I2CSource(FakeBus())
    items = FrameParser().feed(source.read())
    assert isinstance(items[0], Hello) and items[0].has_mag
    seq = [s.seq for s in items if isinstance(s, RawSample)]
    assert seq == list(range(len(seq))) and len(seq) > 0
    source.write(b"h")
    again = FrameParser().feed(source.read())
    assert isinstance(again[0], Hello) and not again[0].boot


def test_reader_reports_a_board_without_chip():
    hello = Hello(who_am_i=0, mag_wia=0, has_mag=False)
    reader = DeviceReader(BytesSource(encode_hello(hello)), fmt="binary")
    with pytest.raises(ValueError, match="no MPU6050/MPU9250"):
        reader.poll()
