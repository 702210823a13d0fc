"""The e-stop: a latch that a signal (SIGUSR1), a key (e or space on the terminal) or a
stream command (an e-stop packet) sets; the loop then holds and turns torque off, and
stays stopped until restarted."""

from __future__ import annotations

import os
import signal
import sys
import threading


class EStop:
    SIGNAL = signal.SIGUSR1

    def __init__(self):
        self._event = threading.Event()
        self.reason: str | None = None
        self._old_handler = None
        self._tty: tuple | None = None

    def trigger(self, reason: str) -> None:
        if not self._event.is_set():
            self.reason = reason
            self._event.set()

    @property
    def active(self) -> bool:
        return self._event.is_set()

    def install_signal(self) -> None:
        """SIGUSR1 -> e-stop (only from the main thread)."""
        if threading.current_thread() is threading.main_thread():
            self._old_handler = signal.signal(self.SIGNAL, lambda *_: self.trigger("signal SIGUSR1"))

    def watch_keys(self) -> bool:
        """Read single keys from the terminal (cbreak mode); 'e' or space -> e-stop.
        False (and nothing done) when stdin is not a terminal."""
        if not sys.stdin.isatty():
            return False
        import termios
        import tty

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
        if self._old_handler is not None:
            signal.signal(self.SIGNAL, self._old_handler)
            self._old_handler = None
        if self._tty is not None:
            import termios

            termios.tcsetattr(self._tty[0], termios.TCSADRAIN, self._tty[1])
            self._tty = None
