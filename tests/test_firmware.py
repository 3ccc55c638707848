"""The Arduino sketch, compiled with the host g++ against stub Arduino/Wire headers and run on
an emulated MPU9250 / MPU6050 / fake chip: its serial output must decode with the Python
parser, with good CRCs and exactly the counts of the emulated registers.

(arduino-cli is not installable from the package registries here; see the README, "Live devices".)
"""

from __future__ import annotations

import itertools
import shutil
import subprocess
import zlib
from pathlib import Path

import numpy as np
import pytest

from ahrskit.devices import DeviceReader, FrameParser, TextLineParser
from ahrskit.devices.protocol import (
    STATUS_IMU_I2C_ERROR,
    STATUS_MAG_NEW,
    STATUS_MAG_OVERFLOW,
    Hello,
    RawSample,
    Stats,
)

ROOT = Path(__file__).resolve().parents[1]
SKETCH = ROOT / "firmware" / "arduino" / "ahrskit_stream" / "ahrskit_stream.ino"
HOST = ROOT / "firmware" / "host"
CXX = shutil.which("g++")

pytestmark = pytest.mark.skipif(CXX is None, reason="g++ not available")


@pytest.fixture(scope="module")
def firmware(tmp_path_factory) -> Path:
    exe = tmp_path_factory.mktemp("firmware") / "host_stream"
    cmd = [CXX, "-std=c++11", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{HOST}",
           "-x", "c++", str(SKETCH), str(HOST / "main.cpp"), "-o", str(exe)]  # fmt: skip
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return exe


def run(exe: Path, **options) -> tuple[bytes, dict[str, str]]:
    args = [str(exe)] + [f"{k}={v}" for k, v in options.items()]
    result = subprocess.run(args, capture_output=True, timeout=60)
    assert result.returncode == 0, result.stderr
    info = dict(
        line.split("=", 1)
        for line in result.stderr.decode().split()
        if "=" in line
    )
    return result.stdout, info


def parse(data: bytes):
    parser = FrameParser()
    items = parser.feed(data) + parser.finish()
    return parser, items


def as_int16(x):
    return ((np.asarray(x) + 32768) % 65536) - 32768


def test_mpu9250_frames_decode_with_the_emulated_counts(firmware):
    data, info = run(firmware, chip="mpu9250", seconds=0.6)
    parser, items = parse(data)
    hello = items[0]
    assert isinstance(hello, Hello) and hello.boot
    assert (hello.who_am_i, hello.mag_wia, hello.has_mag) == (0x71, 0x48, True)
    assert hello.asa == (0xB0, 0xB1, 0xA5)  # read in fuse ROM mode
    assert (hello.gyro_range_dps, hello.accel_range_g, hello.rate_hz) == (500, 4, 100)
    assert (hello.dlpf_cfg, hello.smplrt_div, hello.mag_cntl1) == (3, 9, 0x16)
    assert hello.wire_timeout_us == 25000 and hello.mpu_address == 0x68
    # protocol version 2: type bit 7 set, CRC-32 little-endian over type, length, payload
    assert hello.version == 2 and data[2] == 0x81
    first_sample = data.index(b"\xa5\x5a\x82\x1b")
    frame = data[first_sample : first_sample + 4 + 27 + 4]
    assert int.from_bytes(frame[-4:], "little") == zlib.crc32(frame[2:-4])
    s = [i for i in items if isinstance(i, RawSample)]
    assert len(s) >= 55
    st = parser.stats
    assert st.crc_errors == 0 and st.garbage_bytes == 0 and st.dropped == 0
    assert st.implausible == 0 and st.rejected_hellos == 0
    assert [x.seq for x in s] == list(range(len(s)))
    # registers of emulated sample k: acc (100+k, -200-k, 8192), temp 1000+k,
    # gyro (3k-50, 7-2k, k); the firmware reads every sample once
    k = np.array([x.acc[0] - 100 for x in s])
    assert np.all(np.diff(k) == 1)
    assert np.array_equal([x.acc for x in s], np.stack([100 + k, -200 - k, 0 * k + 8192], 1))
    assert np.array_equal([x.temp for x in s], 1000 + k)
    assert np.array_equal([x.gyr for x in s], as_int16(np.stack([3 * k - 50, 7 - 2 * k, k], 1)))
    # 32-bit µs device time at the 100 Hz rate
    dt = np.diff([x.t_us for x in s])
    assert np.all(np.abs(dt - 10_000) < 300)
    # AK8963 measurement m: (1000+m, -1000-m, 500 + m%7), HOFL when m % 50 == 49
    new = [x for x in s if x.status & STATUS_MAG_NEW and not x.status & STATUS_MAG_OVERFLOW]
    m = np.array([x.mag[0] - 1000 for x in new])
    assert len(new) > 40
    assert np.array_equal([x.mag for x in new], np.stack([1000 + m, -1000 - m, 500 + m % 7], 1))
    overflow = [x for x in s if x.status & STATUS_MAG_OVERFLOW]
    assert len(overflow) == 1 and overflow[0].mag[0] - 1000 == 49
    # configuration written to the emulated chip
    assert info["mpu_0x1B"] == "0x08" and info["mpu_0x1C"] == "0x08"
    assert info["mpu_0x19"] == "0x09" and info["mpu_0x1A"] == "0x03"
    assert info["mpu_0x37"] == "0x02" and info["mpu_0x6B"] == "0x01"
    assert info["ak_cntl1"] == "0x16"
    assert info["wire_timeout_us"] == "25000" and info["reset"] == "1"


@pytest.mark.parametrize("chip, who", [("fake70", 0x70), ("fake73", 0x73), ("fake75", 0x75)])
def test_fake_chip_without_ak8963_reports_no_mag(firmware, chip, who):
    data, _ = run(firmware, chip=chip, seconds=0.2)
    parser, items = parse(data)
    hello = items[0]
    assert (hello.who_am_i, hello.has_mag, hello.mag_wia) == (who, False, 0)
    samples = [i for i in items if isinstance(i, RawSample)]
    assert samples and all(x.mag is None for x in samples)
    assert parser.stats.crc_errors == 0


def test_no_chip_hello_every_second(firmware):
    data, _ = run(firmware, chip="none", seconds=2.5)
    parser, items = parse(data)
    hellos = [i for i in items if isinstance(i, Hello)]
    assert len(hellos) == 3 and all(h.who_am_i == 0 and not h.has_mag for h in hellos)
    assert parser.stats.received == 0 and parser.stats.crc_errors == 0


def test_mpu6050_at_ad0_high(firmware):
    data, info = run(firmware, chip="mpu6050", seconds=0.2, ad0=1)
    _, items = parse(data)
    assert items[0].who_am_i == 0x68 and items[0].mpu_address == 0x69
    assert items[0].device_config().name == "MPU6050"
    assert "error" not in info  # no ACCEL_CONFIG2 write on the MPU6050


def test_bus_timeout_is_counted_and_the_sample_flagged(firmware):
    data, _ = run(firmware, chip="mpu9250", seconds=1.2, glitch=5)
    parser, items = parse(data)
    samples = [i for i in items if isinstance(i, RawSample)]
    bad = [x for x in samples if x.status & STATUS_IMU_I2C_ERROR]
    assert len(bad) == 1
    stats = [i for i in items if isinstance(i, Stats)]
    assert stats and stats[-1].i2c_timeouts == 1 and stats[-1].i2c_errors == 1
    # the 25 ms hang made the loop miss data-ready samples: their numbers are skipped
    assert stats[-1].data_ready_misses == parser.stats.dropped >= 1


def test_micros_wrap_is_unwrapped(firmware):
    data, _ = run(firmware, chip="mpu9250", seconds=0.4, t0_us=(1 << 32) - 300_000)
    _, items = parse(data)
    t = [x.t_us for x in items if isinstance(x, RawSample)]
    assert t[0] < (1 << 32) < t[-1]
    assert all(b - a < 20_000 for a, b in itertools.pairwise(t))


def test_text_mode_command(firmware):
    data, _ = run(firmware, chip="mpu9250", seconds=0.5, cmd_at_ms=300, cmd="t")
    cut = data.index(b"# ahrskit")
    binary, text = data[:cut], data[cut:]
    parser, _ = parse(binary)
    assert parser.stats.crc_errors == 0 and parser.stats.garbage_bytes == 0
    tp = TextLineParser()
    samples = tp.feed(text)
    assert tp.hello is not None and tp.hello.asa == (0xB0, 0xB1, 0xA5) and tp.hello.has_mag
    assert len(samples) >= 10 and tp.stats.unparseable_lines == 0
    k = np.array([x.acc[0] - 100 for x in samples])
    assert np.all(np.diff(k) == 1) and np.all(np.diff([x.seq for x in samples]) == 1)


class _Bytes:
    finished = False

    def __init__(self, data):
        self.data = data

    def read(self):
        out, self.data = self.data, b""
        return out

    def write(self, data):
        pass


def test_firmware_output_to_si_units(firmware):
    data, _ = run(firmware, chip="mpu9250", seconds=0.3)
    reader = DeviceReader(_Bytes(data))
    block = reader.poll()
    assert reader.fmt == "binary" and not reader.config_assumed
    assert np.allclose(block.acc[:, 2], 9.80665)  # 8192 counts at ±4 g = 1 g
    # mag (1000+m, -1000-m, 500+m%7) in AK8963 axes, ASA 0xB0 on x: accel frame y = x_ak
    m0 = block.mag[0]
    asa_x = (0xB0 - 128) / 256 + 1
    assert m0[1] == pytest.approx(1000 * 0.15 * asa_x)
    assert m0[2] == pytest.approx(-500 * 0.15 * ((0xA5 - 128) / 256 + 1))


AVR_CORE = Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino")


@pytest.mark.skipif(
    shutil.which("avr-g++") is None or not AVR_CORE.is_dir(),
    reason="avr-gcc / Debian arduino-core-avr not installed",
)
def test_sketch_builds_for_the_atmega328p(tmp_path):
    result = subprocess.run(
        ["bash", str(ROOT / "firmware" / "build_avr.sh"), str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    text, data, bss = (int(v) for v in result.stdout.strip().splitlines()[-1].split()[:3])
    assert text + data < 30_720  # flash of a Nano (32 kB minus the 2 kB bootloader)
    assert data + bss < 1_536  # of 2 kB RAM, leave room for the stack
    assert (tmp_path / "ahrskit_stream.hex").stat().st_size > 0
