"""A simulated board behind a pseudo-terminal: the firmware's byte stream without hardware.

:class:`SimulatedDevice` opens a pty pair (:func:`os.openpty`), and a thread writes into the
master end, at the device rate (times ``speed``), exactly the frames the firmware would
send: a boot hello, then one sample frame per sample of raw counts, with faults injected
by :class:`~ahrskit.devices.faults.FaultInjector`. A command reads the slave end
(:attr:`SimulatedDevice.port`) with pyserial through the same parser as for a real board.

The counts come from :mod:`ahrskit.sim` (:func:`simulated_counts`) or from any arrays.
"""

from __future__ import annotations

import dataclasses
import os
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np
from numpy.typing import NDArray

from ahrskit.devices.faults import FaultInjector, FaultSpec
from ahrskit.devices.protocol import Hello, encode_hello, encode_sample

__all__ = ["CountBlock", "SimulatedDevice", "hello_for", "simulated_counts"]

#: The simulated device starts its stream this long after "boot" (µs), like the firmware.
BOOT_TIME_US = 250_000
#: Shortest random motion asked of :func:`ahrskit.sim.random_motion`, s.
MIN_RANDOM_MOTION_S = 10.0


@dataclass
class CountBlock:
    """Raw counts of consecutive samples, as the chip outputs them.

    Attributes
    ----------
    acc, gyr : ndarray (N, 3) int
        Accelerometer and gyro counts, accel frame.
    mag : ndarray (N, 3) int or None
        AK8963 counts in its own axes (None without magnetometer).
    status : ndarray (N,) int or None
        Status bytes (default: new mag sample on every sample with mag).
    temp : ndarray (N,) int or None
        TEMP_OUT counts.
    quat : ndarray (N, 4) or None
        True orientation of each sample (sensor-to-ENU, Hamilton ``[w, x, y, z]``) when
        known; never sent, kept as the reference of a simulated recording.
    """

    acc: NDArray[np.int64]
    gyr: NDArray[np.int64]
    mag: NDArray[np.int64] | None = None
    status: NDArray[np.int64] | None = None
    temp: NDArray[np.int64] | None = None
    quat: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return int(np.shape(self.acc)[0])


def hello_for(cfg, rate_hz: int = 100) -> Hello:
    """The hello frame a board with :class:`~ahrskit.sensors.DeviceConfig` ``cfg`` sends."""
    who = 0x68 if cfg.name == "MPU6050" else 0x71
    return Hello(
        who_am_i=who,
        mag_wia=0x48 if cfg.has_mag else 0,
        has_mag=cfg.has_mag,
        asa=tuple(cfg.mag_asa),
        gyro_fs_sel=cfg.gyro_fs_sel,
        accel_fs_sel=cfg.accel_fs_sel,
        smplrt_div=max(0, round(1000 / rate_hz) - 1),
        rate_hz=int(rate_hz),
    )


def simulated_counts(
    cfg,
    seconds: float,
    rate_hz: float,
    rng: np.random.Generator,
    motion: str = "random",
    *,
    errors=None,
    field=None,
) -> CountBlock:
    """Counts of a simulated capture from :mod:`ahrskit.sim`.

    Parameters
    ----------
    cfg : DeviceConfig
        Chip and ranges.
    seconds : float
        Duration, s.
    rate_hz : float
        Sample rate, Hz.
    rng : numpy.random.Generator
        Randomness of the motion and the sensor noise.
    motion : str
        ``"random"`` (:func:`ahrskit.sim.random_motion`), ``"still"`` (flat, face up),
        ``"rot_z"`` or ``"rot_y"`` (one full turn about that sensor axis: the calibration
        motions of :func:`ahrskit.sim.rotation_capture`).
    errors : ahrskit.sim.ImuErrors, optional
        The chip's errors (default: a random chip, :func:`ahrskit.sim.datasheet_errors`).
    field : ahrskit.sim.MagneticField, optional
        The field (default: undistorted Earth field); ignored without magnetometer.
    """
    from ahrskit import sim

    if errors is None:
        errors = sim.datasheet_errors(cfg.name, rng)
    field = (field if field is not None else sim.MagneticField()) if cfg.has_mag else None
    n = max(2, round(seconds * rate_hz))
    if motion == "random":
        # random_motion needs some length to bound its rates; cut to n samples below
        traj = sim.random_motion(max(n / rate_hz, MIN_RANDOM_MOTION_S), rate_hz, rng)
        cap = sim.simulate_imu(traj, cfg, errors, field, rng)
    elif motion == "still":
        cap = sim.still_capture(cfg, errors, field, rng, n, rate_hz)
    elif motion in ("rot_z", "rot_y"):
        axis = motion[-1]
        cap = sim.rotation_capture(cfg, errors, field, rng, axis, n / rate_hz, rate_hz=rate_hz)
    else:
        raise ValueError(
            f"unknown simulated motion {motion!r}; expected random, still, rot_z or rot_y"
        )
    mag = None if cap.mag_counts is None else np.asarray(cap.mag_counts[:n], np.int64)
    return CountBlock(
        acc=np.asarray(cap.acc_counts[:n], np.int64),
        gyr=np.asarray(cap.gyr_counts[:n], np.int64),
        mag=mag,
        quat=np.asarray(cap.quat[:n], np.float64),
    )


@dataclass
class Queued:
    """Ticket of a queued block: set when the device starts streaming it."""

    start_seq: int = -1
    start_t_s: float = float("nan")
    started: threading.Event = dc_field(default_factory=threading.Event)


class SimulatedDevice:
    """A board streaming frames into a pseudo-terminal.

    Parameters
    ----------
    hello : Hello
        The configuration the simulated firmware reports.
    counts : CountBlock, optional
        Samples to stream first; more can be queued with :meth:`queue`.
    faults : FaultSpec, optional
        Faults to inject (none by default).
    speed : float
        Real-time factor: 1 streams at the device rate, 10 ten times faster.
    idle : callable, optional
        ``idle(n) -> CountBlock`` called for more samples when the queue is empty; without
        it the device stops when the queue is exhausted (and protects its last frame from
        faults so that every fault is observable).
    wait_for_host : bool
        Start streaming only when the host sends its first byte (the readers send ``h``),
        as a board that resets when its port is opened; pyserial flushes the input buffer
        on open, so bytes sent before would be lost. Later ``h`` bytes get a hello frame.
    """

    def __init__(
        self,
        hello: Hello,
        counts: CountBlock | None = None,
        *,
        faults: FaultSpec | None = None,
        speed: float = 1.0,
        idle: Callable[[int], CountBlock] | None = None,
        wait_for_host: bool = True,
    ) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be positive; got {speed!r}")
        self.hello = hello
        self.rate_hz = float(hello.rate_hz)
        self.speed = float(speed)
        self.injector = FaultInjector(faults or FaultSpec())
        self.idle = idle
        self.wait_for_host = wait_for_host
        self.hello_requests = 0
        self.samples_sent = 0
        self.finished = threading.Event()
        self._queue: deque[tuple[CountBlock, Queued]] = deque()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._master = self._slave = -1
        self.port = ""
        self.error: BaseException | None = None
        if counts is not None:
            self.queue(counts)

    # -- control --------------------------------------------------------------------------
    def queue(self, counts: CountBlock) -> Queued:
        """Append samples to stream after those already queued; returns their ticket."""
        ticket = Queued()
        with self._lock:
            self._queue.append((counts, ticket))
        return ticket

    def start(self) -> SimulatedDevice:
        """Open the pty and start streaming; returns self (``port`` is the slave's path)."""
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        self._thread = threading.Thread(target=self._run, name="ahrskit-sim", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop streaming and close the pty (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1

    def __enter__(self) -> SimulatedDevice:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def injected(self) -> dict[str, int]:
        """Faults injected so far."""
        return self.injector.injected.summary()

    # -- streaming thread -----------------------------------------------------------------
    def _run(self) -> None:
        try:
            if self.wait_for_host:
                while not self._stop.is_set() and not self._commands(0.05):
                    pass
            self._write(self.injector.apply(encode_hello(self.hello), protect=True))
            period_s = 1.0 / (self.rate_hz * self.speed)
            period_us = round(1e6 / self.rate_hz)
            t_start = time.monotonic()
            k = 0
            while not self._stop.is_set():
                item = self._next_block()
                if item is None:
                    break
                block, ticket = item
                if ticket is not None:
                    ticket.start_seq = k & 0xFFFF
                    ticket.start_t_s = (BOOT_TIME_US + k * period_us) * 1e-6
                    ticket.started.set()
                last_block = self._queue_empty() and self.idle is None
                for j in range(len(block)):
                    if self._stop.is_set():
                        return
                    if self._commands(0.0):
                        hello = dataclasses.replace(self.hello, boot=False, next_seq=k & 0xFFFF)
                        self._write(encode_hello(hello))
                    frame = self._frame(block, j, k, BOOT_TIME_US + k * period_us)
                    protect = last_block and j == len(block) - 1
                    self._write(self.injector.apply(frame, protect=protect, seq=k & 0xFFFF))
                    k += 1
                    self.samples_sent = k
                    delay = t_start + k * period_s - time.monotonic()
                    if delay > 0:
                        self._stop.wait(delay)
        except Exception as exc:  # OSError: the pty was closed; others: re-raised by readers
            self.error = exc
        finally:
            self.finished.set()

    def _commands(self, timeout_s: float) -> bool:
        """Read command bytes from the host; True when a hello was requested."""
        ready, _, _ = select.select([self._master], [], [], timeout_s)
        if not ready:
            return False
        try:
            data = os.read(self._master, 4096)
        except (BlockingIOError, OSError):
            return False
        if b"h" in data:
            self.hello_requests += 1
            return True
        return False

    def _queue_empty(self) -> bool:
        with self._lock:
            return not self._queue

    def _next_block(self) -> tuple[CountBlock, Queued | None] | None:
        with self._lock:
            if self._queue:
                return self._queue.popleft()
        if self.idle is None:
            return None
        return self.idle(max(1, int(self.rate_hz))), None

    def _frame(self, block: CountBlock, j: int, k: int, t_us: int) -> bytes:
        mag = None if block.mag is None else block.mag[j]
        if block.status is not None:
            status = int(block.status[j])
        else:
            status = 1 if mag is not None else 0
        temp = 0 if block.temp is None else int(block.temp[j])
        return encode_sample(k, t_us, block.acc[j], block.gyr[j], mag, status, temp)

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view and not self._stop.is_set():
            _, ready, _ = select.select([], [self._master], [], 0.1)
            if not ready:
                continue
            try:
                n = os.write(self._master, view)
            except BlockingIOError:
                continue
            view = view[n:]
