"""The serial port and the one thread that owns it.

dynamixel-sdk is not thread-safe (`is_using` is a bare flag) and nothing stops a
second PortHandler from opening the same device, so every SDK call of a bus
runs on a single worker thread, one job at a time. After each job the worker
clears `is_using`, which the SDK leaves set after Tx-only calls and when
pyserial raises (every later call would otherwise answer PORT_BUSY).
"""

from __future__ import annotations

import os
import select
import termios
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

import serial
from dynamixel_sdk import PacketHandler, PortHandler

from controller.bus.errors import BusConfigError, PortLostError
from dynamixel.protocol import BITS_PER_BYTE

T = TypeVar("T")
SDK_LATENCY_MS = 16.0  # the SDK's LATENCY_TIMER: an FTDI adapter's default latency timer [ms]


class TunedPortHandler(PortHandler):
    """PortHandler whose reply timeout uses the adapter's real latency timer.

    The SDK arms every timeout as bytes x byte time + 2 x 16 ms + 2 ms; with the
    USB latency timer set to 1 ms (as ROBOTIS recommends for the OP3) or on a
    pty, a lost reply need not stall the loop for 34 ms.
    """

    # The factory Return Delay Time (250 x 2 us) until configure() lowers it; the SDK's
    # formula has no term for it, and 20 servos at 0.5 ms each outlast a tight timeout.
    return_delay_ms = 0.5

    def __init__(self, port_name: str, latency_ms: float = SDK_LATENCY_MS):
        super().__init__(port_name)
        self.latency_ms = latency_ms

    def setupPort(self, cflag_baud):  # noqa: N802 - SDK name
        # As the SDK's, plus an exclusive lock: nothing in the SDK stops a second
        # PortHandler (another process, or a stray thread) from opening the same device.
        if self.is_open:
            self.closePort()
        self.ser = serial.Serial(port=self.port_name, baudrate=self.baudrate, bytesize=serial.EIGHTBITS,
                                 timeout=0, exclusive=True)
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * BITS_PER_BYTE  # [ms]
        return True

    poll_s = 5e-4  # [s] longest wait in the kernel for a byte before the SDK rechecks its timeout

    def readPort(self, length):  # noqa: N802 - SDK name
        # The SDK spins on non-blocking reads until its timeout; waiting in select()
        # instead frees the CPU and the interpreter lock for the rest of the controller.
        # os.read on pyserial's O_NONBLOCK descriptor: one syscall where pyserial makes two.
        fd = self.ser.fd
        try:
            data = os.read(fd, length)  # raw mode, VMIN 0: b"" when nothing is waiting
        except BlockingIOError:
            data = b""
        if data:
            return data
        ready, _, _ = select.select([fd], [], [], self.poll_s)
        if not ready:
            return b""
        try:
            data = os.read(fd, length)
        except BlockingIOError:
            return b""
        if not data:  # readable yet empty: the device went away
            raise serial.SerialException("device reports readiness to read but returned no data "
                                         "(device disconnected?)")
        return data

    def setPacketTimeout(self, packet_length):  # noqa: N802 - SDK name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (self.tx_time_per_byte * packet_length + self.return_delay_ms
                               + self.latency_ms * 2.0 + 2.0)

    def arm_replies(self, n_replies: int, reply_bytes: int) -> None:
        """Timeout [ms] for `n_replies` status packets of `reply_bytes` each (sync/bulk read)."""
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = (n_replies * (self.tx_time_per_byte * reply_bytes + self.return_delay_ms)
                               + self.latency_ms * 2.0 + 2.0)


def supported_bauds() -> list[int]:
    probe = PortHandler("")
    return [b for b in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600,
                        1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000)
            if probe.getCFlagBaud(b) > 0]


class PortThread:
    """Opens `path` at `baud` on its own thread and runs SDK jobs there."""

    def __init__(self, path: str, baud: int, latency_ms: float = SDK_LATENCY_MS):
        if PortHandler(path).getCFlagBaud(baud) <= 0:
            raise BusConfigError(f"baud rate {baud} is not accepted by dynamixel-sdk; "
                                 f"choose one of {supported_bauds()}")
        self.path, self.baud = path, baud
        self.port = TunedPortHandler(path, latency_ms)
        self.packet = PacketHandler(2.0)
        self._pool: ThreadPoolExecutor | None = None
        self.lost: BaseException | None = None  # set once the port failed

    @property
    def is_open(self) -> bool:
        return self._pool is not None and self.port.is_open and self.lost is None

    def open(self) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"dxl-port {self.path}")
        try:
            self._pool.submit(self._open).result()
        except BaseException:
            self._pool.shutdown(wait=True)
            self._pool = None
            raise

    def _open(self) -> None:
        try:
            ok = self.port.openPort()
        except (serial.SerialException, OSError) as e:
            busy = "Resource temporarily unavailable" in str(e) or "lock" in str(e).lower()
            hint = " (another program or DynamixelBus holds it)" if busy else ""
            raise BusConfigError(f"cannot open port {self.path!r}{hint}: {e}") from None
        if not ok:
            raise BusConfigError(f"cannot open port {self.path!r} at {self.baud} baud")
        try:
            self.port.setBaudRate(self.baud)
        except (serial.SerialException, OSError, ValueError) as e:
            self.port.closePort()
            raise BusConfigError(f"port {self.path!r} rejects {self.baud} baud: {e}") from None

    def call(self, job: Callable[[PortHandler, PacketHandler], T], what: str = "I/O on the bus") -> T:
        """Run `job(port, packet_handler)` on the port thread and return its result."""
        if self._pool is None:
            raise PortLostError(what, self.path, "port is not open")
        if self.lost is not None:
            raise PortLostError(what, self.path, f"lost earlier ({self.lost})")
        return self._on_port_thread(self._pool, self._run, job, what)

    @staticmethod
    def _on_port_thread(pool: ThreadPoolExecutor, fn, *args):
        """fn(*args) on the port thread; on the calling thread once the interpreter is
        shutting down (atexit: concurrent.futures has already stopped its threads and
        refuses new work, and the torque must still go off)."""
        try:
            future = pool.submit(fn, *args)
        except RuntimeError:  # "cannot schedule new futures after (interpreter) shutdown"
            return fn(*args)
        return future.result()

    def _run(self, job, what):
        try:
            return job(self.port, self.packet)
        except (serial.SerialException, OSError, termios.error, TypeError) as e:
            # termios.error: tcflush on a hung-up pty; TypeError: pyserial on a closed fd
            self.lost = e
            raise PortLostError(what, self.path, f"{type(e).__name__}: {e} (adapter unplugged?)") from e
        finally:
            self.port.is_using = False

    def close(self) -> None:
        if self._pool is None:
            return
        pool, self._pool = self._pool, None

        def _close(port, _):
            try:
                if port.is_open:
                    port.closePort()
            except (serial.SerialException, OSError, termios.error):
                pass

        try:
            self._on_port_thread(pool, _close, self.port, self.packet)
        finally:
            pool.shutdown(wait=True)
