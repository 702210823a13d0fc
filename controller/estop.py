"""The stop latch: set once, by the first of an operator e-stop (SIGUSR1, the key e or space
on the terminal, an e-stop packet on the stream), a signal to stop (SIGINT: Ctrl-C;
SIGTERM: a service manager's stop) or a fault; the loop then holds, turns torque off and
ends, with the kind and reason of that first trigger (controller/stops.py gives each kind
its exit status). A second Ctrl-C while the loop is already stopping raises
KeyboardInterrupt, for a session stuck on the way out (torque still goes off on close)."""

from __future__ import annotations

import os
import signal
import sys
import termios
import threading
import tty


class EStop:
    SIGNALS = {signal.SIGUSR1: "estop", signal.SIGTERM: "sigterm", signal.SIGINT: "sigint"}

    def __init__(self):
        self._event = threading.Event()
        self._lock = threading.Lock()
        self.reason: str | None = None
        self.kind: str | None = None  # "estop" | "sigint" | "sigterm" | "fault" | "fall"
        self._old_handlers: dict[int, object] = {}
        self._tty: tuple | None = None

    def trigger(self, reason: str, kind: str = "estop") -> None:
        with self._lock:
            if not self._event.is_set():
                self.reason, self.kind = reason, kind
                self._event.set()

    def fault(self, reason: str) -> None:
        self.trigger(reason, "fault")

    @property
    def active(self) -> bool:
        return self._event.is_set()

    def install_signal(self) -> None:
        """SIGUSR1 -> e-stop, SIGINT and SIGTERM -> stop (only from the main thread). Without
        this SIGTERM would end the process where it stands, torque on, and SIGINT would raise
        wherever the main thread happens to be."""
        if threading.current_thread() is threading.main_thread():
            for sig, kind in self.SIGNALS.items():
                self._old_handlers[sig] = signal.signal(sig, lambda s, _f, k=kind: self._signal(s, k))

    def _signal(self, sig: int, kind: str) -> None:
        if sig == signal.SIGINT and self.kind == "sigint":
            raise KeyboardInterrupt  # Ctrl-C twice: stop waiting for the orderly stop
        self.trigger(f"signal {signal.Signals(sig).name}", kind)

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
