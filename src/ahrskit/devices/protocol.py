r"""The ahrskit serial protocol: frames, CRC-32 (v2) / CRC-16 (v1), encoder and decoder.

One frame (all multi-byte payload fields little-endian; see ``docs/protocol.md``)::

    +------+------+------+--------+-------------------+-----------------------------+
    | 0xA5 | 0x5A | type | length | payload (length)  | v2: CRC-32 (LE) / v1: CRC-16 (BE) |
    +------+------+------+--------+-------------------+-----------------------------+

Version 2 (the firmware's, types ``0x81``-``0x83``) ends with the CRC-32 of zlib / IEEE 802.3
(polynomial 0x04C11DB7 reflected, initial value and final XOR 0xFFFFFFFF; check value
``crc32(b"123456789") == 0xCBF43926``) over ``type``, ``length`` and the payload, little-endian.
A damaged frame passes it with probability 2⁻³² (CRC-16: 2⁻¹⁶), and every burst of at most
32 bits is detected. Version 1 (types ``0x01``-``0x03``, CRC-16/CCITT-FALSE big-endian, check
value ``0x29B1``) is still read. The payloads are the same in both versions.

This module is shared by the firmware emulation tests, the simulator and the parser: the
simulator sends exactly the bytes that the firmware sends.
"""

from __future__ import annotations

import binascii
import struct
import zlib
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "FLAG_BOOT",
    "FLAG_HAS_MAG",
    "PAYLOAD_LENGTHS",
    "PROTOCOL_VERSION",
    "STATUS_DEVICE_BITS",
    "STATUS_IMU_I2C_ERROR",
    "STATUS_MAG_ABSENT",
    "STATUS_MAG_I2C_ERROR",
    "STATUS_MAG_INVALID",
    "STATUS_MAG_NEW",
    "STATUS_MAG_OVERFLOW",
    "SYNC",
    "TYPE_HELLO",
    "TYPE_SAMPLE",
    "TYPE_STATS",
    "TYPE_V2",
    "Hello",
    "RawSample",
    "Stats",
    "chip_name",
    "crc16_ccitt_false",
    "crc32",
    "encode_frame",
    "encode_hello",
    "encode_sample",
    "encode_samples",
    "encode_stats",
]

#: The two sync bytes that start every frame.
SYNC = b"\xa5\x5a"
#: Frame types (the payload kind; on the wire, version 2 sets bit 7: 0x81, 0x82, 0x83).
TYPE_HELLO = 0x01
TYPE_SAMPLE = 0x02
TYPE_STATS = 0x03
#: Bit 7 of the type byte: a version-2 frame (CRC-32) rather than version 1 (CRC-16).
TYPE_V2 = 0x80
#: Version of the protocol the encoders write (first byte of the hello payload).
PROTOCOL_VERSION = 2
#: Bytes before the payload (sync, type, length).
HEADER_BYTES = 4
#: Bytes of the CRC after the payload, by protocol version.
CRC_BYTES_V1 = 2
CRC_BYTES_V2 = 4
CRC_BYTES = CRC_BYTES_V1

#: Hello payload: version, WHO_AM_I, MPU I2C address, AK8963 WIA, flags, ASA x/y/z,
#: GYRO FS_SEL, ACCEL AFS_SEL, DLPF_CFG, SMPLRT_DIV, AK8963 CNTL1, reserved,
#: rate_hz (u16), firmware version (u16), Wire timeout µs (u16), next sequence number (u16).
HELLO_STRUCT = struct.Struct("<BBBBB3BBBBBBBHHHH")
#: Sample payload: seq (u16), t_us (u32), accel xyz, temperature, gyro xyz, mag xyz
#: (int16; mag in the AK8963's own axes), status (u8).
SAMPLE_STRUCT = struct.Struct("<HI3hh3h3hB")
#: Stats payload: I2C errors (u32), I2C timeouts with bus reset (u32), data-ready misses (u32).
STATS_STRUCT = struct.Struct("<III")

#: Payload length of each known wire type, both versions (another length is a false sync).
PAYLOAD_LENGTHS = {
    kind | version_bit: size
    for kind, size in (
        (TYPE_HELLO, HELLO_STRUCT.size),
        (TYPE_SAMPLE, SAMPLE_STRUCT.size),
        (TYPE_STATS, STATS_STRUCT.size),
    )
    for version_bit in (0, TYPE_V2)
}

#: Hello flags.
FLAG_HAS_MAG = 0x01  # an AK8963 answered with WIA 0x48 and is in continuous mode 2
FLAG_BOOT = 0x02  # sent at start-up (device time and sequence restart), not on request

#: Sample status bits.
STATUS_MAG_NEW = 0x01  # the mag fields hold a new AK8963 measurement (ST1 DRDY was set)
STATUS_MAG_OVERFLOW = 0x02  # ST2 HOFL: magnetic sensor overflow, mag values invalid
STATUS_IMU_I2C_ERROR = 0x04  # the accel/gyro burst read failed: counts are not a measurement
STATUS_MAG_I2C_ERROR = 0x08  # the AK8963 read failed: mag fields repeat the last good value
#: Status bits a device may set; a frame with any other bit set is not believed.
STATUS_DEVICE_BITS = 0x0F
#: Set by the host (never on the wire, beyond the status byte): the sample has no
#: magnetometer reading (the device came back without one after a reset); mag fields are 0.
STATUS_MAG_ABSENT = 0x100
#: A sample whose status has one of these bits carries no valid magnetometer reading.
STATUS_MAG_INVALID = STATUS_MAG_OVERFLOW | STATUS_MAG_ABSENT

#: AK8963 CNTL1 value for 16-bit output, continuous measurement mode 2 (100 Hz).
AK8963_CNTL1_CONT2_16BIT = 0x16
#: AK8963 WIA (device ID) register content.
AK8963_WIA = 0x48


def crc16_ccitt_false(data: bytes | bytearray | memoryview, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (poly 0x1021, init 0xFFFF, MSB first, no final XOR)."""
    return binascii.crc_hqx(data, crc)


def crc32(data: bytes | bytearray | memoryview) -> int:
    """CRC-32 of zlib / IEEE 802.3 (reflected poly 0xEDB88320, init and final XOR 0xFFFFFFFF)."""
    return zlib.crc32(data)


def encode_frame(frame_type: int, payload: bytes, version: int = PROTOCOL_VERSION) -> bytes:
    """One frame: sync, wire type, length, payload, CRC (v2: CRC-32 LE; v1: CRC-16 BE).

    ``frame_type`` is the payload kind (``TYPE_*``, bit 7 clear); version 2 sets bit 7 of
    the wire type.
    """
    if not 0 <= frame_type <= 0x7F:
        raise ValueError(f"frame type must be in 0..127 (bit 7 is the version); got {frame_type}")
    if len(payload) > 255:
        raise ValueError(f"payload too long ({len(payload)} bytes; at most 255)")
    if version == 2:
        body = bytes((frame_type | TYPE_V2, len(payload))) + payload
        return SYNC + body + crc32(body).to_bytes(4, "little")
    if version == 1:
        body = bytes((frame_type, len(payload))) + payload
        return SYNC + body + crc16_ccitt_false(body).to_bytes(2, "big")
    raise ValueError(f"protocol version must be 1 or 2; got {version!r}")


def chip_name(who_am_i: int) -> str:
    """ahrskit chip name for a WHO_AM_I value: 0x68 → MPU6050, anything else → MPU9250.

    The MPU6500 family (0x70, 0x71 MPU9250, 0x73 MPU9255, 0x75 clones) shares the
    MPU9250's accel/gyro registers and scales; whether a magnetometer is present is
    decided by the AK8963 probe, not by this name.
    """
    return "MPU6050" if who_am_i in (0x68, 0x69, 0x72, 0x98) else "MPU9250"


@dataclass(frozen=True)
class Hello:
    """The hello frame: what the device found and how it configured it.

    Attributes
    ----------
    who_am_i : int
        MPU WHO_AM_I register (0x75): 0x68 MPU6050, 0x71 MPU9250, 0x70/0x73/0x75 relatives
        and clones.
    mag_wia : int
        AK8963 WIA register (0x48 when it answered; 0 when no AK8963 acknowledged).
    has_mag : bool
        True when the AK8963 answered and runs in 16-bit continuous mode 2.
    asa : tuple of 3 int
        AK8963 fuse-ROM sensitivity adjustment ASAX, ASAY, ASAZ (128 = none).
    gyro_fs_sel, accel_fs_sel : int
        FS_SEL / AFS_SEL (0..3): ±250·2^k °/s and ±2·2^k g.
    dlpf_cfg, smplrt_div : int
        CONFIG.DLPF_CFG and SMPLRT_DIV: output rate 1 kHz / (1 + SMPLRT_DIV).
    rate_hz : int
        Nominal sample rate of the stream, Hz.
    next_seq : int
        Sequence number of the next sample frame.
    boot : bool
        Sent at start-up (device time and sequence restart) rather than on request.
    """

    who_am_i: int = 0x71
    mag_wia: int = AK8963_WIA
    has_mag: bool = True
    asa: tuple[int, int, int] = (128, 128, 128)
    gyro_fs_sel: int = 1
    accel_fs_sel: int = 1
    dlpf_cfg: int = 3
    smplrt_div: int = 9
    rate_hz: int = 100
    next_seq: int = 0
    boot: bool = True
    mpu_address: int = 0x68
    mag_cntl1: int = AK8963_CNTL1_CONT2_16BIT
    firmware_version: int = 1
    wire_timeout_us: int = 25000
    version: int = PROTOCOL_VERSION

    @property
    def gyro_range_dps(self) -> int:
        """Gyro full scale, ±°/s."""
        return 250 << (self.gyro_fs_sel & 3)

    @property
    def accel_range_g(self) -> int:
        """Accelerometer full scale, ±g."""
        return 2 << (self.accel_fs_sel & 3)

    @property
    def chip(self) -> str:
        """ahrskit chip name (see :func:`chip_name`)."""
        return chip_name(self.who_am_i)

    def device_config(self):
        """The :class:`ahrskit.sensors.DeviceConfig` the counts were taken with."""
        from ahrskit.sensors import device

        return device(
            self.chip,
            gyro_range_dps=self.gyro_range_dps,
            accel_range_g=self.accel_range_g,
            mag_bits=16,
            mag_asa=self.asa,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description (stored in a recording's metadata)."""
        return {
            "protocol_version": self.version,
            "who_am_i": self.who_am_i,
            "mpu_address": self.mpu_address,
            "mag_wia": self.mag_wia,
            "has_mag": self.has_mag,
            "asa": list(self.asa),
            "gyro_range_dps": self.gyro_range_dps,
            "accel_range_g": self.accel_range_g,
            "dlpf_cfg": self.dlpf_cfg,
            "smplrt_div": self.smplrt_div,
            "mag_cntl1": self.mag_cntl1,
            "rate_hz": self.rate_hz,
            "firmware_version": self.firmware_version,
            "wire_timeout_us": self.wire_timeout_us,
        }


class RawSample(NamedTuple):
    """One decoded sample frame (raw counts; a named tuple: cheap to make at 100 kHz).

    ``t_us`` is the device timestamp unwrapped past the 32-bit µs wrap by the parser
    (the frame carries it modulo 2³²). ``mag`` is None when the device has no magnetometer.
    """

    seq: int
    t_us: int
    acc: tuple[int, int, int]
    temp: int
    gyr: tuple[int, int, int]
    mag: tuple[int, int, int] | None
    status: int


@dataclass(frozen=True)
class Stats:
    """Device-side counters (stats frame, sent once a second by the firmware)."""

    i2c_errors: int
    i2c_timeouts: int
    data_ready_misses: int


def encode_hello(h: Hello) -> bytes:
    """The hello frame of ``h``, in protocol version ``h.version``."""
    flags = (FLAG_HAS_MAG if h.has_mag else 0) | (FLAG_BOOT if h.boot else 0)
    payload = HELLO_STRUCT.pack(
        h.version, h.who_am_i, h.mpu_address, h.mag_wia, flags, *h.asa,
        h.gyro_fs_sel, h.accel_fs_sel, h.dlpf_cfg, h.smplrt_div, h.mag_cntl1, 0,
        h.rate_hz, h.firmware_version, h.wire_timeout_us, h.next_seq & 0xFFFF,
    )  # fmt: skip
    return encode_frame(TYPE_HELLO, payload, h.version)


def decode_hello(payload: bytes) -> Hello:
    """Inverse of :func:`encode_hello` for the payload bytes."""
    v = HELLO_STRUCT.unpack(payload)
    return Hello(
        version=v[0], who_am_i=v[1], mpu_address=v[2], mag_wia=v[3],
        has_mag=bool(v[4] & FLAG_HAS_MAG), boot=bool(v[4] & FLAG_BOOT), asa=(v[5], v[6], v[7]),
        gyro_fs_sel=v[8], accel_fs_sel=v[9], dlpf_cfg=v[10], smplrt_div=v[11], mag_cntl1=v[12],
        rate_hz=v[14], firmware_version=v[15], wire_timeout_us=v[16], next_seq=v[17],
    )  # fmt: skip


def encode_sample(
    seq: int,
    t_us: int,
    acc: ArrayLike,
    gyr: ArrayLike,
    mag: ArrayLike | None = None,
    status: int = 0,
    temp: int = 0,
    version: int = PROTOCOL_VERSION,
) -> bytes:
    """One sample frame; ``seq`` and ``t_us`` are taken modulo 2¹⁶ and 2³²."""
    a = [int(x) for x in np.asarray(acc).reshape(3)]
    g = [int(x) for x in np.asarray(gyr).reshape(3)]
    m = [0, 0, 0] if mag is None else [int(x) for x in np.asarray(mag).reshape(3)]
    payload = SAMPLE_STRUCT.pack(
        int(seq) & 0xFFFF, int(t_us) & 0xFFFFFFFF, *a, int(temp), *g, *m, int(status) & 0xFF
    )
    return encode_frame(TYPE_SAMPLE, payload, version)


def encode_samples(
    seq: ArrayLike,
    t_us: ArrayLike,
    acc: ArrayLike,
    gyr: ArrayLike,
    mag: ArrayLike | None = None,
    status: ArrayLike | None = None,
    temp: ArrayLike | None = None,
    version: int = PROTOCOL_VERSION,
) -> list[bytes]:
    """Frames of N samples (arrays of shape (N,), (N, 3)); one bytes object per frame."""
    seq_ = np.asarray(seq, dtype=np.int64).reshape(-1)
    n = seq_.shape[0]
    t_ = np.asarray(t_us, dtype=np.int64).reshape(n)
    acc_ = np.asarray(acc, dtype=np.int64).reshape(n, 3)
    gyr_ = np.asarray(gyr, dtype=np.int64).reshape(n, 3)
    mag_ = np.zeros((n, 3), np.int64) if mag is None else np.asarray(mag, np.int64).reshape(n, 3)
    st = np.zeros(n, np.int64) if status is None else np.asarray(status, np.int64).reshape(n)
    tp = np.zeros(n, np.int64) if temp is None else np.asarray(temp, np.int64).reshape(n)
    return [
        encode_sample(seq_[k], t_[k], acc_[k], gyr_[k], mag_[k], st[k], tp[k], version)
        for k in range(n)
    ]


def decode_sample_payload(payload: bytes, has_mag: bool) -> tuple[int, int, RawSample]:
    """``(seq, t_us mod 2³², sample)`` from a sample payload (``sample.t_us`` not unwrapped)."""
    v = SAMPLE_STRUCT.unpack(payload)
    seq, t_us = v[0], v[1]
    sample = RawSample(
        seq=seq,
        t_us=t_us,
        acc=(v[2], v[3], v[4]),
        temp=v[5],
        gyr=(v[6], v[7], v[8]),
        mag=(v[9], v[10], v[11]) if has_mag else None,
        status=v[12],
    )
    return seq, t_us, sample


def encode_stats(s: Stats, version: int = PROTOCOL_VERSION) -> bytes:
    """The stats frame of ``s``."""
    payload = STATS_STRUCT.pack(
        s.i2c_errors & 0xFFFFFFFF, s.i2c_timeouts & 0xFFFFFFFF, s.data_ready_misses & 0xFFFFFFFF
    )
    return encode_frame(TYPE_STATS, payload, version)


def decode_stats(payload: bytes) -> Stats:
    """Inverse of :func:`encode_stats` for the payload bytes."""
    return Stats(*STATS_STRUCT.unpack(payload))
