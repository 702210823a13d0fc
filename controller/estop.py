"""The e-stop: a latch that a signal (SIGUSR1, or SIGTERM: a service manager's stop), a key
(e or space on the terminal) or a stream command (an e-stop packet) sets; the loop then
holds and turns torque off, and stays stopped until restarted."""

from __future__ import annotations

import os
import signal
import sys
import termios
import threading
import tty


class EStop:
    SIGNALS = (signal.SIGUSR1, signal.SIGTERM)

    def __init__(self):
        self._event = threading.Event()
        self.reason: str | None = None
        self._old_handlers: dict[int, object] = {}
        self._tty: tuple | None = None

    def trigger(self, reason: str) -> None:
        if not self._event.is_set():
            self.reason = reason
            self._event.set()

    @property
    def active(self) -> bool:
        return self._event.is_set()

    def install_signal(self) -> None:
        """SIGUSR1 and SIGTERM -> e-stop (only from the main thread). Without this SIGTERM
        would end the process where it stands, torque on."""
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                name = signal.Signals(sig).name
                self._old_handlers[sig] = signal.signal(sig, lambda *_, n=name: self.trigger(f"signal {n}"))

    def watch_keys(self) -> bool:
        """Read single keys from the terminal (cbreak mode); 'e' or space -> e-stop.
        False (and nothing done) when stdin is not a terminal."""
        if not sys.stdin.isatty():
            return False
        fd = sys.stdin.fileno()
        self._tty = (fd, termios.tcgetattr(fd))
        tty.setcbreak(fd)

        def read():
            while not self.active:
                try:
                    ch = os.read(fd, 1)
                except OSError:
                    return
                if ch in (b"e", b"E", b" "):
                    self.trigger(f"key {ch.decode()!r}")
        threading.Thread(target=read, name="estop-keys", daemon=True).start()
        return True

    def close(self) -> None:
        for sig, old in self._old_handlers.items():
            signal.signal(sig, old)
        self._old_handlers = {}
        if self._tty is not None:
            termios.tcsetattr(self._tty[0], termios.TCSADRAIN, self._tty[1])
            self._tty = None
