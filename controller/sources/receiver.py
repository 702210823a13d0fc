"""What every network source shares: its receiver thread, which never dies silently, and
its UDP socket.

A receiver that fails in a way its source does not handle ends with `source.fault` set
to why (the loop then stops the session safely: hold, torque off, exit status 4) and
wakes a `poll` that is waiting for frames.
"""

from __future__ import annotations

import socket
import threading
import traceback

from controller.errors import ControllerError


def start_receiver(source, target, name: str) -> threading.Thread:
    """Run `target()` on a daemon thread named `name` for `source` (which has `fault` and
    a `_cond` Condition)."""

    def run() -> None:
        try:
            target()
        except BaseException as e:  # noqa: BLE001 - never silently: the loop stops safely on it
            source.fault = f"{name} receiver thread died: {type(e).__name__}: {e}"
            traceback.print_exc()
            with source._cond:
                source._cond.notify_all()

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    return thread


def take_frames(source, timeout: float) -> list:
    """A network source's `poll`: every frame queued by now (`source._frames`), waiting up
    to `timeout` [s] for one while none is and the stream has not ended, been e-stopped
    or failed."""
    with source._cond:
        if not (source._frames or source.ended or source.estop_requested or source.fault):
            source._cond.wait(timeout)
        out = list(source._frames)
        source._frames.clear()
    return out


def bind_udp(host: str, port: int, name: str, timeout: float = 0.05) -> socket.socket:
    """A UDP socket bound to (host, port) with a 1 MiB receive buffer and a `timeout` [s]
    on reads (so the receiver sees its stop flag); the error names `name`."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    try:
        sock.bind((host, port))
    except OSError as e:
        sock.close()
        raise ControllerError(f"cannot listen on {name} ({e.strerror or e})") from None
    sock.settimeout(timeout)
    return sock
