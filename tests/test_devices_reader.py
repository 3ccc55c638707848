"""DeviceReader on awkward streams (the issue's probes): text before binary, boot noise, a
format switch, device resets mid-recording, MAG_OVERFLOW flags kept per sample."""

from __future__ import annotations

import numpy as np

from ahrskit.cli.live import _Attitude
from ahrskit.devices import DeviceReader
from ahrskit.devices.protocol import (
    STATUS_MAG_ABSENT,
    STATUS_MAG_INVALID,
    STATUS_MAG_NEW,
    STATUS_MAG_OVERFLOW,
    Hello,
    encode_hello,
    encode_samples,
)
from ahrskit.sensors import device

PERIOD_US = 10_000


class Chunks:
    """A source handing over one chunk per read (then nothing)."""

    finished = False

    def __init__(self, *chunks: bytes) -> None:
        self.chunks = list(chunks)

    def read(self) -> bytes:
        return self.chunks.pop(0) if self.chunks else b""

    def write(self, data: bytes) -> None:
        pass


def frames(n, start=0, t0=250_000, mag=True, status=None):
    k = np.arange(start, start + n)
    acc = np.stack([k % 100, -(k % 50), np.full(n, 8192)], axis=1)
    gyr = np.stack([k % 7, k % 11, -(k % 13)], axis=1)
    m = np.stack([np.full(n, 300), k % 90, np.full(n, -200)], axis=1) if mag else None
    st = np.full(n, STATUS_MAG_NEW if mag else 0) if status is None else status
    return b"".join(encode_samples(k, t0 + PERIOD_US * (k - start), acc, gyr, m, st))


def read_all(reader: DeviceReader, polls: int = 20):
    blocks = [reader.poll() for _ in range(polls)] + [reader.finish()]
    blocks = [b for b in blocks if b is not None]
    cat = {
        key: np.concatenate([getattr(b, key) for b in blocks]) for key in ("t_s", "seq", "status")
    }
    cat["mag"] = None if blocks[0].mag is None else np.concatenate([b.mag for b in blocks])
    return cat


def test_leftover_text_lines_do_not_make_the_reader_discard_the_binary_stream():
    text = b"".join(b"1,2,16384,4,5,6\r\n" for _ in range(3))  # the sketch's last text lines
    stream = encode_hello(Hello()) + frames(300)
    reader = DeviceReader(Chunks(text, stream[:1000], stream[1000:]))
    out = read_all(reader)
    assert reader.fmt == "binary" and np.array_equal(out["seq"], np.arange(300))


def test_boot_noise_before_the_frames_is_garbage_not_the_end():
    rng = np.random.default_rng(5)
    noise = rng.integers(0, 256, 5000, dtype=np.uint8).tobytes()
    stream = noise + encode_hello(Hello()) + frames(200)
    reader = DeviceReader(Chunks(*(stream[k : k + 512] for k in range(0, len(stream), 512))))
    out = read_all(reader, polls=40)
    assert reader.fmt == "binary" and np.array_equal(out["seq"], np.arange(200))
    assert reader.stats.garbage_bytes >= 4990


def test_a_binary_stream_that_switches_to_text_goes_on_with_increasing_time():
    binary = encode_hello(Hello()) + frames(50)
    text = b"".join(b"%d,%d,1,2,16384,4,5,6,300,1,-200,1\n" % (k, 40_000 + k * PERIOD_US)
                    for k in range(50, 80))  # fmt: skip
    comment = b"# ahrskit who_am_i=113 mag_wia=72 asa=128,128,128 gyro_dps=500 accel_g=4"
    comment += b" rate_hz=100"
    header = comment + b"\nseq,t_us,ax,ay,az,gx,gy,gz,mx,my,mz,status\n"  # the 't' command
    reader = DeviceReader(Chunks(binary, header + text))
    out = read_all(reader)
    assert reader.fmt == "text" and reader.format_switches == 1
    assert np.array_equal(out["seq"], np.arange(80))
    assert np.all(np.diff(out["t_s"]) > 0)


def test_device_reset_without_magnetometer_mid_recording_goes_on():
    no_mag = Hello(who_am_i=0x70, mag_wia=0, has_mag=False)
    chunks = (
        encode_hello(Hello()) + frames(100, t0=250_000),
        encode_hello(no_mag) + frames(100, t0=250_000, mag=False),
    )
    reader = DeviceReader(Chunks(*chunks))
    out = read_all(reader)
    assert len(out["seq"]) == 200 and reader.stats.device_resets == 1
    assert np.all(np.diff(out["t_s"]) > 0)
    absent = (out["status"] & STATUS_MAG_ABSENT) != 0
    assert not absent[:100].any() and absent[100:].all()
    assert np.all(out["mag"][100:] == 0) and np.all(np.linalg.norm(out["mag"][:100], axis=1) > 0)
    assert reader.summary()["device_resets"] == 1


def test_board_that_loses_its_chip_mid_recording_is_logged_and_the_recording_goes_on(caplog):
    lost = Hello(who_am_i=0, mag_wia=0, has_mag=False)
    chunks = (
        encode_hello(Hello()) + frames(50),
        encode_hello(lost) + encode_hello(lost),
        encode_hello(Hello()) + frames(50, t0=300_000),
    )
    reader = DeviceReader(Chunks(*chunks))
    out = read_all(reader)
    assert len(out["seq"]) == 100 and reader.no_chip_reports == 2
    assert reader.stats.device_resets == 1
    assert "no MPU" in caplog.text


def test_mag_overflow_is_kept_per_sample_and_not_fused_by_live():
    status = np.full(200, STATUS_MAG_NEW)
    status[100:120] |= STATUS_MAG_OVERFLOW
    stream = encode_hello(Hello()) + frames(200, status=status)
    out = read_all(DeviceReader(Chunks(stream)))
    flagged = (out["status"] & STATUS_MAG_OVERFLOW) != 0
    assert np.array_equal(np.flatnonzero(flagged), np.arange(100, 120))
    assert np.all(out["status"][flagged] & STATUS_MAG_INVALID)


def test_live_does_not_fuse_flagged_or_zero_magnetometer_samples():
    """A wild field flagged MAG_OVERFLOW (or an all-zero dropout) must not move the heading."""
    from ahrskit.devices.reader import SampleBlock

    n = 300
    gyr = np.zeros((n, 3))
    acc = np.tile([0.0, 0.0, 9.80665], (n, 1))
    mag = np.tile([20.0, 0.0, -40.0], (n, 1))
    status = np.full(n, STATUS_MAG_NEW)
    wild = mag.copy()
    wild[150:250] = [-20.0, 30.0, -40.0]  # a field pointing 124° away
    status_wild = status.copy()
    status_wild[150:200] |= STATUS_MAG_OVERFLOW
    wild[200:250] = 0.0  # dropout
    t = np.arange(n) * 0.01
    seq = np.arange(n)
    yaw = []
    for m, st in ((mag, status), (wild, status_wild)):
        att = _Attitude("mekf", 100.0, {})
        att.feed(SampleBlock(t, gyr, acc, m, seq, st))
        yaw.append(att.euler_deg[2])
    assert abs(yaw[0] - yaw[1]) < 0.5


def test_config_assumed_without_hello_uses_the_fallback():
    reader = DeviceReader(Chunks(frames(30)), fallback=device("MPU9250"), hello_timeout_s=0.0)
    out = read_all(reader)
    assert reader.config_assumed and len(out["seq"]) == 30


class Ended(Chunks):
    """Chunks, then the end of the stream (as a simulation that finished)."""

    @property
    def finished(self) -> bool:
        return not self.chunks

    def close(self) -> None:
        pass


def test_record_goes_on_through_a_reset_without_magnetometer(tmp_path, monkeypatch, capsys):
    """The issue's probe: a reset (a hello without magnetometer) mid-recording ended
    ``record`` and lost the rest of the stream."""
    import json

    from ahrskit.cli.main import main
    from ahrskit.devices import session as session_module
    from ahrskit.io import load

    no_mag = Hello(who_am_i=0x70, mag_wia=0, has_mag=False)
    source = Ended(
        encode_hello(Hello()) + frames(100),
        encode_hello(no_mag) + frames(100, mag=False),
    )
    fake = session_module.DeviceSession(DeviceReader(source), source)
    monkeypatch.setattr(session_module, "session_from_args", lambda args: fake)
    out = tmp_path / "reset.h5"
    assert main(["record", "--port", "/dev/null", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["samples_written"] == 200 and summary["device_resets"] == 1
    rec = load(out)
    assert len(rec) == 200 and np.all(np.diff(rec.t_s) > 0)
    absent = (rec.meta["status"] & STATUS_MAG_ABSENT) != 0
    assert absent.sum() == 100 and np.all(rec.mag[absent] == 0)
