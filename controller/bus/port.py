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
from dynamixel_sdk.protocol2_packet_handler import (
    PKT_INSTRUCTION,
    PKT_LENGTH_H,
    PKT_LENGTH_L,
    TXPACKET_MAX_LEN,
    Protocol2PacketHandler,
)

from controller.bus.errors import BusConfigError, PortLostError
from dynamixel.packet import crc16, prepare_crc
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


_STUFF_AT = b"\xff\xff\xfd"  # what addStuffing follows with FD
_STUFFED = b"\xff\xff\xfd\xfd"  # what removeStuffing takes the second FD out of


class TunedPacketHandler(Protocol2PacketHandler):
    """The SDK's Protocol 2.0 packet handler with its per-byte Python work done faster and
    the same results: the CRC by dynamixel.packet.crc16 (a table per 2-byte word; the SDK
    rebuilds a 256-entry list every call and loops per byte), and byte stuffing skipped
    where the packet holds no FF FF FD to stuff (the SDK copies every packet through a
    1024-entry buffer). Anything off the plain path goes to the SDK's own code."""

    def updateCRC(self, crc_accum, data_blk_ptr, data_blk_size):  # noqa: N802 - SDK name
        if data_blk_size <= 0 or data_blk_size > len(data_blk_ptr) or not 0 <= crc_accum <= 0xFFFF:
            return super().updateCRC(crc_accum, data_blk_ptr, data_blk_size)
        try:
            return crc16(data_blk_ptr[:data_blk_size], crc_accum)
        except TypeError:  # not a list of ints: the SDK's loop says what is wrong
            return super().updateCRC(crc_accum, data_blk_ptr, data_blk_size)

    @staticmethod
    def _holds(packet, start: int, end: int, pattern: bytes) -> bool | None:
        """Whether packet[start:end] contains `pattern`; None when it is not bytes-like."""
        try:
            return bytes(packet[start:end]).find(pattern) >= 0
        except (TypeError, ValueError):
            return None

    def addStuffing(self, packet):  # noqa: N802 - SDK name
        # The SDK's loop puts FD after every FF FF FD whose FD lies in INST..the last
        # parameter (the FF FF may be LEN's bytes), then copies the packet back over
        # itself; with no such pattern that copy changes nothing.
        n = packet[PKT_LENGTH_L] | (packet[PKT_LENGTH_H] << 8)
        if n >= 2 and PKT_INSTRUCTION + n <= min(len(packet), TXPACKET_MAX_LEN) and \
                self._holds(packet, PKT_INSTRUCTION - 2, PKT_INSTRUCTION + n - 2, _STUFF_AT) is False:
            return packet
        return super().addStuffing(packet)

    def removeStuffing(self, packet):  # noqa: N802 - SDK name
        # The SDK's loop drops the second FD of every FF FF FD FD whose first FD lies in
        # INST..the last parameter, copying the rest down; with none, nothing moves.
        n = packet[PKT_LENGTH_L] | (packet[PKT_LENGTH_H] << 8)
        if n >= 2 and PKT_INSTRUCTION + n <= len(packet) and \
                self._holds(packet, PKT_INSTRUCTION - 2, PKT_INSTRUCTION + n - 1, _STUFFED) is False:
            return packet
        return super().removeStuffing(packet)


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
        self.packet = TunedPacketHandler()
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
        prepare_crc()  # the CRC's table, before the first packet rather than in it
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
