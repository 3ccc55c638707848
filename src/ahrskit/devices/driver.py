"""Register-level driver of the MPU6050 / MPU9250 (+ AK8963) over Linux I2C (smbus2).

The same steps as the firmware (``firmware/arduino/ahrskit_stream``), in Python, for a
Raspberry Pi or any Linux board: reset, clock, ranges, DLPF, sample rate, I2C bypass to
reach the AK8963, fuse-ROM ASA, continuous mode 2 at 16 bit; then, on each data-ready
flag, one 14-byte burst read from ACCEL_XOUT_H (big-endian accel, temperature, gyro) and,
when the AK8963 has a new measurement, a 7-byte read from HXL ending with ST2
(little-endian; reading ST2 releases the data registers; HOFL flags an overflow).

The driver emits protocol frames (:mod:`ahrskit.devices.protocol`), so its output goes
through the same parser and counters as a serial board's.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

from ahrskit.devices.protocol import (
    AK8963_CNTL1_CONT2_16BIT,
    AK8963_WIA,
    STATUS_IMU_I2C_ERROR,
    STATUS_MAG_I2C_ERROR,
    STATUS_MAG_NEW,
    STATUS_MAG_OVERFLOW,
    Hello,
    Stats,
    encode_hello,
    encode_sample,
    encode_stats,
)

__all__ = ["MPU_ADDRESSES", "Mpu9250Driver", "Reg"]

#: I2C addresses of the MPU (AD0 low, AD0 high) and of the AK8963 behind the bypass.
MPU_ADDRESSES = (0x68, 0x69)
AK8963_ADDRESS = 0x0C


class Reg:
    """Register addresses (RM-MPU-9250A-00, AK8963 datasheet)."""

    SMPLRT_DIV = 0x19
    CONFIG = 0x1A
    GYRO_CONFIG = 0x1B
    ACCEL_CONFIG = 0x1C
    ACCEL_CONFIG2 = 0x1D  # MPU6500/9250 only
    INT_PIN_CFG = 0x37
    INT_ENABLE = 0x38
    INT_STATUS = 0x3A
    ACCEL_XOUT_H = 0x3B
    USER_CTRL = 0x6A
    PWR_MGMT_1 = 0x6B
    WHO_AM_I = 0x75
    # AK8963
    WIA = 0x00
    ST1 = 0x02
    HXL = 0x03
    ST2 = 0x09
    CNTL1 = 0x0A
    ASAX = 0x10


#: INT_PIN_CFG.BYPASS_EN: the auxiliary I2C bus (AK8963) appears on the main bus.
BYPASS_EN = 0x02
#: INT_ENABLE / INT_STATUS bit of "raw data ready".
DATA_RDY = 0x01
PWR_RESET = 0x80
CLKSEL_PLL = 0x01
AK8963_POWER_DOWN = 0x00
AK8963_FUSE_ROM = 0x0F
ST1_DRDY = 0x01
ST2_HOFL = 0x08
#: WHO_AM_I of the MPU6050 (no ACCEL_CONFIG2 register).
WHO_AM_I_MPU6050 = 0x68

_BURST = struct.Struct(">7h")  # ax ay az temp gx gy gz, big-endian
_MAG = struct.Struct("<3hB")  # hx hy hz (little-endian), ST2


class Mpu9250Driver:
    """Configure an MPU and stream its samples as protocol frames.

    Parameters
    ----------
    bus : smbus2.SMBus-like
        Object with ``read_byte_data(addr, reg)``, ``write_byte_data(addr, reg, value)``,
        ``read_i2c_block_data(addr, reg, n)``; errors raise ``OSError``.
    address : int, optional
        MPU address; probed at 0x68 then 0x69 when omitted.
    gyro_fs_sel, accel_fs_sel : int
        FS_SEL (0..3: ±250/500/1000/2000 °/s) and AFS_SEL (0..3: ±2/4/8/16 g).
    dlpf_cfg : int
        CONFIG.DLPF_CFG (0..6; 3 is 41 Hz gyro bandwidth on the MPU9250).
    smplrt_div : int
        Output rate 1 kHz / (1 + SMPLRT_DIV) (with the DLPF on); 9 gives 100 Hz.
    sleep, clock_us : callable
        ``sleep(s)`` and ``clock_us() -> int`` (µs); injectable for tests.
    """

    def __init__(
        self,
        bus,
        *,
        address: int | None = None,
        gyro_fs_sel: int = 1,
        accel_fs_sel: int = 1,
        dlpf_cfg: int = 3,
        smplrt_div: int = 9,
        sleep: Callable[[float], None] = time.sleep,
        clock_us: Callable[[], int] | None = None,
    ) -> None:
        for name, value, hi in (
            ("gyro_fs_sel", gyro_fs_sel, 3),
            ("accel_fs_sel", accel_fs_sel, 3),
            ("dlpf_cfg", dlpf_cfg, 6),
            ("smplrt_div", smplrt_div, 255),
        ):
            if not (isinstance(value, int) and 0 <= value <= hi):
                raise ValueError(f"{name} must be an integer in 0..{hi}; got {value!r}")
        self.bus = bus
        self.address = address
        self.gyro_fs_sel = gyro_fs_sel
        self.accel_fs_sel = accel_fs_sel
        self.dlpf_cfg = dlpf_cfg
        self.smplrt_div = smplrt_div
        self._sleep = sleep
        self._clock_us = clock_us or (lambda: time.monotonic_ns() // 1000)
        self.who_am_i = 0
        self.mag_wia = 0
        self.has_mag = False
        self.asa = (128, 128, 128)
        self.seq = 0
        self.i2c_errors = 0
        self.data_ready_misses = 0
        self._last_mag = (0, 0, 0)
        self._last_stats_us = 0

    # -- set-up -------------------------------------------------------------------------
    def begin(self) -> bytes:
        """Find and configure the chip; return the boot hello frame.

        Raises ``ValueError`` when no MPU answers at 0x68 or 0x69.
        """
        self.address = self._find_mpu()
        self._configure_mpu()
        self._configure_mag()
        self.seq = 0
        self._last_stats_us = self._clock_us()
        return self.hello_frame(boot=True)

    def hello(self, boot: bool = True) -> Hello:
        """The hello of the current configuration."""
        return Hello(
            who_am_i=self.who_am_i,
            mag_wia=self.mag_wia,
            has_mag=self.has_mag,
            asa=self.asa,
            gyro_fs_sel=self.gyro_fs_sel,
            accel_fs_sel=self.accel_fs_sel,
            dlpf_cfg=self.dlpf_cfg,
            smplrt_div=self.smplrt_div,
            rate_hz=round(1000 / (1 + self.smplrt_div)),
            next_seq=self.seq & 0xFFFF,
            boot=boot,
            mpu_address=self.address or 0,
            mag_cntl1=AK8963_CNTL1_CONT2_16BIT if self.has_mag else 0,
            wire_timeout_us=0,
        )

    def hello_frame(self, boot: bool = True) -> bytes:
        """The hello frame bytes."""
        return encode_hello(self.hello(boot))

    def _find_mpu(self) -> int:
        candidates = (self.address,) if self.address is not None else MPU_ADDRESSES
        for addr in candidates:
            try:
                who = self.bus.read_byte_data(addr, Reg.WHO_AM_I)
            except OSError:
                continue
            self.who_am_i = int(who)
            return addr
        tried = ", ".join(f"0x{a:02X}" for a in candidates)
        raise ValueError(f"no MPU6050/MPU9250 answered on the I2C bus at {tried} (check wiring)")

    def _configure_mpu(self) -> None:
        w = self._write_mpu
        w(Reg.PWR_MGMT_1, PWR_RESET)
        self._sleep(0.1)
        w(Reg.PWR_MGMT_1, CLKSEL_PLL)
        self._sleep(0.01)
        w(Reg.SMPLRT_DIV, self.smplrt_div)
        w(Reg.CONFIG, self.dlpf_cfg)
        w(Reg.GYRO_CONFIG, self.gyro_fs_sel << 3)
        w(Reg.ACCEL_CONFIG, self.accel_fs_sel << 3)
        if self.who_am_i != WHO_AM_I_MPU6050:
            w(Reg.ACCEL_CONFIG2, self.dlpf_cfg)
        w(Reg.USER_CTRL, 0x00)  # I2C master off: needed for the bypass
        w(Reg.INT_PIN_CFG, BYPASS_EN)
        w(Reg.INT_ENABLE, DATA_RDY)

    def _configure_mag(self) -> None:
        self.has_mag = False
        try:
            self.mag_wia = int(self.bus.read_byte_data(AK8963_ADDRESS, Reg.WIA))
        except OSError:
            self.mag_wia = 0  # fake MPU9250 (MPU6500 die) or MPU6050: no AK8963
            return
        if self.mag_wia != AK8963_WIA:
            return
        w = self._write_mag
        w(Reg.CNTL1, AK8963_POWER_DOWN)
        self._sleep(0.01)
        w(Reg.CNTL1, AK8963_FUSE_ROM)
        self._sleep(0.01)
        asa = self.bus.read_i2c_block_data(AK8963_ADDRESS, Reg.ASAX, 3)
        self.asa = (int(asa[0]), int(asa[1]), int(asa[2]))
        w(Reg.CNTL1, AK8963_POWER_DOWN)
        self._sleep(0.01)
        w(Reg.CNTL1, AK8963_CNTL1_CONT2_16BIT)
        self._sleep(0.01)
        self.has_mag = True

    def _write_mpu(self, reg: int, value: int) -> None:
        assert self.address is not None
        self.bus.write_byte_data(self.address, reg, value)

    def _write_mag(self, reg: int, value: int) -> None:
        self.bus.write_byte_data(AK8963_ADDRESS, reg, value)

    # -- streaming ----------------------------------------------------------------------
    def poll(self) -> bytes:
        """Frames for a new sample if the chip has one (else ``b""``); a stats frame per s."""
        assert self.address is not None, "call begin() first"
        try:
            ready = self.bus.read_byte_data(self.address, Reg.INT_STATUS) & DATA_RDY
        except OSError:
            self.i2c_errors += 1
            return b""
        if not ready:
            return b""
        t_us = self._clock_us()
        frame = self._sample_frame(t_us)
        if t_us - self._last_stats_us >= 1_000_000:
            self._last_stats_us = t_us
            frame += encode_stats(Stats(self.i2c_errors, 0, self.data_ready_misses))
        return frame

    def read_sample(self) -> tuple[tuple[int, ...], int, tuple[int, ...], tuple[int, ...], int]:
        """One burst read: ``(acc, temp, gyr, mag, status)`` raw counts (mag in AK8963 axes)."""
        status = 0
        try:
            block = bytes(self.bus.read_i2c_block_data(self.address, Reg.ACCEL_XOUT_H, 14))
            ax, ay, az, temp, gx, gy, gz = _BURST.unpack(block)
        except OSError:
            self.i2c_errors += 1
            status |= STATUS_IMU_I2C_ERROR
            ax = ay = az = temp = gx = gy = gz = 0
        mag = self._last_mag
        if self.has_mag:
            mag, mag_status = self._read_mag()
            status |= mag_status
        return (ax, ay, az), temp, (gx, gy, gz), mag, status

    def _read_mag(self) -> tuple[tuple[int, int, int], int]:
        try:
            st1 = self.bus.read_byte_data(AK8963_ADDRESS, Reg.ST1)
            if not st1 & ST1_DRDY:
                return self._last_mag, 0
            data = bytes(self.bus.read_i2c_block_data(AK8963_ADDRESS, Reg.HXL, 7))
        except OSError:
            self.i2c_errors += 1
            return self._last_mag, STATUS_MAG_I2C_ERROR
        hx, hy, hz, st2 = _MAG.unpack(data)
        if st2 & ST2_HOFL:
            return (hx, hy, hz), STATUS_MAG_NEW | STATUS_MAG_OVERFLOW
        self._last_mag = (hx, hy, hz)
        return self._last_mag, STATUS_MAG_NEW

    def _sample_frame(self, t_us: int) -> bytes:
        acc, temp, gyr, mag, status = self.read_sample()
        frame = encode_sample(self.seq, t_us, acc, gyr, mag if self.has_mag else None, status, temp)
        self.seq = (self.seq + 1) & 0xFFFF
        return frame
