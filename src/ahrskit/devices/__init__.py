"""Live devices: the serial protocol, streaming parsers, sources, simulator, I2C driver.

* :mod:`~ahrskit.devices.protocol` — frames, CRC-32 (v2) / CRC-16 (v1) (``docs/protocol.md``);
* :mod:`~ahrskit.devices.plausibility` — :class:`StreamGate`: which CRC-valid frames are believed;
* :mod:`~ahrskit.devices.parser` — :class:`FrameParser` (binary) and :class:`TextLineParser`
  (:mod:`~ahrskit.devices.text_parser`: CSV of raw counts, i2cdevlib ``a/g:`` lines), both
  streaming and counting every problem;
* :mod:`~ahrskit.devices.reader` — :class:`DeviceReader`: source → SI sample blocks;
* :mod:`~ahrskit.devices.sources` — :class:`SerialSource` (pyserial), :class:`I2CSource`;
* :mod:`~ahrskit.devices.driver` — :class:`Mpu9250Driver`, the firmware's logic over smbus2;
* :mod:`~ahrskit.devices.simulator` — :class:`SimulatedDevice` behind a pseudo-terminal;
* :mod:`~ahrskit.devices.faults` — :class:`FaultSpec`, :class:`FaultInjector`.
"""

from ahrskit.devices.driver import Mpu9250Driver
from ahrskit.devices.faults import FaultInjector, FaultSpec
from ahrskit.devices.parser import FrameParser, ParserStats
from ahrskit.devices.protocol import (
    Hello,
    RawSample,
    Stats,
    crc16_ccitt_false,
    encode_hello,
    encode_sample,
    encode_samples,
)
from ahrskit.devices.reader import DeviceReader, SampleBlock
from ahrskit.devices.simulator import CountBlock, SimulatedDevice, hello_for, simulated_counts
from ahrskit.devices.sources import DeviceDisconnected, I2CSource, SerialSource
from ahrskit.devices.text_parser import TextLineParser

__all__ = [
    "CountBlock",
    "DeviceDisconnected",
    "DeviceReader",
    "FaultInjector",
    "FaultSpec",
    "FrameParser",
    "Hello",
    "I2CSource",
    "Mpu9250Driver",
    "ParserStats",
    "RawSample",
    "SampleBlock",
    "SerialSource",
    "SimulatedDevice",
    "Stats",
    "TextLineParser",
    "crc16_ccitt_false",
    "encode_hello",
    "encode_sample",
    "encode_samples",
    "hello_for",
    "simulated_counts",
]
