"""Open a device the way the commands do: serial port, I2C bus, or the simulator on a pty.

:func:`open_session` turns the device options of ``record``, ``calibrate`` and ``live``
into a :class:`DeviceSession`, whose :meth:`~DeviceSession.blocks` yields SI sample
blocks until the requested time is over, the device disconnects or a simulation ends.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ahrskit.devices.faults import FaultSpec
from ahrskit.devices.reader import DeviceReader, SampleBlock
from ahrskit.devices.simulator import (
    BOOT_TIME_US,
    CountBlock,
    SimulatedDevice,
    hello_for,
    simulated_counts,
)
from ahrskit.devices.sources import DeviceDisconnected, I2CSource, SerialSource

__all__ = [
    "DeviceSession",
    "open_session",
    "open_simulated_session",
    "session_from_args",
    "simulated_config",
]

#: Sample rate of the simulated board, Hz (the firmware's default SMPLRT_DIV = 9).
SIM_RATE_HZ = 100
#: Ranges of the simulated board (the firmware's defaults: ±500 °/s, ±4 g).
SIM_GYRO_RANGE_DPS = 500
SIM_ACCEL_RANGE_G = 4
#: Samples per block the simulator asks for when it streams without end.
_IDLE_BLOCK_S = 10.0


def simulated_config(name: str, rng: np.random.Generator):
    """DeviceConfig of a simulated board: firmware default ranges, plausible ASA bytes."""
    from ahrskit.sensors import device

    kwargs: dict[str, Any] = {
        "gyro_range_dps": SIM_GYRO_RANGE_DPS,
        "accel_range_g": SIM_ACCEL_RANGE_G,
    }
    if device(name).has_mag:
        kwargs["mag_asa"] = tuple(int(v) for v in rng.integers(160, 190, 3))
    return device(name, **kwargs)


@dataclass
class DeviceSession:
    """An open device: its reader, its source and (with ``--simulate``) the simulator."""

    reader: DeviceReader
    source: Any
    simulator: SimulatedDevice | None = None
    disconnected: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def blocks(
        self, seconds: float | None = None, stop: Callable[[], bool] | None = None
    ) -> Iterator[SampleBlock]:
        """Sample blocks until ``seconds`` of wall time, ``stop()``, the end or a disconnect.

        With the simulator, the end is the end of the simulated data (its duration was
        chosen when the session was opened), so every sample sent is read.
        """
        # a simulation ends by itself (its thread sets `finished` even when it fails), and
        # slowly only when the reader is slow: no wall-time limit for it
        limit = None if self.simulator is not None else seconds
        t_end = None if limit is None else time.monotonic() + limit
        reader = self.reader
        while True:
            # read `finished` before reading: once it is set every byte has been written, so
            # an empty read after it means the stream is over
            finished = bool(getattr(self.source, "finished", False))
            try:
                block = reader.poll()
            except DeviceDisconnected:
                self.disconnected = True
                block = reader.finish()
                if block is not None:
                    yield block
                return
            if block is not None:
                yield block
            ended = finished and reader.last_read_bytes == 0
            timed_out = t_end is not None and time.monotonic() >= t_end
            sim_error = None if self.simulator is None else self.simulator.error
            if ended and sim_error is not None and not isinstance(sim_error, OSError):
                raise sim_error
            if ended or timed_out or (stop is not None and stop()):
                block = reader.finish()
                if block is not None:
                    yield block
                return

    def true_orientation(self, t_s: np.ndarray) -> np.ndarray | None:
        """The simulator's true orientation (N, 4) at device times ``t_s`` (s), or None.

        Known for the random motion of ``--simulate`` (not for counts given by a caller);
        sample k of the stream was sent at device time ``BOOT_TIME_US + k / rate``.
        """
        truth = self.extra.get("truth_quat")
        if self.simulator is None or not truth:
            return None
        quat = np.concatenate(truth)
        k = np.rint((np.asarray(t_s) * 1e6 - BOOT_TIME_US) * self.simulator.rate_hz / 1e6)
        k = k.astype(np.int64)
        if k.size and (k.min() < 0 or k.max() >= len(quat)):
            return None  # a device reset (the simulator makes none) would break the mapping
        return quat[k]

    def summary(self) -> dict[str, Any]:
        """The reader's counters, plus the injected faults of a simulation."""
        d = self.reader.summary()
        d["disconnected"] = self.disconnected
        if self.simulator is not None:
            d["injected"] = self.simulator.injected
        return d

    def close(self) -> None:
        """Close the source and stop the simulator."""
        try:
            self.source.close()
        finally:
            if self.simulator is not None:
                self.simulator.stop()

    def __enter__(self) -> DeviceSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_session(
    *,
    port: str | None = None,
    baud: int = 115200,
    i2c_bus: int | None = None,
    simulate: bool = False,
    device: str = "MPU9250",
    faults: str = "",
    seconds: float | None = None,
    fmt: str = "auto",
    sim_speed: float = 1.0,
    sim_counts: CountBlock | None = None,
    sim_idle: Callable[[int], CountBlock] | None = None,
) -> DeviceSession:
    """Open the device named by the command-line options.

    Parameters
    ----------
    port, baud : serial port and baud rate.
    i2c_bus : Linux I2C bus number (Raspberry Pi: 1).
    simulate : use the simulator on a pseudo-terminal.
    device : chip of the simulator, and of streams without hello frame ("MPU6050"/"MPU9250").
    faults : ``drop=P,corrupt=P,garbage=P,seed=N`` for the simulator.
    seconds : duration of the simulated data (s); None streams random motion without end.
    fmt : "auto", "binary" or "text".
    sim_speed : real-time factor of the simulator.
    sim_counts, sim_idle : the simulator's data (default: random motion from ahrskit.sim).
    """
    from ahrskit.sensors import device as make_device

    chosen = sum((port is not None, i2c_bus is not None, bool(simulate)))
    if chosen != 1:
        raise ValueError("give exactly one of --port PORT, --i2c-bus N or --simulate")
    spec = FaultSpec.parse(faults)
    if spec.any and not simulate:
        raise ValueError("--faults needs --simulate (faults are injected by the simulator)")
    fallback = make_device(device)
    if simulate:
        return _simulated_session(device, spec, seconds, fmt, sim_speed, sim_counts, sim_idle)
    if i2c_bus is not None:
        source: I2CSource | SerialSource = I2CSource(i2c_bus)
        return DeviceSession(DeviceReader(source, fmt="binary", fallback=fallback), source)
    assert port is not None
    source = SerialSource(port, baud)
    return DeviceSession(DeviceReader(source, fmt=fmt, fallback=fallback), source)


def _simulated_session(device, spec, seconds, fmt, speed, counts, idle) -> DeviceSession:
    rng = np.random.default_rng(spec.seed)
    cfg = simulated_config(device, rng)
    truth: list[np.ndarray] = []  # true orientations of the random motion, in stream order
    generated = counts is None and idle is None
    if generated:
        if seconds is not None:
            counts = simulated_counts(cfg, seconds, SIM_RATE_HZ, rng)
            truth.append(counts.quat)
        else:

            def idle(_n: int) -> CountBlock:
                block = simulated_counts(cfg, _IDLE_BLOCK_S, SIM_RATE_HZ, rng)
                truth.append(block.quat)  # type: ignore[arg-type]
                return block

    session = open_simulated_session(cfg, counts, idle=idle, faults=spec, speed=speed, fmt=fmt)
    if generated:
        session.extra["truth_quat"] = truth
    return session


def open_simulated_session(
    cfg,
    counts: CountBlock | None = None,
    *,
    idle: Callable[[int], CountBlock] | None = None,
    faults: FaultSpec | None = None,
    speed: float = 1.0,
    fmt: str = "auto",
    rate_hz: int = SIM_RATE_HZ,
) -> DeviceSession:
    """A session reading a :class:`SimulatedDevice` of chip ``cfg`` through a pty.

    ``counts`` are streamed first, then ``idle(n)`` blocks without end (when given); more
    can be queued with ``session.simulator.queue``.
    """
    sim = SimulatedDevice(hello_for(cfg, rate_hz), counts, faults=faults, speed=speed, idle=idle)
    sim.start()
    try:
        source = SerialSource(sim.port, finished=sim.finished.is_set)
    except BaseException:
        sim.stop()
        raise
    reader = DeviceReader(source, fmt=fmt, fallback=cfg)
    return DeviceSession(reader, source, simulator=sim, extra={"config": cfg})


def session_from_args(args, **overrides: Any) -> DeviceSession:
    """:func:`open_session` with the options of ``add_device_arguments``."""
    options: dict[str, Any] = {
        "port": getattr(args, "port", None),
        "baud": getattr(args, "baud", 115200),
        "i2c_bus": getattr(args, "i2c_bus", None),
        "simulate": getattr(args, "simulate", False),
        "device": getattr(args, "device", "MPU9250"),
        "faults": getattr(args, "faults", ""),
        "seconds": getattr(args, "seconds", None),
        "fmt": getattr(args, "stream_format", "auto") or "auto",
        "sim_speed": getattr(args, "sim_speed", 1.0) or 1.0,
    }
    options.update(overrides)
    return open_session(**options)
